"""A small pure-Python controller that drives the rig only through the HAL of docs/hil-contract.md.

It stands in for the C firmware until that exists, to prove the models can
be driven through exactly the contract's interface: it boots the drives
(SDO configuration of PDO mapping, heartbeat, mode; NMT start; the CiA 402
controlword sequence), sends SYNC and RPDOs every tick, reads the three
ADS1232 by bit-banging (26-SCLK offset calibration first), and homes axes
with its own state machine in velocity mode (seek, back off, latch, pull
off).  Deliberately simple; it is test equipment, not the firmware.
"""

from __future__ import annotations

import struct
from collections import deque
import math
from typing import Callable, Dict, List, Optional, Tuple

from gard_emulator import contract as C

_RPDO1 = struct.Struct("<Hi")
_TPDO1 = struct.Struct("<Hi")
_I32 = struct.Struct("<i")


def _signed24(v: int) -> int:
    return v - (1 << 24) if v & 0x800000 else v


class SdoError(RuntimeError):
    pass


class _Sdo:
    """Non-blocking expedited SDO client: one request in flight per node."""

    def __init__(self, hal, node: int):
        self.hal = hal
        self.node = node
        self.queue: deque = deque()
        self.inflight: Optional[Tuple] = None
        self.results: List[Tuple[int, int, object]] = []
        self.errors: List[Tuple[int, int, int]] = []

    def write(self, index: int, sub: int, value: int, size: int) -> None:
        self.queue.append(("w", index, sub, value, size))

    def read(self, index: int, sub: int = 0) -> None:
        self.queue.append(("r", index, sub, None, None))

    @property
    def idle(self) -> bool:
        return not self.queue and self.inflight is None

    def service(self) -> None:
        if self.inflight is not None or not self.queue:
            return
        req = self.queue.popleft()
        kind, index, sub, value, size = req
        if kind == "w":
            cmd = 0x23 | ((4 - size) << 2)
            payload = value.to_bytes(size, "little", signed=value < 0) + bytes(4 - size)
        else:
            cmd = 0x40
            payload = bytes(4)
        self.hal.can_send(C.COB_SDO_RX + self.node, struct.pack("<BHB", cmd, index, sub) + payload)
        self.inflight = req

    def on_response(self, data: bytes) -> None:
        if self.inflight is None:
            return
        kind, index, sub, _v, _s = self.inflight
        self.inflight = None
        cmd = data[0]
        if cmd == 0x80:
            self.errors.append((index, sub, struct.unpack_from("<I", data, 4)[0]))
        elif kind == "r" and cmd & 0xE3 == 0x43:
            n = 4 - ((cmd >> 2) & 3)
            self.results.append((index, sub, int.from_bytes(data[4:4 + n], "little")))


class _AxisHoming:
    SEEK_MM_S = 20.0
    LATCH_MM_S = 2.0
    PULL_OFF_MM = 1.0
    BACKOFF_MAX_MM = 5.0
    DEBOUNCE = 3            # consecutive equal reads (ticks)

    def __init__(self, master: "PythonMaster", axis: str, travel_mm: float):
        self.m = master
        self.axis = axis
        self.travel_mm = travel_mm
        self.state = "idle"
        self.alarm: Optional[str] = None
        self.zero_counts: Optional[int] = None
        self._stable = 0
        self._level = 0
        self._start_counts = 0
        self._backoff_from = 0

    def _debounced(self, pin: int) -> int:
        lvl = self.m.hal.gpio_read(pin)
        if lvl == self._level:
            self._stable += 1
        else:
            self._level = lvl
            self._stable = 1
        return self._level if self._stable >= self.DEBOUNCE else -1

    def start(self) -> None:
        self.state = "seek"
        self._start_counts = self.m.position_counts[self.axis]

    def step(self) -> float:
        """Velocity command (mm/s) for this tick."""
        pin = C.LIMIT_X if self.axis == "x" else C.LIMIT_Y
        pos = self.m.position_counts[self.axis]
        cpm = C.counts_per_mm()
        lvl = self._debounced(pin)
        if self.state == "seek":
            if abs(pos - self._start_counts) > 1.5 * self.travel_mm * cpm:
                return self._alarm("switch not found within 1.5x travel")
            if lvl == 1:
                self.state = "backoff"
                self._backoff_from = pos
                return 0.0
            return -self.SEEK_MM_S
        if self.state == "backoff":
            if abs(pos - self._backoff_from) > self.BACKOFF_MAX_MM * cpm:
                return self._alarm("switch still engaged after backing off")
            if lvl == 0:
                self.zero_counts = pos
                self.state = "pulloff"
                return 0.0
            return self.LATCH_MM_S
        if self.state == "pulloff":
            if (pos - self.zero_counts) >= self.PULL_OFF_MM * cpm:
                if self.m.hal.gpio_read(pin):
                    return self._alarm("switch still engaged after pull-off")
                self.state = "homed"
                return 0.0
            return self.LATCH_MM_S * 2
        return 0.0

    def _alarm(self, why: str) -> float:
        self.state = "alarm"
        self.alarm = why
        return 0.0


