"""``pygard.device``: the PC side of a GARD controller, over CANopen.

The controller is CANopen node 0x10 (docs/device-od.md, firmware/gard.eds). This
client uses the python ``canopen`` package on any python-can interface — the
``virtual`` interface for the emulator, socketcan/pcan/... for hardware; the
code is the same. It configures the device with SDO, uploads and edits maps,
selects modes, streams the TPDO telemetry into numpy arrays, records sessions
and turns EMCY frames and SDO aborts into exceptions.

    from pygard.device import GardDevice
    with GardDevice.connect("virtual", "gard") as dev:
        dev.wait_state("homing"); dev.home(); dev.wait_state("ready")
        dev.upload_map(mrm); dev.set_params(path_speed_mm_s=40); dev.run("powered")
        tel = dev.record(5.0)
"""
from __future__ import annotations

import dataclasses
import struct
import threading
import time
import zlib
from typing import Callable, Optional

import numpy as np

from . import od as device_od
from .. import maps, resources
from .telemetry import Telemetry
from ..core import MODES, SPRING_METHODS, ControlParams, MotionRestrictionMap
from ..names import FAULTS, MOTION_FLAG_ARRIVED, STATES, fault_names
from ..errors import GardError, GardInvalidArgument, GardIOError, GardStateError, GardTimeout

NODE_ID = device_od.NODE_ID
RECORD_MAX_S = 3600.0  # longest record(): one therapy session; ~37 MB of rows at 100 Hz
# CiA 301's predefined connection set: function code + node id
COB_EMCY, COB_SDO_TX, COB_SDO_RX, COB_HEARTBEAT = 0x080, 0x580, 0x600, 0x700
COB_TPDO = (0x180, 0x280, 0x380, 0x480)  # TPDO1..4
TPDO5_COB = device_od.TPDOS[4][0]  # target velocity; no predefined COB-ID for a 5th TPDO (docs/device-od.md)
COB_RPDO = (0x200, 0x300)  # RPDO1 (leading point), RPDO2 (game target): device_od.RPDOS at NODE_ID
NMT_OPERATIONAL = "OPERATIONAL"  # canopen's name of the NMT start command's target state


def tpdo_cob_ids(node_id: int = NODE_ID) -> tuple:
    """The controller's five TPDOs (one tick's telemetry set, in order): the
    first four on the predefined COB-IDs of its node id, the fifth fixed."""
    return tuple(c + node_id for c in COB_TPDO) + (TPDO5_COB,)


def heard_cob_ids(node_id: int = NODE_ID) -> set:
    """The COB-IDs a PC listens to for one node (a PC adapter's acceptance
    filter): EMCY, SDO answers, heartbeat, TPDO1..4 (and TPDO5 of the controller)."""
    ids = {COB_EMCY + node_id, COB_SDO_TX + node_id, COB_HEARTBEAT + node_id}
    ids |= set(tpdo_cob_ids(node_id)[:4])
    if node_id == NODE_ID:
        ids.add(TPDO5_COB)
    return ids
EDS = resources.eds_path()


def abort_text(code: int) -> str:
    """CiA 301's words for an SDO abort code (the canopen package's table;
    firmware/include/gard_sdo_abort.h lists the codes the device answers)."""
    from canopen.sdo.exceptions import SdoAbortedError

    return SdoAbortedError.CODES.get(int(code), "abort")


# The objects by name (pygard/device/od.py, generated from firmware/od/objects.toml):
# the client holds no index, sub-index or type of its own.
OBJECTS = device_od.ENTRIES
PARAMS = device_od.PARAMS  # mode parameters, the names set_params takes
LIMITS = device_od.LIMITS  # clinician limits, the names set_limits takes
# the mode parameters the device has under ControlParams' own names (load())
SHARED_PARAMS = tuple(n for n in PARAMS if n in {f.name for f in dataclasses.fields(ControlParams)})
#: the device's own bounds of each clinician limit (the same sub-index one object on)
DEVICE_LIMITS = dict(zip(LIMITS, ("device_max_speed_mm_s", "device_max_force_n", "soft_min_x_mm",
                                  "soft_min_y_mm", "soft_max_x_mm", "soft_max_y_mm")))
WORK_DONE, WORK_QUEUED = 0, 1  # a work-status object (edit_status, commit_status); else an abort code
EDIT_SHAPES = {"disc": 1, "rect": 2, "polyline": 3}  # edit_shape's values (docs/device-od.md)


def _entry(name: str) -> device_od.Entry:
    try:
        return OBJECTS[name]
    except (KeyError, TypeError):
        raise GardInvalidArgument(f"unknown device object {name!r}; the object dictionary names "
                                  f"are in pygard.device.od.ENTRIES (docs/device-od.md)") from None


class GardDeviceError(GardError):
    """The device refused a request (SDO abort) or reported a fault (EMCY)."""

    def __init__(self, message, abort_code=None, fault=None):
        super().__init__(message)
        self.abort_code = abort_code
        self.fault = fault


