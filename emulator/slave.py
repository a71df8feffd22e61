"""A CANopen slave node (CiA 301): the communication side of any emulated device.

What a master sees of a node on the bus, whatever the device behind it: NMT
(boot-up, start/stop/pre-operational, reset node and reset communication),
an SDO server over the object dictionary, four RPDOs and four TPDOs (COB-IDs,
transmission types, event timers and mappings configurable by the CiA 301
procedure), the SYNC consumer, the heartbeat producer (0x1017) and consumer
(0x1016) with the error behaviour 0x1029, and the EMCY producer with the
error register (0x1001) and the pre-defined error field (0x1003).

The device is the slave's *application* (:class:`Application`): it adds its
own objects (0x2000 and up) to :attr:`CanopenSlave.od` between the slave's
construction and :meth:`CanopenSlave.start`, and the slave calls it back at
the moments CiA 301 gives it a part: before any frame reads or writes its
state (``catch_up``: a device that advances lazily runs up to now first), at
boot-up, when NMT leaves OPERATIONAL (``on_connection_lost``), when a
consumed heartbeat times out (``on_comm_error``) and on reset node
(``on_reset_application``).  The emulated drive (emulator/drive.py) is one.
"""

from __future__ import annotations

import struct
from typing import Callable, Dict, List, Optional, Protocol, Tuple

from . import contract
from .canbus import CanBus
from .clock import Clock
from .od import (ABORT_NOT_MAPPABLE, ABORT_PDO_LENGTH, ABORT_UNSUPPORTED_ACCESS, ABORT_VALUE_RANGE, INTEGER8,
                 INTEGER16, INTEGER32, UNSIGNED8, UNSIGNED16, UNSIGNED32, VISIBLE_STRING, Entry, ObjectDictionary,
                 SdoAbort)
from .sdo import SdoServer

__all__ = ["Application", "CanopenSlave", "NMT_STATES", "NMT_INIT", "NMT_PREOP", "NMT_OP", "NMT_STOPPED",
           "ERR_RESET", "ERR_COMMUNICATION", "ERR_HEARTBEAT", "ERR_PDO_LENGTH"]

NMT_INIT, NMT_PREOP, NMT_OP, NMT_STOPPED = "INITIALISING", "PRE-OPERATIONAL", "OPERATIONAL", "STOPPED"
NMT_STATES = (NMT_INIT, NMT_PREOP, NMT_OP, NMT_STOPPED)
_HB_BYTE = {NMT_INIT: 0x00, NMT_PREOP: 0x7F, NMT_OP: 0x05, NMT_STOPPED: 0x04}
_HB_QUEUE = 1          # the port's transmit queue for heartbeats (see CanopenSlave.__init__)

# EMCY error codes of the communication profile (CiA 301)
ERR_RESET = 0x0000            # error reset / no error
ERR_COMMUNICATION = 0x8100
ERR_HEARTBEAT = 0x8130        # life guard / heartbeat error
ERR_PDO_LENGTH = 0x8210       # PDO not processed due to length error

_EMCY = struct.Struct("<HB5s")
_PDO_INVALID = 0x80000000
_RTR_NOT_ALLOWED = 0x40000000


class Application(Protocol):
    """What a slave asks of the device it belongs to."""

    def catch_up(self) -> None:
        """Bring the device's state up to the clock's now (a frame is about to see it)."""

    def on_boot(self) -> None:
        """The node enters PRE-OPERATIONAL after (re)initialisation."""

    def on_connection_lost(self) -> None:
        """NMT leaves OPERATIONAL (CiA 402 applies 0x6007 here)."""

    def on_comm_error(self, code: int) -> None:
        """A communication error (``code``, e.g. heartbeat timeout) was detected."""

    def on_reset_application(self) -> None:
        """NMT reset node: the application's objects are back at their defaults; reset its state."""