class PythonMaster:
    NODES = (C.NODE_X, C.NODE_Y)

    def __init__(self, hal, adc_channels=("x", "y", "z"), heartbeat_ms: int = 100,
                 consumer_timeout_ms: int = 300,
                 velocity_fn: Optional[Callable[[float], Tuple[float, float]]] = None):
        self.hal = hal
        self.velocity_fn = velocity_fn
        self.heartbeat_ms = heartbeat_ms
        self.consumer_timeout_ms = consumer_timeout_ms
        self.phase = "wait_boot"
        self.booted: set = set()
        self.sdo: Dict[int, _Sdo] = {n: _Sdo(hal, n) for n in self.NODES}
        self.statusword: Dict[int, int] = {n: 0 for n in self.NODES}
        self.position_counts = {"x": 0, "y": 0}
        self.velocity_counts = {"x": 0, "y": 0}
        self.tpdo_count = {n: 0 for n in self.NODES}
        self.emcy: List[Tuple[int, int, int]] = []
        self.command_mm_s = {"x": 0.0, "y": 0.0}
        self._last_cw = {n: 0 for n in self.NODES}
        self.adc_channels = adc_channels
        self.adc_state = {k: "wait_first" for k in adc_channels}
        self.adc_codes: Dict[str, List[int]] = {k: [] for k in adc_channels}
        self.homing: Dict[str, _AxisHoming] = {
            "x": _AxisHoming(self, "x", C.TRAVEL_X_MM), "y": _AxisHoming(self, "y", C.TRAVEL_Y_MM)}
        self._last_hb = -10**9
        self.ticks = 0
        self.frames_in = 0
        self.log: List[Tuple[int, str]] = []

    # -------------------------------------------------------------- set-up
    def attach(self) -> None:
        """Reset-state pins, ADCs on (80 SPS, gain 128), power stage on, tick registered."""
        h = self.hal
        h.gpio_write(C.ADC_SPEED, 1)
        h.gpio_write(C.ADC_GAIN0, 1)
        h.gpio_write(C.ADC_GAIN1, 1)
        h.gpio_write(C.ADC_PDWN, 1)
        h.gpio_write(C.DRIVE_ENABLE, 1)
        h.set_tick(self.tick)

    def _configure(self, node: int) -> None:
        s = self.sdo[node]
        s.write(0x1017, 0, self.heartbeat_ms, 2)
        s.write(0x1016, 1, (C.NODE_CONTROLLER << 16) | self.consumer_timeout_ms, 4)
        for com, mp, cob, maps, ttype in (
                (0x1400, 0x1600, C.COB_RPDO1 + node, [0x60400010, 0x60FF0020], 1),
                (0x1800, 0x1A00, C.COB_TPDO1 + node, [0x60410010, 0x60640020], 1),
                (0x1801, 0x1A01, C.COB_TPDO2 + node, [0x606C0020], 1)):
            tx = com >= 0x1800
            rtr = 0x40000000 if tx else 0
            s.write(com, 1, 0x80000000 | rtr | cob, 4)
            s.write(mp, 0, 0, 1)
            for i, m in enumerate(maps, 1):
                s.write(mp, i, m, 4)
            s.write(mp, 0, len(maps), 1)
            s.write(com, 2, ttype, 1)
            s.write(com, 1, rtr | cob, 4)
        s.write(0x6060, 0, C.MODE_CSV, 1)
        s.read(0x6061, 0)

    # ---------------------------------------------------------------- tick
    def tick(self) -> None:
        h = self.hal
        now = h.now_us()
        self.ticks += 1
        self._drain()
        if self.phase != "wait_boot" and now - self._last_hb >= self.heartbeat_ms * 1000:
            self._last_hb = now
            h.can_send(C.COB_HEARTBEAT + C.NODE_CONTROLLER, bytes([0x05]))
        if self.phase == "wait_boot":
            if self.booted >= set(self.NODES):
                for n in self.NODES:
                    self._configure(n)
                self._set_phase("configure")
        elif self.phase == "configure":
            if all(s.idle for s in self.sdo.values()):
                errs = [e for s in self.sdo.values() for e in s.errors]
                if errs:
                    self._set_phase("error")
                    self.log.append((now, f"SDO aborts {errs}"))
                    return
                h.can_send(C.COB_NMT, bytes([0x01, 0x00]))
                self._set_phase("enable")
        for s in self.sdo.values():
            s.service()
        if self.phase in ("enable", "run"):
            h.can_send(C.COB_SYNC, b"")
            if self.phase == "run" and self.velocity_fn is not None:
                self.command_mm_s["x"], self.command_mm_s["y"] = self.velocity_fn(now * 1e-6)
            for node, axis in ((C.NODE_X, "x"), (C.NODE_Y, "y")):
                hm = self.homing[axis]
                if hm.state not in ("idle", "homed", "alarm"):
                    self.command_mm_s[axis] = hm.step()
                cw = self._controlword(node)
                v = int(round(self.command_mm_s[axis] * C.counts_per_mm()))
                h.can_send(C.COB_RPDO1 + node, _RPDO1.pack(cw, v))
            if self.phase == "enable" and all(self.statusword[n] & 0x6F == 0x27 for n in self.NODES):
                self._set_phase("run")
        self._service_adcs()

    def _set_phase(self, phase: str) -> None:
        self.phase = phase
        self.log.append((self.hal.now_us(), phase))

    def _controlword(self, node: int) -> int:
        sw = self.statusword[node]
        if sw & 0x4F == 0x08:                             # fault: reset needs a 0 -> 1 edge on bit 7
            self._last_cw[node] = 0x00 if self._last_cw[node] == 0x80 else 0x80
            return self._last_cw[node]
        self._last_cw[node] = self._state_cw(sw)
        return self._last_cw[node]

    @staticmethod
    def _state_cw(sw: int) -> int:
        if sw & 0x4F == 0x40:
            return 0x06                                   # switch on disabled -> shutdown
        if sw & 0x6F == 0x21:
            return 0x07                                   # ready -> switch on
        return 0x0F                                       # switched on / enabled -> enable operation

    def _drain(self) -> None:
        h = self.hal
        while True:
            f = h.can_receive()
            if f is None:
                return
            self.frames_in += 1
            cid, data = f
            node = cid & 0x7F
            fn = cid & 0x780
            if fn == C.COB_HEARTBEAT and data == b"\x00":
                self.booted.add(node)
            elif fn == C.COB_TPDO1 and node in self.statusword:
                sw, pos = _TPDO1.unpack(data)
                self.statusword[node] = sw
                self.position_counts["x" if node == C.NODE_X else "y"] = pos
                self.tpdo_count[node] += 1
            elif fn == C.COB_TPDO2 and node in self.statusword:
                self.velocity_counts["x" if node == C.NODE_X else "y"] = _I32.unpack(data)[0]
            elif fn == C.COB_SDO_TX and node in self.sdo:
                self.sdo[node].on_response(data)
            elif fn == C.COB_EMCY and node in self.statusword and len(data) == 8:
                self.emcy.append((h.now_us(), node, struct.unpack_from("<H", data)[0]))

    # ---------------------------------------------------------------- ADCs
    def read_word(self, channel: str, pulses: int = 25) -> int:
        sclk, dout = C.ADC_PINS[channel]
        w, r = self.hal.gpio_write, self.hal.gpio_read
        v = 0
        for i in range(pulses):
            w(sclk, 1)
            if i < 24:
                v = (v << 1) | r(dout)
            w(sclk, 0)
        return _signed24(v)

    def _service_adcs(self) -> None:
        r = self.hal.gpio_read
        for k in self.adc_channels:
            st = self.adc_state[k]
            if r(C.ADC_PINS[k][1]) != 0:
                continue
            if st == "wait_first":
                self.read_word(k, pulses=26)            # first data: run the offset calibration
                self.adc_state[k] = "calibrating"
            else:
                self.adc_state[k] = "running"
                self.adc_codes[k].append(self.read_word(k))


def bench_master(hal) -> PythonMaster:
    """The test master moving the handle on a circle at 20 mm/s (for ``gard_emulator.bench --master``)."""
    return PythonMaster(hal, velocity_fn=lambda t: (20.0 * math.cos(0.25 * t), 20.0 * math.sin(0.25 * t)))