def encode_map(mrm: MotionRestrictionMap) -> bytes:
    """A map in the upload encoding of docs/device-od.md (format 1: per row,
    the runs of permitted cells as LEB128 gap/length pairs; empty rows grouped)."""
    mask = mrm.to_mask()
    out = bytearray([1])

    def varint(v):
        while True:
            b = v & 0x7F
            v >>= 7
            if v:
                out.append(b | 0x80)
            else:
                out.append(b)
                return

    empty = 0
    for row in mask:
        d = np.diff(np.concatenate(([0], row.view(np.int8), [0])))
        starts = np.flatnonzero(d == 1)
        ends = np.flatnonzero(d == -1)
        if len(starts) == 0:
            empty += 1
            continue
        if empty:
            varint(0)
            varint(empty - 1)
            empty = 0
        varint(len(starts))
        prev_end = 0
        for s, e in zip(starts.tolist(), ends.tolist()):
            varint(s - prev_end)
            varint(e - s)
            prev_end = e
    if empty:
        varint(0)
        varint(empty - 1)
    return bytes(out)


def _sdo_client_class():
    """MatchingSdoClient, built on first use (canopen is imported lazily)."""
    global _MatchingSdoClient
    if _MatchingSdoClient is not None:
        return _MatchingSdoClient
    from canopen.sdo import SdoClient, SdoCommunicationError

    class MatchingSdoClient(SdoClient):
        """canopen's SDO client, taking only the answers to its own request.

        canopen 2.4 puts every frame on 0x580 + node into one queue and takes the
        first as the answer: a stray abort, another client's answer or an answer
        that came too late is taken for the answer to the request in flight (issue
        10). This client remembers what it asked (command, index:sub, toggle) and
        lets through only the frames that answer it; an abort counts only when it
        names the transfer. Everything else is dropped and counted in ``stray``.
        ``pump(ready, timeout_s)``, when given, waits for an answer in the
        emulator's virtual time instead of the wall clock (VirtualBench).
        """

        def __init__(self, rx_cobid, tx_cobid, od, pump=None):
            super().__init__(rx_cobid, tx_cobid, od)
            self._pump = pump
            self._want = None        # what answers the request in flight
            self._transfer = None    # (index, sub) of the open transfer
            self._block = False      # inside a block download
            self.stray = 0           # frames on our COB-ID that answered nothing of ours

        # -- what we asked ------------------------------------------------------
        def _expect(self, req: bytes) -> None:
            c = req[0]
            if self._block and c != 0x80:
                self._want = ("end",) if (c & 0xE3) == 0xC1 else ("ack",)
                return
            ccs = c >> 5
            index, sub = struct.unpack_from("<HB", req, 1)
            if ccs in (1, 2, 5, 6):                 # initiate: a new transfer
                self._transfer = (index, sub)
                self._block = ccs == 6
                self._want = {1: ("dl_init",), 2: ("ul_init",), 5: ("bul_init",),
                              6: ("blk_init",)}[ccs]
            elif ccs in (0, 3):                     # a segment, with its toggle
                self._want = ("dl_seg" if ccs == 0 else "ul_seg", (c >> 4) & 1)
            else:                                   # our abort: nothing comes back
                self._want = None
                self._transfer = None
                self._block = False

        def _answers(self, data: bytes) -> bool:
            want, tr = self._want, self._transfer
            if want is None or len(data) < 8:
                return False
            c = data[0]
            names = tr is not None and struct.unpack_from("<HB", data, 1) == tr
            if c == 0x80:
                return names
            kind = want[0]
            if kind == "dl_init":
                return c == 0x60 and names
            if kind == "ul_init":
                return (c & 0xE0) == 0x40 and names
            if kind == "blk_init":
                return (c & 0xE3) == 0xA0 and names
            if kind == "bul_init":
                return (c & 0xE0) == 0xC0 and names
            if kind == "dl_seg":
                return (c & 0xEF) == 0x20 and ((c >> 4) & 1) == want[1]
            if kind == "ul_seg":
                return (c & 0xE0) == 0x00 and ((c >> 4) & 1) == want[1]
            if kind == "ack":
                return c == 0xA2
            return c == 0xA1                        # block end

        # -- canopen's hooks ------------------------------------------------------
        def send_request(self, request):
            self._expect(bytes(request))
            super().send_request(request)

        def on_response(self, can_id, data, timestamp):
            data = bytes(data)
            if not self._answers(data):
                self.stray += 1
                return
            if data[0] == 0x80 or data[0] == 0xA1:
                self._block = False
            self._want = None                       # one answer per request
            super().on_response(can_id, data, timestamp)

        def abort(self, abort_code=0x08000000):
            """Abort the open transfer, naming it (CiA 301; canopen sends 0000:00)."""
            index, sub = self._transfer or (0, 0)
            request = bytearray(8)
            request[0] = 0x80
            struct.pack_into("<HBL", request, 1, index, sub, abort_code)
            self.send_request(request)

        def request_response(self, sdo_request):
            # A request that waits for an answer and is not the block end
            # opens a new exchange: a block download left behind (an error
            # raised past canopen) is over.
            if self._block and (sdo_request[0] & 0xE3) != 0xC1:
                self._block = False
            return super().request_response(sdo_request)

        def read_response(self):
            if self._pump is not None:
                self._pump(lambda: not self.responses.empty(), self.RESPONSE_TIMEOUT)
                if self.responses.empty():
                    raise SdoCommunicationError("No SDO response received")
            return super().read_response()

    _MatchingSdoClient = MatchingSdoClient
    return MatchingSdoClient


