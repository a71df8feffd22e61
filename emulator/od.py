"""A lean CANopen object dictionary for emulated devices, with EDS export.

Entries hold either a stored ``value`` or a ``getter`` that reads live model
state (statusword, position actual...).  Writes go through range checks and
an optional ``setter`` hook that may refuse with :class:`SdoAbort`.
:meth:`ObjectDictionary.eds` writes the dictionary as an EDS (CiA 306) that
the python ``canopen`` package loads, so a master needs no hand-written EDS
to talk to the emulator.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

__all__ = [
    "SdoAbort", "Entry", "ObjectDictionary",
    "BOOLEAN", "INTEGER8", "INTEGER16", "INTEGER32", "UNSIGNED8", "UNSIGNED16",
    "UNSIGNED32", "VISIBLE_STRING",
]

BOOLEAN = 0x01
INTEGER8 = 0x02
INTEGER16 = 0x03
INTEGER32 = 0x04
UNSIGNED8 = 0x05
UNSIGNED16 = 0x06
UNSIGNED32 = 0x07
VISIBLE_STRING = 0x09

_STRUCTS = {
    BOOLEAN: struct.Struct("<?"), INTEGER8: struct.Struct("<b"), INTEGER16: struct.Struct("<h"),
    INTEGER32: struct.Struct("<i"), UNSIGNED8: struct.Struct("<B"), UNSIGNED16: struct.Struct("<H"),
    UNSIGNED32: struct.Struct("<I"),
}
_RANGES = {
    BOOLEAN: (0, 1), INTEGER8: (-0x80, 0x7F), INTEGER16: (-0x8000, 0x7FFF),
    INTEGER32: (-0x80000000, 0x7FFFFFFF), UNSIGNED8: (0, 0xFF), UNSIGNED16: (0, 0xFFFF),
    UNSIGNED32: (0, 0xFFFFFFFF),
}

# CiA 301 SDO abort codes used by the emulator
ABORT_TOGGLE = 0x05030000
ABORT_TIMEOUT = 0x05040000
ABORT_COMMAND = 0x05040001
ABORT_UNSUPPORTED_ACCESS = 0x06010000
ABORT_WRITE_ONLY = 0x06010001
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_LENGTH = 0x06070010
ABORT_LENGTH_HIGH = 0x06070012
ABORT_LENGTH_LOW = 0x06070013
ABORT_NO_SUBINDEX = 0x06090011
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_HIGH = 0x06090031
ABORT_VALUE_LOW = 0x06090032
ABORT_GENERAL = 0x08000000
ABORT_DEVICE_STATE = 0x08000022


class SdoAbort(Exception):
    """An SDO request the dictionary refuses; ``code`` is the CiA 301 abort code."""

    def __init__(self, code: int, message: str = ""):
        super().__init__(f"SDO abort 0x{code:08X}: {message}" if message else f"SDO abort 0x{code:08X}")
        self.code = code


@dataclass
class Entry:
    """One sub-object.  ``access`` is ``ro``, ``rw``, ``wo`` or ``const``."""

    index: int
    sub: int
    name: str
    dtype: int
    access: str = "rw"
    value: Any = 0
    pdo: bool = False
    getter: Optional[Callable[[], Any]] = None
    setter: Optional[Callable[[Any], None]] = None
    low: Optional[int] = None
    high: Optional[int] = None
    default: Any = field(default=None)

    def __post_init__(self) -> None:
        if self.access not in ("ro", "rw", "wo", "const"):
            raise ValueError(f"bad access {self.access!r} for 0x{self.index:04X}:{self.sub}")
        if self.default is None:
            self.default = self.value

    @property
    def size_bits(self) -> int:
        if self.dtype == VISIBLE_STRING:
            return 8 * len(self.get())
        return 8 * _STRUCTS[self.dtype].size

    def get(self) -> Any:
        return self.getter() if self.getter is not None else self.value

    def encode(self) -> bytes:
        v = self.get()
        if self.dtype == VISIBLE_STRING:
            return v.encode("ascii")
        return _STRUCTS[self.dtype].pack(v)

    def decode(self, data: bytes) -> Any:
        if self.dtype == VISIBLE_STRING:
            return data.decode("ascii", errors="replace")
        st = _STRUCTS[self.dtype]
        if len(data) != st.size:
            code = ABORT_LENGTH_HIGH if len(data) > st.size else ABORT_LENGTH_LOW
            raise SdoAbort(code, f"0x{self.index:04X}:{self.sub} expects {st.size} bytes, got {len(data)}")
        return st.unpack(data)[0]


class ObjectDictionary:
    """Index -> object; object = (kind, name, {sub: Entry}) with kind VAR, ARRAY or RECORD."""

    def __init__(self, device_name: str = "emulated device"):
        self.device_name = device_name
        self._objects: Dict[int, Tuple[str, str, Dict[int, Entry]]] = {}
        self._entries: Dict[Tuple[int, int], Entry] = {}

    # -- building -------------------------------------------------------------
    def var(self, index: int, name: str, dtype: int, access: str = "rw", value: Any = 0,
            **kw: Any) -> Entry:
        e = Entry(index, 0, name, dtype, access, value, **kw)
        self._objects[index] = ("VAR", name, {0: e})
        self._entries[(index, 0)] = e
        return e

    def record(self, index: int, name: str, kind: str = "RECORD") -> "_Builder":
        if kind not in ("RECORD", "ARRAY"):
            raise ValueError(f"kind must be RECORD or ARRAY, got {kind!r}")
        subs: Dict[int, Entry] = {}
        self._objects[index] = (kind, name, subs)
        return _Builder(self, index, subs)

    # -- access ---------------------------------------------------------------
    def entry(self, index: int, sub: int) -> Entry:
        e = self._entries.get((index, sub))
        if e is None:
            if index not in self._objects:
                raise SdoAbort(ABORT_NO_OBJECT, f"object 0x{index:04X} does not exist")
            raise SdoAbort(ABORT_NO_SUBINDEX, f"0x{index:04X} has no sub-index {sub}")
        return e

    def entries(self) -> List[Entry]:
        return list(self._entries.values())

    def __contains__(self, key: Tuple[int, int]) -> bool:
        return key in self._entries

    def read(self, index: int, sub: int) -> bytes:
        e = self.entry(index, sub)
        if e.access == "wo":
            raise SdoAbort(ABORT_WRITE_ONLY, f"0x{index:04X}:{sub} is write-only")
        return e.encode()

    def write(self, index: int, sub: int, data: bytes) -> None:
        e = self.entry(index, sub)
        if e.access in ("ro", "const"):
            raise SdoAbort(ABORT_READ_ONLY, f"0x{index:04X}:{sub} is read-only")
        value = e.decode(data)
        self.set(e, value)

    def set(self, e: Entry, value: Any) -> None:
        """Range-check and store ``value`` (through the setter hook, if any)."""
        if e.dtype != VISIBLE_STRING:
            lo, hi = _RANGES[e.dtype]
            if e.low is not None:
                lo = e.low
            if e.high is not None:
                hi = e.high
            if value < lo:
                raise SdoAbort(ABORT_VALUE_LOW, f"0x{e.index:04X}:{e.sub} = {value} below {lo}")
            if value > hi:
                raise SdoAbort(ABORT_VALUE_HIGH, f"0x{e.index:04X}:{e.sub} = {value} above {hi}")
        if e.getter is not None:
            if e.setter is not None:
                e.setter(value)
            return
        old = e.value
        e.value = value          # stored first, so a setter hook sees the new dictionary state
        if e.setter is not None:
            try:
                e.setter(value)
            except Exception:
                e.value = old
                raise

    def value(self, index: int, sub: int = 0) -> Any:
        return self.entry(index, sub).get()

    def reset(self, first: int = 0x0000, last: int = 0xFFFF) -> None:
        """Restore defaults of stored entries in [first, last] (NMT reset node / communication)."""
        for (index, _sub), e in self._entries.items():
            if first <= index <= last and e.getter is None:
                e.value = e.default
                if e.setter is not None:
                    e.setter(e.default)

    def items(self) -> List[Tuple[int, Tuple[str, str, Dict[int, Entry]]]]:
        return sorted(self._objects.items())

    # -- EDS --------------------------------------------------------------------
    def eds(self, vendor: str = "GARD emulator", product: str = "", product_number: int = 0) -> str:
        """The dictionary as CiA 306 EDS text (defaults are this node's current values)."""
        out: List[str] = []
        w = out.append
        w("[FileInfo]")
        w(f"FileName=gard_emulated_drive.eds\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0")
        w(f"Description={self.device_name}\nCreatedBy=emulator/od.py\n")
        w("[DeviceInfo]")
        w(f"VendorName={vendor}\nVendorNumber=0\nProductName={product or self.device_name}")
        w(f"ProductNumber={product_number}\nRevisionNumber=0\nOrderCode=")
        for rate in (10, 20, 50, 125, 250, 500, 800):
            w(f"BaudRate_{rate}=0")
        w("BaudRate_1000=1\nSimpleBootUpMaster=0\nSimpleBootUpSlave=1\nGranularity=8")
        w("DynamicChannelsSupported=0\nGroupMessaging=0")
        w(f"NrOfRXPDO={sum(1 for i in self._objects if 0x1400 <= i <= 0x15FF)}")
        w(f"NrOfTXPDO={sum(1 for i in self._objects if 0x1800 <= i <= 0x19FF)}\nLSS_Supported=0\n")
        w("[DummyUsage]")
        for i in range(1, 8):
            w(f"Dummy{i:04d}=0")
        w("")
        groups = {"MandatoryObjects": [], "OptionalObjects": [], "ManufacturerObjects": []}
        for index, _obj in self.items():
            if index in (0x1000, 0x1001, 0x1018):
                groups["MandatoryObjects"].append(index)
            elif 0x2000 <= index <= 0x5FFF:
                groups["ManufacturerObjects"].append(index)
            else:
                groups["OptionalObjects"].append(index)
        for gname, idxs in groups.items():
            w(f"[{gname}]")
            w(f"SupportedObjects={len(idxs)}")
            for n, index in enumerate(idxs, 1):
                w(f"{n}=0x{index:04X}")
            w("")
        for index, (kind, name, subs) in self.items():
            w(f"[{index:04X}]")
            w(f"ParameterName={name}")
            if kind == "VAR":
                w("ObjectType=0x7")
                w(_eds_var_body(subs[0]))
                continue
            w(f"ObjectType={'0x8' if kind == 'ARRAY' else '0x9'}")
            w(f"SubNumber={len(subs)}\n")
            for sub, e in sorted(subs.items()):
                w(f"[{index:04X}sub{sub:X}]")
                w(f"ParameterName={e.name}\nObjectType=0x7")
                w(_eds_var_body(e))
        return "\n".join(out) + "\n"


def _eds_var_body(e: Entry) -> str:
    v = e.get()
    if e.dtype == VISIBLE_STRING:
        default = v
    elif e.dtype in (INTEGER8, INTEGER16, INTEGER32):
        default = str(int(v))
    else:
        default = f"0x{int(v):X}"
    return (f"DataType=0x{e.dtype:04X}\nAccessType={e.access}\nDefaultValue={default}\n"
            f"PDOMapping={1 if e.pdo else 0}\n")


class _Builder:
    def __init__(self, od: ObjectDictionary, index: int, subs: Dict[int, Entry]):
        self._od = od
        self._index = index
        self._subs = subs

    def sub(self, sub: int, name: str, dtype: int, access: str = "rw", value: Any = 0,
            **kw: Any) -> Entry:
        e = Entry(self._index, sub, name, dtype, access, value, **kw)
        self._subs[sub] = e
        self._od._entries[(self._index, sub)] = e
        return e