class _Pdo:
    """One PDO channel: communication and mapping parameters, compiled for the fast path."""

    __slots__ = ("n", "tx", "cob", "ttype", "inhibit", "event_ms", "sync_start", "maps", "count",
                 "struct", "entries", "pending", "sync_count", "last", "timer", "nbytes", "sample",
                 "apply")

    def __init__(self, n: int, tx: bool, cob: int, ttype: int, maps: List[int]):
        self.n, self.tx, self.cob, self.ttype = n, tx, cob, ttype
        self.inhibit = 0
        self.event_ms = 0
        self.sync_start = 0
        self.maps = (maps + [0] * 8)[:8]
        self.count = len(maps)
        self.struct: Optional[struct.Struct] = None
        self.entries: List[Entry] = []
        self.pending: Optional[bytes] = None
        self.sync_count = 0
        self.last: Optional[bytes] = None
        self.timer = None
        self.nbytes = 0
        self.sample: Callable[[], bytes] = bytes
        self.apply: Callable[[bytes], None] = lambda data: None

    @property
    def valid(self) -> bool:
        return not self.cob & _PDO_INVALID

    @property
    def cob_id(self) -> int:
        return self.cob & 0x7FF


_FMT = {INTEGER8: "b", INTEGER16: "h", INTEGER32: "i", UNSIGNED8: "B", UNSIGNED16: "H", UNSIGNED32: "I"}


def _pdo_codec(st: struct.Struct, entries: List[Entry]) -> Tuple[Callable[[], bytes], Callable[[bytes], None]]:
    """Closures packing a TPDO from its entries and applying an RPDO to them (the per-SYNC fast path)."""
    getters = [e.getter if e.getter is not None else (lambda e=e: e.value) for e in entries]
    pack = st.pack
    if len(getters) == 1:
        g0 = getters[0]

        def sample() -> bytes:
            return pack(g0())
    elif len(getters) == 2:
        g0, g1 = getters

        def sample() -> bytes:
            return pack(g0(), g1())
    else:
        def sample() -> bytes:
            return pack(*[g() for g in getters])

    unpack = st.unpack_from
    pairs = list(zip(entries, [e.setter for e in entries]))

    def apply(data: bytes) -> None:
        for (e, setter), v in zip(pairs, unpack(data)):
            if setter is not None:
                try:
                    setter(v)
                except SdoAbort:
                    continue             # e.g. an unsupported mode: ignored, as over SDO
            e.value = v
    return sample, apply