_MatchingSdoClient = None


class WallClock:
    """Time for GardDevice on real hardware: the device's time is the wall clock."""

    now = staticmethod(time.monotonic)
    sleep = staticmethod(time.sleep)
    pump = None  # SDO answers arrive on their own (python-can's notifier thread)

    @staticmethod
    def stamp(received_s: float) -> float:
        """The device time of a frame python-can received at ``received_s``."""
        return received_s


class BenchClock:
    """Time for GardDevice on a wall-paced emulator (EmulatedBench): the
    device's time is the rig's virtual clock, ``factor`` times the wall's."""

    pump = None

    def __init__(self, rig, factor: float):
        self.rig, self.factor = rig, float(factor)

    def now(self) -> float:
        return self.rig.now_us() / 1e6

    STALL_S = 2.0  # wall seconds without the rig's clock moving: the bench has stopped

    def sleep(self, seconds: float) -> None:
        """``seconds`` of the rig's time, however fast the machine paces it
        (a loaded machine runs the rig below ``factor``); returns early only
        when the rig's clock has stopped for STALL_S of the wall's."""
        end = self.now() + float(seconds)
        last, moved = self.now(), time.monotonic()
        while (now := self.now()) < end:
            if now != last:
                last, moved = now, time.monotonic()
            elif time.monotonic() - moved > self.STALL_S:
                return
            time.sleep(min(0.005, (end - now) / self.factor))

    def stamp(self, received_s: float) -> float:
        return self.now()  # the rig's time when the frame came in (python-can stamps the wall's)


