"""CiA 301 SDO server: expedited and segmented upload/download.

Block transfer is answered with an abort (0x05040001), which is what the
python ``canopen`` client and most masters expect from a device that does
not implement it.  One transfer at a time, as the protocol allows for one
SDO channel; a new initiate request silently replaces an unfinished one.
"""

from __future__ import annotations

import struct
from typing import Callable, Optional

from .od import ABORT_COMMAND, ABORT_TOGGLE, ObjectDictionary, SdoAbort

__all__ = ["SdoServer"]

_HDR = struct.Struct("<BHB")
_ABORT = struct.Struct("<BHBI")
_U32 = struct.Struct("<I")


class SdoServer:
    """Answers 8-byte requests with 8-byte responses through ``send(data)``."""

    def __init__(self, od: ObjectDictionary, send: Callable[[bytes], None]):
        self.od = od
        self._send = send
        self._mode: Optional[str] = None      # None, "down" or "up"
        self._index = 0
        self._sub = 0
        self._buf = bytearray()
        self._toggle = 0
        self._size: Optional[int] = None
        self.aborts_sent = 0

    def _abort(self, index: int, sub: int, code: int) -> None:
        self._mode = None
        self.aborts_sent += 1
        self._send(_ABORT.pack(0x80, index, sub, code))

    def on_request(self, data: bytes) -> None:
        if len(data) != 8:
            # A request must be 8 bytes (CiA 301); answer with the index we can decode, if any.
            d = bytes(data) + bytes(8 - len(data)) if len(data) < 8 else bytes(data[:8])
            _c, index, sub = _HDR.unpack_from(d)
            self._abort(index, sub, ABORT_COMMAND)
            return
        cmd = data[0]
        ccs = cmd >> 5
        try:
            if ccs == 1:
                self._initiate_download(cmd, data)
            elif ccs == 0:
                self._download_segment(cmd, data)
            elif ccs == 2:
                self._initiate_upload(data)
            elif ccs == 3:
                self._upload_segment(cmd)
            elif ccs == 4:
                self._mode = None               # client abort: nothing to answer
            else:
                _c, index, sub = _HDR.unpack_from(data)
                self._abort(index, sub, ABORT_COMMAND)
        except SdoAbort as exc:
            self._abort(self._index, self._sub, exc.code)

    # -- download (client writes) -------------------------------------------------
    def _initiate_download(self, cmd: int, data: bytes) -> None:
        _c, index, sub = _HDR.unpack_from(data)
        self._index, self._sub = index, sub
        self._mode = None
        entry = self.od.entry(index, sub)
        if cmd & 0x02:                                  # expedited
            if cmd & 0x01:
                n = (cmd >> 2) & 0x03
                payload = bytes(data[4:8 - n])
            else:
                size = max(1, entry.size_bits // 8) if entry.dtype != 0x09 else 4
                payload = bytes(data[4:4 + min(size, 4)])
            self.od.write(index, sub, payload)
            self._send(_HDR.pack(0x60, index, sub) + b"\x00\x00\x00\x00")
            return
        self._size = _U32.unpack_from(data, 4)[0] if cmd & 0x01 else None
        self._buf = bytearray()
        self._toggle = 0
        self._mode = "down"
        self._send(_HDR.pack(0x60, index, sub) + b"\x00\x00\x00\x00")

    def _download_segment(self, cmd: int, data: bytes) -> None:
        if self._mode != "down":
            raise SdoAbort(ABORT_COMMAND, "download segment without a transfer in progress")
        toggle = (cmd >> 4) & 1
        if toggle != self._toggle:
            raise SdoAbort(ABORT_TOGGLE, "toggle bit not alternated")
        n = (cmd >> 1) & 0x07
        self._buf += data[1:8 - n]
        last = cmd & 0x01
        if last:
            self._mode = None
            if self._size is not None and self._size != len(self._buf):
                raise SdoAbort(0x06070010, f"announced {self._size} bytes, received {len(self._buf)}")
            self.od.write(self._index, self._sub, bytes(self._buf))
        self._send(bytes([0x20 | (toggle << 4)]) + bytes(7))
        self._toggle ^= 1

    # -- upload (client reads) ----------------------------------------------------
    def _initiate_upload(self, data: bytes) -> None:
        _c, index, sub = _HDR.unpack_from(data)
        self._index, self._sub = index, sub
        self._mode = None
        payload = self.od.read(index, sub)
        if 0 < len(payload) <= 4:
            n = 4 - len(payload)
            self._send(_HDR.pack(0x43 | (n << 2), index, sub) + payload + bytes(n))
            return
        self._buf = bytearray(payload)
        self._toggle = 0
        self._mode = "up"
        self._send(_HDR.pack(0x41, index, sub) + _U32.pack(len(payload)))

    def _upload_segment(self, cmd: int) -> None:
        if self._mode != "up":
            raise SdoAbort(ABORT_COMMAND, "upload segment without a transfer in progress")
        toggle = (cmd >> 4) & 1
        if toggle != self._toggle:
            raise SdoAbort(ABORT_TOGGLE, "toggle bit not alternated")
        chunk = bytes(self._buf[:7])
        del self._buf[:7]
        last = 0 if self._buf else 1
        n = 7 - len(chunk)
        self._send(bytes([(toggle << 4) | (n << 1) | last]) + chunk + bytes(n))
        self._toggle ^= 1
        if last:
            self._mode = None