class CanopenSlave:
    """CANopen node ``node_id`` on ``bus`` for ``app``: communication objects 0x1000-0x1FFF.

    ``default_rpdos`` / ``default_tpdos`` map a channel number (0-3) to its default mapping
    (``0xIIIISSLL`` words); the other channels start invalid.  Call :meth:`start` once the
    application's objects are in :attr:`od`: it compiles the PDOs and schedules the boot-up
    ``boot_us`` after power-up.
    """

    def __init__(self, clock: Clock, bus: CanBus, node_id: int, app: Application, *, port_name: str,
                 device_name: str, device_type: int, product_code: int, revision: int, serial: int,
                 hardware_version: str, software_version: str, boot_us: int,
                 default_rpdos: Dict[int, List[int]], default_tpdos: Dict[int, List[int]]):
        if not 1 <= node_id <= 127:
            raise ValueError(f"node id must be 1..127, got {node_id}")
        self.clock = clock
        self.node_id = node_id
        self.app = app
        self.boot_us = boot_us
        self._default_maps = {False: default_rpdos, True: default_tpdos}
        # Two transmit queues, their heads competing by identifier (a CAN controller with
        # mailbox priority, as drives have): the heartbeat (0x700 + n, the highest ids on the
        # bus) waiting out a flood of higher-priority frames must not hold back the TPDOs.
        self.port = bus.port(port_name, more_depths=(4,))
        self.nmt = NMT_INIT
        self.errors: List[int] = []                     # the active errors, oldest first (0x1001)
        self._err_history: List[int] = []               # 0x1003, newest first
        self.emcy_sent: List[Tuple[int, int]] = []      # (time, code)
        self.sync_count = 0
        self.rx_pdo_count = 0
        self._sync_tpdos: List[_Pdo] = []
        self._sync_rpdos: List[_Pdo] = []
        self._hb_timer = None
        self._hb_seen: Dict[int, int] = {}
        self._hb_check = None
        self._sync_cob = contract.COB_SYNC
        self.od = ObjectDictionary(device_name)
        self._build_comm_od(device_name, device_type, product_code, revision, serial, hardware_version,
                            software_version)
        self.sdo = SdoServer(self.od, self._sdo_send)
        self._rpdos: List[_Pdo] = []
        self._tpdos: List[_Pdo] = []

    def start(self) -> None:
        """PDO channels (after the application's objects exist: they map them), wiring, boot-up."""
        self._rpdos = [self._default_pdo(i, False) for i in range(4)]
        self._tpdos = [self._default_pdo(i, True) for i in range(4)]
        for p in self._rpdos + self._tpdos:
            self._compile(p)
        self._add_pdo_od()
        self._sync_cob = contract.COB_SYNC
        self._wire()
        self.clock.call_at(self.boot_us, self._boot)

    # ------------------------------------------------------------ the application's calls
    def send(self, can_id: int, data: bytes, queue: int = 0) -> None:
        self.port.send(can_id, data, queue)

    def error_register(self) -> int:
        """0x1001 from the active errors: generic bit, plus current/voltage/temperature/communication
        by the codes' first digit (CiA 301 table), manufacturer-specific for the rest."""
        if not self.errors:
            return 0
        reg = 0x01
        for code in self.errors:
            reg |= {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10}.get(code >> 12, 0x20)
            if code >> 8 == 0x86:
                reg |= 0x20
        return reg

    def emcy(self, code: int) -> None:
        """Send EMCY ``code`` (0: error reset) with the error register; only in PRE-OPERATIONAL and
        OPERATIONAL (CiA 301: not while STOPPED).  Non-zero codes enter the error history 0x1003."""
        if code:
            self._err_history.insert(0, code)
            del self._err_history[8:]
        self.emcy_sent.append((self.clock.now_us, code))
        cob = self.od.entry(0x1014, 0).value
        if not cob & _PDO_INVALID and self.nmt in (NMT_PREOP, NMT_OP):
            self.port.send(cob & 0x7FF, _EMCY.pack(code, self.error_register(), b"\x00" * 5))

    def object_changed(self, index: int) -> None:
        """Event-driven TPDOs (type 254/255) that map object ``index`` go out now (on change)."""
        if self.nmt != NMT_OP:
            return
        for p in self._tpdos:
            if p.valid and p.count and p.ttype >= 254 and any(e.index == index for e in p.entries):
                self.port.send(p.cob_id, p.sample())

    # ----------------------------------------------------------------- the OD
    def _build_comm_od(self, device_name: str, device_type: int, product_code: int, revision: int,
                       serial: int, hardware_version: str, software_version: str) -> None:
        od = self.od
        nid = self.node_id
        od.var(0x1000, "Device type", UNSIGNED32, "ro", device_type)
        od.var(0x1001, "Error register", UNSIGNED8, "ro", getter=self.error_register, pdo=True)
        r = od.record(0x1003, "Pre-defined error field", "ARRAY")
        r.sub(0, "Number of errors", UNSIGNED8, "rw", getter=lambda: len(self._err_history),
              setter=self._clear_history)
        for i in range(1, 9):
            r.sub(i, f"Standard error field {i}", UNSIGNED32, "ro",
                  getter=(lambda i=i: self._err_history[i - 1] if i <= len(self._err_history) else 0))
        od.var(0x1005, "COB-ID SYNC", UNSIGNED32, "rw", contract.COB_SYNC, setter=self._set_sync_cob)
        od.var(0x1008, "Manufacturer device name", VISIBLE_STRING, "const", device_name)
        od.var(0x1009, "Manufacturer hardware version", VISIBLE_STRING, "const", hardware_version)
        od.var(0x100A, "Manufacturer software version", VISIBLE_STRING, "const", software_version)
        od.var(0x1014, "COB-ID EMCY", UNSIGNED32, "rw", contract.COB_EMCY + nid)
        r = od.record(0x1016, "Consumer heartbeat time", "ARRAY")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 4)
        for i in range(1, 5):
            r.sub(i, f"Consumer heartbeat time {i}", UNSIGNED32, "rw", 0, setter=self._hb_consumer_changed)
        od.var(0x1017, "Producer heartbeat time", UNSIGNED16, "rw", 0, setter=self._set_hb_producer)
        r = od.record(0x1018, "Identity object")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 4)
        r.sub(1, "Vendor-ID", UNSIGNED32, "ro", 0x00000000)
        r.sub(2, "Product code", UNSIGNED32, "ro", product_code)
        r.sub(3, "Revision number", UNSIGNED32, "ro", revision)
        r.sub(4, "Serial number", UNSIGNED32, "ro", serial)
        r = od.record(0x1029, "Error behaviour", "ARRAY")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 1)
        r.sub(1, "Communication error", UNSIGNED8, "rw", 0, high=2)

    def _clear_history(self, v: int) -> None:
        if v != 0:
            raise SdoAbort(ABORT_VALUE_RANGE, "only 0 may be written to 0x1003:0")
        self._err_history.clear()

    def _default_pdo(self, i: int, tx: bool) -> _Pdo:
        base = (contract.COB_TPDO1 if tx else contract.COB_RPDO1) + 0x100 * i + self.node_id
        maps = list(self._default_maps[tx].get(i, []))
        if tx:
            cob = base | _RTR_NOT_ALLOWED | (0 if maps else _PDO_INVALID)
        else:
            cob = base | (0 if maps else _PDO_INVALID)
        return _Pdo(i + 1, tx, cob, 1 if maps else 255, maps)

    def _add_pdo_od(self) -> None:
        od = self.od
        for p in self._rpdos + self._tpdos:
            com = (0x1800 if p.tx else 0x1400) + p.n - 1
            mp = (0x1A00 if p.tx else 0x1600) + p.n - 1
            kind = "TPDO" if p.tx else "RPDO"
            r = od.record(com, f"{kind}{p.n} communication parameter")
            r.sub(0, "Highest sub-index supported", UNSIGNED8, "ro", 6 if p.tx else 2)
            r.sub(1, "COB-ID", UNSIGNED32, "rw", getter=lambda p=p: p.cob,
                  setter=lambda v, p=p: self._set_pdo_cob(p, v), default=p.cob)
            r.sub(2, "Transmission type", UNSIGNED8, "rw", getter=lambda p=p: p.ttype,
                  setter=lambda v, p=p: self._set_pdo_ttype(p, v), default=p.ttype)
            if p.tx:
                r.sub(3, "Inhibit time", UNSIGNED16, "rw", getter=lambda p=p: p.inhibit,
                      setter=lambda v, p=p: setattr(p, "inhibit", v), default=0)
                r.sub(5, "Event timer", UNSIGNED16, "rw", getter=lambda p=p: p.event_ms,
                      setter=lambda v, p=p: self._set_event_timer(p, v), default=0)
                r.sub(6, "SYNC start value", UNSIGNED8, "rw", getter=lambda p=p: p.sync_start,
                      setter=lambda v, p=p: setattr(p, "sync_start", v), default=0)
            r = od.record(mp, f"{kind}{p.n} mapping parameter")
            r.sub(0, "Number of mapped objects", UNSIGNED8, "rw", getter=lambda p=p: p.count,
                  setter=lambda v, p=p: self._set_map_count(p, v), default=p.count)
            for k in range(1, 9):
                r.sub(k, f"Mapped object {k}", UNSIGNED32, "rw", getter=lambda p=p, k=k: p.maps[k - 1],
                      setter=lambda v, p=p, k=k: self._set_map_entry(p, k, v), default=p.maps[k - 1])

    # -------------------------------------------------------------- PDO config
    def _pdo_guard(self, p: _Pdo) -> None:
        if p.valid:
            raise SdoAbort(ABORT_UNSUPPORTED_ACCESS, f"PDO {p.n} must be invalid (COB-ID bit 31) to change it")

    def _set_pdo_cob(self, p: _Pdo, v: int) -> None:
        new_valid = not v & _PDO_INVALID
        if p.valid and new_valid and (v & 0x7FF) != p.cob_id:
            raise SdoAbort(ABORT_VALUE_RANGE, "COB-ID of a valid PDO cannot change; invalidate it first")
        if v & 0x20000000:
            raise SdoAbort(ABORT_VALUE_RANGE, "29-bit COB-IDs are not supported")
        self.app.catch_up()
        p.cob = v
        p.pending = None
        self._wire()
        self._reschedule_event_timer(p)

    def _set_pdo_ttype(self, p: _Pdo, v: int) -> None:
        if 241 <= v <= 253:
            raise SdoAbort(ABORT_VALUE_RANGE, f"transmission type {v} not supported")
        p.ttype = v
        p.sync_count = 0
        p.pending = None
        self._wire()
        self._reschedule_event_timer(p)

    def _set_event_timer(self, p: _Pdo, v: int) -> None:
        p.event_ms = v
        self._reschedule_event_timer(p)

    def _set_map_count(self, p: _Pdo, v: int) -> None:
        if v > 8:
            raise SdoAbort(ABORT_VALUE_RANGE, f"at most 8 mapped objects, got {v}")
        self._pdo_guard(p)
        old = p.count
        p.count = v
        try:
            self._compile(p)
        except SdoAbort:
            p.count = old
            self._compile(p)
            raise

    def _set_map_entry(self, p: _Pdo, k: int, v: int) -> None:
        self._pdo_guard(p)
        if p.count != 0:
            raise SdoAbort(ABORT_UNSUPPORTED_ACCESS, "set the number of mapped objects to 0 first")
        if v:
            self._mapped_entry(v, p.tx)
        p.maps[k - 1] = v

    def _mapped_entry(self, m: int, tx: bool) -> Entry:
        index, sub, bits = m >> 16, (m >> 8) & 0xFF, m & 0xFF
        try:
            e = self.od.entry(index, sub)
        except SdoAbort:
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} does not exist") from None
        if not e.pdo or e.dtype not in _FMT:
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} cannot be mapped")
        if not tx and e.access in ("ro", "const"):
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} is read-only, not RPDO-mappable")
        if bits != e.size_bits:
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} is {e.size_bits} bits, mapping says {bits}")
        return e

    def _compile(self, p: _Pdo) -> None:
        entries = [self._mapped_entry(m, p.tx) for m in p.maps[:p.count]]
        fmt = "<" + "".join(_FMT[e.dtype] for e in entries)
        st = struct.Struct(fmt)
        if st.size > 8:
            raise SdoAbort(ABORT_PDO_LENGTH, f"mapping is {st.size * 8} bits, more than 64")
        p.entries = entries
        p.struct = st
        p.nbytes = st.size
        p.sample, p.apply = _pdo_codec(st, entries)

    def _wire(self) -> None:
        """Rebuild the receive handler table from the current COB-IDs and NMT state."""
        h: Dict[int, Callable[[bytes], None]] = {}
        nid = self.node_id
        h[contract.COB_NMT] = self._on_nmt
        self._sync_tpdos = [p for p in self._tpdos if p.valid and p.count and p.ttype <= 240]
        self._sync_rpdos = [p for p in self._rpdos if p.valid and p.count and p.ttype <= 240]
        if self.nmt in (NMT_PREOP, NMT_OP):
            h[contract.COB_SDO_RX + nid] = self._on_sdo
        if self.nmt == NMT_OP:
            h[self._sync_cob & 0x7FF] = self._on_sync
            for p in self._rpdos:
                if p.valid and p.count:
                    h[p.cob_id] = (lambda data, p=p: self._on_rpdo(p, data))
        for i in range(1, 5):
            v = self.od.entry(0x1016, i).value
            node = (v >> 16) & 0x7F
            if node and v & 0xFFFF:
                h[contract.COB_HEARTBEAT + node] = (lambda data, node=node: self._on_heartbeat(node, data))
        self.port.set_handlers(h)

    # ------------------------------------------------------------------ NMT
    def _boot(self) -> None:
        self.nmt = NMT_PREOP
        self.app.on_boot()
        self._wire()
        self.send(contract.COB_HEARTBEAT + self.node_id, b"\x00", _HB_QUEUE)   # boot-up

    def _on_nmt(self, data: bytes) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id) or self.nmt == NMT_INIT:
            return
        cs = data[0]
        self.app.catch_up()
        was_op = self.nmt == NMT_OP
        if cs == 0x01:
            self.nmt = NMT_OP
        elif cs == 0x02:
            self.nmt = NMT_STOPPED
        elif cs == 0x80:
            self.nmt = NMT_PREOP
        elif cs in (0x81, 0x82):
            # Reset communication leaves OPERATIONAL like any NMT change (0x6007 applies: the
            # last target must not stay in force with no RPDOs); reset node restarts the
            # application, which switches the power stage off anyway.
            if was_op and cs == 0x82:
                self.app.on_connection_lost()
            self._reset(application=cs == 0x81)
            return
        else:
            return
        if was_op and self.nmt != NMT_OP:
            self.app.on_connection_lost()
        self._wire()

    def _reset(self, application: bool) -> None:
        self.od.reset(0x1000, 0x1FFF)
        for p in self._rpdos + self._tpdos:
            fresh = self._default_pdo(p.n - 1, p.tx)
            p.cob, p.ttype, p.maps, p.count = fresh.cob, fresh.ttype, fresh.maps, fresh.count
            p.inhibit = p.event_ms = p.sync_start = 0
            p.pending = None
            self._compile(p)
            self._reschedule_event_timer(p)
        self._sync_cob = contract.COB_SYNC
        self._hb_seen.clear()
        if application:
            self.od.reset(0x2000, 0x9FFF)      # manufacturer and device profile areas
            self.app.on_reset_application()
            self.errors.clear()
        self.nmt = NMT_INIT
        self._wire()
        self.clock.call_later(self.boot_us if application else 1000, self._boot)

    def _set_hb_producer(self, ms: int) -> None:
        if self._hb_timer is not None:
            self._hb_timer.cancel()
            self._hb_timer = None
        if ms:
            self._hb_timer = self.clock.call_every(ms * 1000, self._heartbeat)

    def _heartbeat(self) -> None:
        self.send(contract.COB_HEARTBEAT + self.node_id, bytes([_HB_BYTE[self.nmt]]), _HB_QUEUE)

    def _hb_consumer_changed(self, _v: int) -> None:
        self._hb_seen.clear()
        self._wire()

    def _on_heartbeat(self, node: int, data: bytes) -> None:
        first = node not in self._hb_seen
        self._hb_seen[node] = self.clock.now_us
        if first and self._hb_check is None:
            self._schedule_hb_check()

    def _hb_timeouts(self) -> Dict[int, int]:
        out = {}
        for i in range(1, 5):
            v = self.od.entry(0x1016, i).value
            node, ms = (v >> 16) & 0x7F, v & 0xFFFF
            if node and ms:
                out[node] = ms * 1000
        return out

    def _schedule_hb_check(self) -> None:
        timeouts = self._hb_timeouts()
        due = [self._hb_seen[n] + t for n, t in timeouts.items() if n in self._hb_seen]
        self._hb_check = self.clock.call_at(max(min(due), self.clock.now_us), self._hb_expire) if due else None

    def _hb_expire(self) -> None:
        self._hb_check = None
        now = self.clock.now_us
        for node, t in self._hb_timeouts().items():
            seen = self._hb_seen.get(node)
            if seen is not None and now - seen >= t:
                del self._hb_seen[node]                 # monitoring restarts with the next heartbeat
                self._comm_error(ERR_HEARTBEAT)
        self._schedule_hb_check()

    def _comm_error(self, code: int) -> None:
        self.app.catch_up()
        self.app.on_comm_error(code)
        if self.nmt == NMT_OP:
            behaviour = self.od.entry(0x1029, 1).value
            if behaviour == 0:
                self.nmt = NMT_PREOP
            elif behaviour == 2:
                self.nmt = NMT_STOPPED
            self._wire()

    # ----------------------------------------------------------------- frames
    def _on_sdo(self, data: bytes) -> None:
        self.app.catch_up()        # reads see the state of this instant
        self.sdo.on_request(data)

    def _sdo_send(self, data: bytes) -> None:
        self.port.send(contract.COB_SDO_TX + self.node_id, data)

    def _set_sync_cob(self, v: int) -> None:
        self._sync_cob = v & 0x7FF
        self._wire()

    def _on_sync(self, data: bytes) -> None:
        self.app.catch_up()
        self.sync_count += 1
        send = self.port.send
        for p in self._sync_tpdos:
            if p.ttype == 0:
                payload = p.sample()
                if payload != p.last:
                    p.last = payload
                    send(p.cob & 0x7FF, payload)
            else:
                p.sync_count += 1
                if p.sync_count >= p.ttype:
                    p.sync_count = 0
                    send(p.cob & 0x7FF, p.sample())
        for p in self._sync_rpdos:
            if p.pending is not None:
                data, p.pending = p.pending, None
                p.apply(data)

    def _on_rpdo(self, p: _Pdo, data: bytes) -> None:
        if len(data) < p.nbytes:
            self.emcy(ERR_PDO_LENGTH)
            return
        self.rx_pdo_count += 1
        if p.ttype <= 240:
            p.pending = data
        else:
            self.app.catch_up()
            p.apply(data)

    def _reschedule_event_timer(self, p: _Pdo) -> None:
        if p.timer is not None:
            p.timer.cancel()
            p.timer = None
        if p.tx and p.valid and p.count and p.ttype >= 254 and p.event_ms:
            p.timer = self.clock.call_every(p.event_ms * 1000, self._event_tpdo, p)

    def _event_tpdo(self, p: _Pdo) -> None:
        if self.nmt == NMT_OP:
            self.app.catch_up()
            self.port.send(p.cob_id, p.sample())