class GardDevice:
    """A GARD controller on a CANopen network.

    Its SDO client takes only the answers to its own requests
    (MatchingSdoClient). ``clock`` is where time comes from: the wall clock
    (default) or an emulator's virtual time (VirtualBench). After
    :meth:`close` every method raises GardStateError."""

    def __init__(self, network, node_id: int = NODE_ID, eds=EDS, sdo_timeout_s: float = 2.0,
                 clock=None):
        import canopen

        self._closed = False
        self._clock = clock or WallClock()
        self.network = network
        self.node = canopen.RemoteNode(node_id, str(eds))
        sdo = _sdo_client_class()(COB_SDO_RX + node_id, COB_SDO_TX + node_id, self.node.object_dictionary,
                                  pump=self._clock.pump)
        self.node.sdo_channels = [sdo]
        self.node.sdo = sdo
        network.add_node(self.node)
        self.node.sdo.RESPONSE_TIMEOUT = sdo_timeout_s
        self.node_id = node_id
        self._lock = threading.Lock()
        self._rows: list = []
        self._latest = {"pos": (np.nan, np.nan), "vel": (np.nan, np.nan), "force": (np.nan, np.nan, np.nan),
                        "status": (0, 0, 0, 0)}
        self._recording = False
        self.emcy: list = []
        self.on_fault: Optional[Callable] = None
        self._pending_fault = None
        self._heartbeat = None  # the PC's heartbeat task (start_heartbeat)
        for cob, on_tpdo in zip(tpdo_cob_ids(node_id),
                                (self._tpdo1, self._tpdo2, self._tpdo3, self._tpdo4, self._tpdo5)):
            network.subscribe(cob, on_tpdo)
        network.subscribe(COB_EMCY + node_id, self._on_emcy)

    @classmethod
    def connect(cls, interface: str = "virtual", channel: str = "gard", bitrate: int = 1_000_000, **kw):
        """Open a python-can bus (any interface) and attach to node 0x10.
        GardInvalidArgument for an interface python-can does not know,
        GardIOError when the interface cannot be opened."""
        import can
        import canopen

        if not isinstance(interface, str) or interface not in can.VALID_INTERFACES:
            raise GardInvalidArgument(f"unknown CAN interface {interface!r}; python-can knows "
                                      f"{', '.join(sorted(can.VALID_INTERFACES))}")
        net = canopen.Network()
        try:
            net.connect(interface=interface, channel=channel, bitrate=bitrate)
        except (can.CanError, ImportError, OSError, ValueError, TypeError) as e:
            raise GardIOError(f"cannot open CAN interface {interface!r} channel {channel!r}: {e}") from None
        dev = cls(net, **kw)
        dev._owns_network = True
        return dev

    def close(self) -> None:
        """Stop the PC's heartbeat, leave the network (if this object opened it).
        Every later call raises GardStateError. Idempotent."""
        if self._closed:
            return
        self.stop_heartbeat()
        self._closed = True
        if getattr(self, "_owns_network", False):
            self.network.disconnect()

    def _check_open(self) -> None:
        if self._closed:
            raise GardStateError(f"GardDevice for node 0x{self.node_id:02X} is closed; connect again")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- SDO with clear errors ----------------------------------------------------
    def _sdo(self, fn, index, sub, *args):
        import canopen

        self._check_open()
        try:
            return fn(index, sub, *args)
        except canopen.SdoAbortedError as e:
            code = int(e.code)
            raise GardDeviceError(f"device refused 0x{index:04X}:{sub}: {abort_text(code)} "
                                  f"(0x{code:08X})", abort_code=code) from None
        except canopen.SdoCommunicationError as e:
            raise GardTimeout(f"no SDO answer from node 0x{self.node_id:02X} for 0x{index:04X}:{sub} ({e})") from None

    def _block_download(self, index: int, sub: int, data: bytes) -> None:
        with self.node.sdo.open(index, sub, "wb", size=len(data), block_transfer=True,
                                request_crc_support=True) as f:
            f.write(data)

    def get(self, name: str):
        """Read an object by its name (pygard.device.od.ENTRIES, docs/device-od.md)."""
        e = _entry(name)
        return self.read(e.index, e.sub, e.fmt)

    def set(self, name: str, value, raise_faults: bool = True) -> None:
        """Write an object by its name (as :meth:`write`)."""
        e = _entry(name)
        if e.fmt is None:
            raise GardInvalidArgument(f"{name} is a domain; it is written by its own call")
        self.write(e.index, e.sub, e.fmt, value, raise_faults)

    def read(self, index: int, sub: int, fmt: str):
        data = self._sdo(self.node.sdo.upload, index, sub)
        return struct.unpack("<" + fmt, data)[0]

    def write(self, index: int, sub: int, fmt: str, value, raise_faults: bool = True) -> None:
        """SDO download; a fault the device reported (EMCY) since the last
        command is raised here, after the write, so it is never missed."""
        self._sdo(self.node.sdo.download, index, sub, struct.pack("<" + fmt, value))
        if raise_faults:
            self._raise_pending_fault()

    # -- NMT, state, faults -----------------------------------------------------------
    def start(self) -> None:
        """NMT start: telemetry TPDOs and RPDOs on."""
        self._check_open()
        self.node.nmt.state = NMT_OPERATIONAL

    def _reachable(self) -> None:
        """A controller whose heartbeat says STOPPED serves no SDO (and has
        ended any running mode itself): NMT start first, so a safety command
        is carried and confirmed. The frames stay in order on the bus."""
        if self.node.nmt.state == "STOPPED":
            self.node.nmt.state = NMT_OPERATIONAL

    @property
    def state(self) -> str:
        return STATES[self.get("state")]

    @property
    def faults(self) -> list[str]:
        return fault_names(self.get("fault_mask"))

    @property
    def first_fault(self) -> str:
        """The root cause's name ("none" when no fault is latched)."""
        f = self.get("first_fault")
        return FAULTS[f] if f < len(FAULTS) else f"fault {f}"

    @property
    def homed(self) -> bool:
        return bool(self.get("homed"))

    @property
    def arrived(self) -> bool:
        """The last move_to reached its target (motion flags, 0x2000:6)."""
        return bool(self.get("motion_flags") & MOTION_FLAG_ARRIVED)

    def tick_timing(self, restart: bool = False) -> dict:
        """Object 0x2002: ticks since boot, the last and the longest tick (µs,
        the controller's own clock: real time on the MCU; 0 on the emulator,
        whose virtual time stands still while C runs) and the longest gap
        between ticks. restart=True zeroes both maxima after reading them."""
        t = {n: self.get(n) for n in ("ticks", "last_duration_us", "max_duration_us", "max_gap_us")}
        if restart:
            self.set("max_duration_us", 0)
            self.set("max_gap_us", 0)
        return t

    RESET_CAUSES = ("unknown", "power_on", "pin", "brown_out", "software", "watchdog",
                    "window_watchdog", "low_power")

    def platform(self) -> dict:
        """Object 0x2001: why the controller last reset ("watchdog" means its
        ticks stopped), and the brown-out / read-out protection levels its
        option bytes hold (None when the platform has none, e.g. emulated)."""
        cause = self.get("reset_cause")
        bor, rdp = self.get("brown_out_level"), self.get("readout_protect")
        return {"reset_cause": self.RESET_CAUSES[cause] if cause < len(self.RESET_CAUSES) else cause,
                "brown_out_level": None if bor == 0xFF else bor,
                "readout_protection": None if rdp == 0xFF else rdp}

    def wait_state(self, *states: str, timeout_s: float = 30.0, poll_s: float = 0.05) -> str:
        clock = self._clock
        t0 = clock.now()
        while True:
            s = self.state
            if s in states:
                return s
            if clock.now() - t0 > timeout_s:
                raise GardTimeout(f"device state {s!r} did not become {states} within {timeout_s} s "
                                  f"(faults: {self.faults or 'none'})")
            clock.sleep(poll_s)

    def _on_emcy(self, can_id, data, timestamp):
        if len(data) < 4:
            return
        code, reg, fault = struct.unpack_from("<HBB", data)
        self.emcy.append((timestamp, code, reg, fault))
        if code != 0:
            name = FAULTS[fault] if fault < len(FAULTS) else f"fault {fault}"
            self._pending_fault = GardDeviceError(f"device fault: {name} (EMCY 0x{code:04X})", fault=name)
            if self.on_fault is not None:
                self.on_fault(name, code)

    def _raise_pending_fault(self):
        e, self._pending_fault = self._pending_fault, None
        if e is not None:
            raise e

    def check_faults(self) -> None:
        """Raise the last EMCY fault not yet reported (faults are also events: on_fault)."""
        self._raise_pending_fault()

    # -- the PC's heartbeat (device 0x1016) --------------------------------------------------
    def start_heartbeat(self, node_id: int = 0x7F, period_s: float = 0.1,
                        consumer_ms: Optional[int] = None) -> None:
        """Send this PC's heartbeat (0x700 + node_id, state operational) every
        ``period_s`` and make the device watch it (0x1016:1): a mode running
        when no heartbeat came within ``consumer_ms`` of *device* time is a
        HOST_LINK fault (protective stop); outside RUNNING it is only
        reported (0x2503 bit 5, ``host_heartbeat_missing``). Default:
        10 periods, right when the device runs in real time. An emulator
        paced ``factor`` times faster than the wall clock (EmulatedBench)
        needs it given, e.g. ``consumer_ms=int(5 * period_s * 1000 * factor)``."""
        if not 1 <= node_id <= 0x7F or node_id in (self.node_id, 1, 2):
            raise GardInvalidArgument(f"PC node id {node_id:#x}: 1..0x7F, not the controller's or a drive's")
        if not period_s > 0:
            raise GardInvalidArgument(f"heartbeat period {period_s} s must be > 0")
        if consumer_ms is None:
            consumer_ms = int(round(10 * period_s * 1000))
        if not 0 < int(consumer_ms) <= 0xFFFF:
            raise GardInvalidArgument(f"consumer time {consumer_ms} ms: 1..65535")
        self._check_open()
        self.stop_heartbeat()
        self._heartbeat = self.network.send_periodic(COB_HEARTBEAT + node_id, bytes([0x05]), period_s)
        self.set("host_heartbeat", (node_id << 16) | int(consumer_ms))

    def stop_heartbeat(self) -> None:
        """Stop sending the PC's heartbeat (the device keeps watching: this is
        how a PC that died looks). No-op when none is running."""
        task, self._heartbeat = getattr(self, "_heartbeat", None), None
        if task is not None:
            task.stop()

    @property
    def host_heartbeat_missing(self) -> bool:
        """The device misses the PC's heartbeat (0x2503 bit 5)."""
        return bool(self.get("status_flags") & device_od.STATUS_FLAGS["pc_heartbeat_missing"])

    # -- commands ------------------------------------------------------------------------
    def _command(self, name: str, raise_faults: bool = True) -> None:
        self.set("command", device_od.COMMANDS[name], raise_faults)

    def home(self):
        self._command("home")

    def _safety_command(self, name: str, raise_faults: bool) -> None:
        """Halt / e-stop: they must get through. A controller that was put into
        NMT STOPPED (it then serves no SDO) since its last heartbeat is started
        and asked once more: at most two SDO timeouts in all."""
        self._reachable()
        try:
            self._command(name, raise_faults)
        except GardTimeout:
            self.node.nmt.state = NMT_OPERATIONAL
            self._command(name, raise_faults)

    def halt(self):
        """Stop: a running mode ramps down to READY, a homing run is aborted,
        nothing happens in the other states. Answered even while another
        transfer holds the SDO channel (docs/device-od.md, "Safety commands")."""
        self._safety_command("halt", True)

    def tare(self):
        self._command("tare")

    def reset_fault(self):
        self._pending_fault = None
        self._command("reset_fault", raise_faults=False)

    def estop(self):
        """Protective stop from the host; the faults it causes are reported
        by check_faults() / on_fault, not raised here. Answered like halt()."""
        self._safety_command("estop", False)

    def run(self, mode: str) -> None:
        if mode not in MODES or mode == "idle":
            raise GardInvalidArgument(f"unknown mode {mode!r}; modes are {sorted(set(MODES) - {'idle'})}")
        self.set("mode_select", MODES[mode])

    def move_to(self, x_mm: float, y_mm: float, speed_mm_s: float = 50.0, wait_s: Optional[float] = 30.0) -> None:
        self.set("move_x_mm", x_mm)
        self.set("move_y_mm", y_mm)
        self.set("move_speed_mm_s", speed_mm_s)
        self.set("move_go", 1)
        if wait_s:
            t0 = self._clock.now()
            while not self.arrived:
                if self._clock.now() - t0 > wait_s:
                    raise GardTimeout(f"move to ({x_mm}, {y_mm}) not finished within {wait_s} s")
                self._clock.sleep(0.02)

    def set_params(self, **values) -> None:
        """Mode parameters (0x2100), e.g. set_params(path_speed_mm_s=40, mass_kg=10)."""
        # The device refuses a direction of (0, 0) even transiently: write the
        # non-zero component of a new direction first.
        order = sorted(values, key=lambda k: (k.startswith("path_dir") and values[k] == 0, k))
        for name in order:
            value = values[name]
            if name not in PARAMS:
                raise GardInvalidArgument(f"unknown parameter {name!r}; known: {sorted(PARAMS)}")
            self.set(name, value)

    def load(self, controller) -> None:
        """The device takes a ``pygard.Controller``'s set-up: its map, resampled
        onto the device's own grid (map_info) and uploaded; the parameters the
        device has under the controller's names (0x2100), the path direction;
        the spring field's zone and method when it has one. The device keeps its
        own limits, workspace and drive lag (they describe the hardware)."""
        info = self.map_info()
        self.upload_map(maps.onto_grid(controller.map, int(info["width"]), int(info["height"]),
                                       float(info["res_mm"])))
        p = controller.params
        self.set_params(**{name: int(v) if isinstance(v, bool) else v
                           for name, v in ((n, getattr(p, n)) for n in SHARED_PARAMS)})
        self.set_params(path_dir_x=p.path_dir[0], path_dir_y=p.path_dir[1])
        if controller.spring is not None:
            self.set_params(zone_mm=controller.spring.zone_mm,
                            zone_method=SPRING_METHODS[controller.spring.method])

    def get_param(self, name: str):
        if name not in PARAMS:
            raise GardInvalidArgument(f"unknown parameter {name!r}; known: {sorted(PARAMS)}")
        return self.get(name)

    def set_limits(self, **values) -> None:
        """Clinician limits (0x2200): only outside RUNNING; no command may exceed them."""
        for name, value in values.items():
            if name not in LIMITS:
                raise GardInvalidArgument(f"unknown limit {name!r}; known: {sorted(LIMITS)}")
            self.set(name, value)

    def get_limit(self, name: str) -> float:
        if name not in LIMITS:
            raise GardInvalidArgument(f"unknown limit {name!r}; known: {sorted(LIMITS)}")
        return self.get(name)

    def device_limits(self) -> dict:
        """The device's own bounds of the clinician limits (0x2201: its maximum
        speed and force, its soft workspace), keyed like set_limits."""
        return {limit: self.get(own) for limit, own in DEVICE_LIMITS.items()}

    # -- maps ------------------------------------------------------------------------------
    def upload_map(self, mrm: MotionRestrictionMap, data: Optional[bytes] = None, crc: Optional[int] = None,
                   block: bool = True) -> float:
        """Upload and commit a map; returns the transfer time in seconds. The
        device keeps its old map on any error (bad CRC, malformed, too big).
        block: SDO block download (one acknowledgement per 127 segments, a
        CRC-16 over the transfer), else segmented."""
        data = encode_map(mrm) if data is None else data
        self.wait_commit(raise_refused=False)  # an MCU takes one commit at a time
        self.set("upload_width_cells", mrm.width)
        self.set("upload_height_cells", mrm.height)
        self.set("upload_res_mm", mrm.res_mm)
        self.set("upload_origin_x_mm", mrm.origin_mm[0])
        self.set("upload_origin_y_mm", mrm.origin_mm[1])
        t0 = self._clock.now()
        domain = OBJECTS["map_data"]
        if block:
            self._sdo(self._block_download, domain.index, domain.sub, data)
        else:
            self._sdo(self.node.sdo.download, domain.index, domain.sub, data, True)
        dt = self._clock.now() - t0
        self.set("upload_crc", zlib.crc32(data) if crc is None else crc)
        self.set("upload_commit", 1)
        self.wait_commit()
        return dt

    def wait_commit(self, timeout_s: float = 10.0, raise_refused: bool = True) -> None:
        """Block while an upload commit is queued (0x2310:10 = 1: an MCU decodes
        the map in its main loop); GardDeviceError with the abort code the
        commit ended in (bad CRC 0x05040004, malformed 0x08000020, too big
        0x05040005), the old map then kept. The host port commits inside the
        request, so this returns at once there."""
        self._wait_queued("commit_status", "map commit", timeout_s, raise_refused, 0.005)

    def map_info(self) -> dict:
        return {"width": self.get("map_width_cells"), "height": self.get("map_height_cells"),
                "res_mm": self.get("map_res_mm"), "crc": self.get("map_crc"),
                "generation": self.get("map_generation")}

    EDIT_DONE, EDIT_PENDING = WORK_DONE, WORK_QUEUED  # edit_status; any other value: the refusal's abort code

    def edit_status(self) -> int:
        """0x2320:8: 0 applied (or none), 1 queued (an MCU paints edits in its
        main loop), else the SDO abort code the edit ended in (map unchanged)."""
        return self.get("edit_status")

    def wait_edit(self, timeout_s: float = 2.0, raise_refused: bool = True) -> None:
        """Block while the last edit is queued; GardDeviceError with its abort
        code if the device refused it (e.g. 0x05040005: no room in the tile
        pool), or if it did not finish within timeout_s."""
        self._wait_queued("edit_status", "map edit", timeout_s, raise_refused, 0.002)

    def _wait_queued(self, name: str, what: str, timeout_s: float, raise_refused: bool,
                     poll_s: float) -> None:
        """Poll a work-status object (0 done, 1 queued, else the abort code
        the work ended in: 0x2320:8, 0x2310:10) until it is not queued."""
        t_end = self._clock.now() + timeout_s
        while True:
            st = self.get(name)
            if st != WORK_QUEUED:
                break
            if self._clock.now() > t_end:
                raise GardDeviceError(f"{what} still queued after {timeout_s} s")
            self._clock.sleep(poll_s)
        if st != WORK_DONE and raise_refused:
            raise GardDeviceError(f"device refused the {what}: {abort_text(st)} (0x{st:08X}); "
                                  "map unchanged", abort_code=st)

    def _edit(self, shape: str, permitted: bool, p, wait: bool = True) -> None:
        # A device that queues edits (the MCU) takes one at a time; an earlier
        # refusal was reported to the call that made that edit.
        self.wait_edit(raise_refused=False)
        self.set("edit_shape", EDIT_SHAPES[shape])
        self.set("edit_value", int(bool(permitted)))
        for i, v in enumerate(p):
            self.set(f"edit_p{i}_mm", v)
        self.set("edit_execute", 1)
        if wait:
            self.wait_edit()

    def edit_disc(self, cx_mm, cy_mm, radius_mm, permitted: bool = True) -> None:
        self._edit("disc", permitted, (cx_mm, cy_mm, radius_mm, 0.0))

    def edit_rect(self, x0_mm, y0_mm, x1_mm, y1_mm, permitted: bool = True) -> None:
        self._edit("rect", permitted, (x0_mm, y0_mm, x1_mm, y1_mm))

    def edit_polyline(self, points_mm, width_mm: float, permitted: bool = True) -> None:
        pts = np.asarray(points_mm, dtype="<f4").reshape(-1, 2)
        self.wait_edit(raise_refused=False)  # 0x2321 is the queued edit's until it is painted
        domain = OBJECTS["polyline_points"]
        self._sdo(self.node.sdo.download, domain.index, domain.sub, pts.tobytes(), len(pts) * 8 > 4)
        self._edit("polyline", permitted, (0.0, 0.0, width_mm, 0.0))

    # -- run-time inputs (RPDO) --------------------------------------------------------------
    def send_leading_point(self, x_mm: float, y_mm: float) -> None:
        self._check_open()
        self.network.send_message(COB_RPDO[0] + self.node_id, struct.pack("<ff", x_mm, y_mm))

    def send_game_target(self, x_mm: float, y_mm: float) -> None:
        self._check_open()
        self.network.send_message(COB_RPDO[1] + self.node_id, struct.pack("<ff", x_mm, y_mm))

    # -- telemetry (TPDO) ----------------------------------------------------------------------
    def _tpdo1(self, can_id, data, ts):
        self._latest["pos"] = struct.unpack("<ff", data[:8])

    def _tpdo2(self, can_id, data, ts):
        self._latest["vel"] = struct.unpack("<ff", data[:8])

    def _tpdo3(self, can_id, data, ts):
        self._latest["force"] = struct.unpack("<ff", data[:8]) + (0.0,)

    def _tpdo4(self, can_id, data, ts):
        self._latest["status"] = struct.unpack_from("<BBBB", data)

    def _tpdo5(self, can_id, data, ts):
        # The last TPDO of a tick's set: one telemetry row per set, stamped in the device's time.
        desired = struct.unpack("<ff", data[:8])
        if self._recording:
            with self._lock:
                self._rows.append((self._clock.stamp(ts), *self._latest["pos"], *self._latest["vel"],
                                   *self._latest["force"][:2], *self._latest["status"], *desired))

    @property
    def position_mm(self) -> tuple:
        return self._latest["pos"]

    @property
    def latest(self) -> dict:
        """The newest TPDO set as decoded so far: "pos" (mm), "vel" (mm/s), "force"
        (N, x y z), "status" (state, mode, first fault, flags); a TPDO5
        subscriber reads the set it completes."""
        return self._latest

    def record(self, seconds: Optional[float] = None, until: Optional[Callable[[], bool]] = None,
               poll_s: float = 0.02) -> Telemetry:
        """Collect the TPDO stream (>= 100 Hz) for ``seconds`` (finite, > 0,
        at most RECORD_MAX_S = 3600 s) of the device's clock, or until
        ``until()`` is true (e.g. an emulator's clock has advanced; GardTimeout
        after RECORD_MAX_S)."""
        if (seconds is None) == (until is None):
            raise GardInvalidArgument("record needs exactly one of seconds and until")
        if seconds is not None:
            if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.integer, np.floating)):
                raise GardInvalidArgument(f"record seconds must be a number, got {seconds!r}")
            if not (np.isfinite(seconds) and 0 < seconds <= RECORD_MAX_S):
                raise GardInvalidArgument(f"record seconds must be finite, > 0 and <= {RECORD_MAX_S:g}, "
                                          f"got {seconds!r}")
        self._check_open()
        clock = self._clock
        with self._lock:
            self._rows = []
        self._recording = True
        try:
            if until is None:
                clock.sleep(float(seconds))
            else:
                t0 = clock.now()
                while not until():
                    if clock.now() - t0 > RECORD_MAX_S:
                        raise GardTimeout(f"record: until() not true within {RECORD_MAX_S:g} s")
                    clock.sleep(poll_s)
        finally:
            self._recording = False
        with self._lock:
            a = np.array(self._rows, dtype=np.float64).reshape(-1, 13)
        # TPDO4: state, mode, first fault, status flags; TPDO5: the desired velocity
        return Telemetry(t_s=a[:, 0], pos_mm=a[:, 1:3], vel_mm_s=a[:, 3:5], force_n=a[:, 5:7],
                         state=a[:, 7].astype(int), mode=a[:, 8].astype(int), first_fault=a[:, 9].astype(int),
                         flags=a[:, 10].astype(int), desired_mm_s=a[:, 11:13])


class EmulatedBench:
    """The emulated device on a python-can virtual channel, paced against the
    wall clock so a CANopen master (pygard.device) can drive it like hardware:
    rig + firmware (pygard.sim.hil) + a python-can bridge + a background clock."""

    def __init__(self, controller, channel: str = "gard", factor: float = 5.0, seed: int = 1, patient=None,
                 all_frames: bool = False, mcu: bool = False):
        from gard_emulator.rig import Rig, RigConfig

        from ..sim.hil import EmulatedDevice

        # Like a PC adapter's acceptance filter: only the controller's frames
        # (the drives' 7 frames per ms would cost the PC side more than the
        # whole emulator). all_frames=True forwards everything.
        ids = heard_cob_ids(NODE_ID)
        self.rig = Rig(RigConfig(seed=seed), patient=patient, python_can_channel=channel,
                       python_can_filter=None if all_frames else ids.__contains__)
        # mcu=True: the firmware configured as the STM32F405 port (queued map
        # edits, one ADC word per tick), else the host port's defaults.
        self.device = EmulatedDevice(self.rig, controller,
                                     config=EmulatedDevice.MCU_CONFIG if mcu else None)
        self.channel = channel
        self.clock = BenchClock(self.rig, factor)  # GardDevice.connect(..., clock=bench.clock): the rig's time
        self.rig.start_realtime(factor)

    def close(self) -> None:
        self.rig.stop_realtime()
        self.device.close()
        self.rig.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RigClock:
    """Virtual time for GardDevice: sleeping runs the emulator (VirtualBench)."""

    def __init__(self, rig, step_us: int = 250):
        self.rig = rig
        self.step_us = int(step_us)

    def now(self) -> float:
        return self.rig.now_us() / 1e6

    def sleep(self, seconds: float) -> None:
        self.rig.run_for(max(1, int(round(float(seconds) * 1e6))))

    @staticmethod
    def stamp(received_s: float) -> float:
        return received_s  # RigNetwork stamps frames with the rig's time

    def pump(self, ready: Callable[[], bool], timeout_s: float) -> None:
        """Run the emulator until ready() or timeout_s of virtual time."""
        end = self.rig.now_us() + int(round(timeout_s * 1e6))
        while not ready() and self.rig.now_us() < end:
            self.rig.run_for(min(self.step_us, end - self.rig.now_us()))


def _rig_network_class():
    import can
    import canopen

    class RigNetwork(canopen.Network):
        """canopen on the emulator's in-process bus, in virtual time: a PC node
        whose frames enter arbitration like any other node's. It hears the
        frames of ``node_ids`` (a PC adapter's acceptance filter)."""

        def __init__(self, rig, node_ids=(NODE_ID,), name: str = "pc"):
            super().__init__(bus=None)
            self.rig = rig
            self.port = rig.bus.port(name, queue=False, tx_depth=256)
            ids = set()
            for n in node_ids:
                ids |= heard_cob_ids(n)
            self.port.set_handlers({cid: (lambda data, cid=cid: self._rx(cid, data)) for cid in ids})

        def _rx(self, can_id: int, data: bytes) -> None:
            self.notify(can_id, bytearray(data), self.rig.now_us() / 1e6)

        def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
            if self.port.send(can_id, bytes(data)) != 1:
                raise can.CanOperationError(f"PC transmit queue full or bus-off (0x{can_id:03X})")

        def send_periodic(self, can_id: int, data: bytes, period: float, remote: bool = False):
            timer = self.rig.clock.call_every(max(1, int(round(period * 1e6))),
                                              lambda: self.port.send(can_id, bytes(data)))

            class _Task:
                def stop(self_inner):
                    timer.cancel()
            return _Task()

        def disconnect(self) -> None:
            self.port.enabled = False

    return RigNetwork


class VirtualBench:
    """The emulated device and a CANopen master in one thread, in virtual time:
    rig + firmware (pygard.sim.hil.EmulatedDevice) + canopen on the rig's own bus.
    Deterministic (the same seed, the same frames) and as fast as the machine
    allows; :meth:`connect` gives a GardDevice whose waits run the emulator.
    ``mcu=True``: the firmware configured as the STM32F405 port."""

    def __init__(self, controller, seed: int = 1, patient=None, mcu: bool = False, rig_config=None,
                 device_class=None):
        from gard_emulator.rig import Rig, RigConfig

        from ..sim.hil import EmulatedDevice

        self.rig = Rig(rig_config or RigConfig(seed=seed), patient=patient)
        # device_class: an EmulatedDevice subclass (e.g. the HIL tests' wire monitor)
        self.device = (device_class or EmulatedDevice)(
            self.rig, controller, EmulatedDevice.MCU_CONFIG if mcu else None)
        self.clock = RigClock(self.rig)
        self._clients: list = []

    def connect(self, **kw) -> GardDevice:
        """A GardDevice on this bench (its own PC node on the bus)."""
        net = _rig_network_class()(self.rig, name=f"pc{len(self._clients)}")
        dev = GardDevice(net, clock=self.clock, **kw)
        dev._owns_network = True
        self._clients.append(dev)
        return dev

    def close(self) -> None:
        for d in self._clients:
            d.close()
        self.device.close()
        self.rig.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
