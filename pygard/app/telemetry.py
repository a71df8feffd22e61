"""One telemetry set of the device as the app sees it, and the tap that hands
each set to the app the moment it arrives (no polling, no recording buffer).

The controller sends its telemetry as five TPDOs every event-timer period
(0x1800:5, 10 ms = 100 Hz by default, docs/device-od.md); TPDO5 is the last of
a set. ``pygard.device.GardDevice`` decodes TPDO1..4 into its latest values as
they arrive; the tap subscribes a second callback to TPDO5 on the same
canopen network, so the device client stays the only decoder of the frames.
(What the tap would like from ``pygard.device``: a public per-set callback,
``GardDevice.on_telemetry``; until then it reads the client's latest values.)

Time: a game must be deterministic in the device's time, and the TPDOs carry
none, but the device sends exactly one set per period: set ``n`` is at
``n * period_s`` of device time. ``wall_s`` is the CAN timestamp of the set's
last frame (python-can's reception time; the emulator's bridge stamps it when
the device puts it on the bus), the start of the sample-to-browser latency.
"""
from __future__ import annotations

import struct
import threading
from dataclasses import dataclass
from typing import Callable

from ..core import MODE_NAMES
from ..device import FAULTS, STATES, TPDO5_COB, GardDevice

# 0x2503 status flags (TPDO4 byte 3), docs/device-od.md
STATUS_FLAGS = {"homed": 1 << 0, "move_arrived": 1 << 1, "in_soft_zone": 1 << 2, "blocked": 1 << 3,
                "upload_staged": 1 << 4, "pc_heartbeat_missing": 1 << 5}


@dataclass(frozen=True)
class Sample:
    """One telemetry set: what the device measured and decided in one period."""

    seq: int                      # sets since the tap started
    t_s: float                    # device time: seq x period
    wall_s: float                 # when the set reached the PC (time.time() clock)
    pos_mm: tuple                 # (x, y) homed position
    vel_mm_s: tuple
    force_n: tuple                # (fx, fy) at the handle
    target_mm_s: tuple            # desired velocity (the virtual dynamics' output)
    state: str                    # device state, docs/device-od.md 0x2000:1
    mode: str                     # running mode ("idle" when none)
    fault: str                    # first latched fault ("none")
    flags: int                    # 0x2503 status flags

    def flag(self, name: str) -> bool:
        return bool(self.flags & STATUS_FLAGS[name])

    def to_json(self) -> dict:
        return {"seq": self.seq, "t_s": round(self.t_s, 4), "wall_s": self.wall_s,
                "pos_mm": [round(v, 3) for v in self.pos_mm], "vel_mm_s": [round(v, 2) for v in self.vel_mm_s],
                "force_n": [round(v, 2) for v in self.force_n],
                "target_mm_s": [round(v, 2) for v in self.target_mm_s], "state": self.state,
                "mode": self.mode, "fault": self.fault,
                "flags": [k for k, b in STATUS_FLAGS.items() if self.flags & b]}


def sample(seq: int, t_s: float, wall_s: float, pos_mm=(0.0, 0.0), vel_mm_s=(0.0, 0.0), force_n=(0.0, 0.0),
           target_mm_s=(0.0, 0.0), state: str = "running", mode: str = "transparent", fault: str = "none",
           flags: int = 1) -> Sample:
    """A Sample from plain values (games' tests and scripted replays)."""
    return Sample(seq, t_s, wall_s, tuple(pos_mm), tuple(vel_mm_s), tuple(force_n), tuple(target_mm_s),
                  state, mode, fault, flags)


def _name(table, i: int) -> str:
    return table[i] if 0 <= i < len(table) else f"unknown {i}"


class TelemetryTap:
    """Calls ``on_sample(Sample)`` for every telemetry set, on the canopen
    notifier thread (keep it short: hand the sample to your own loop)."""

    def __init__(self, dev: GardDevice, period_s: float, on_sample: Callable[[Sample], None]):
        self.dev = dev
        self.period_s = float(period_s)
        self.on_sample = on_sample
        self.seq = 0
        self._lock = threading.Lock()
        self._active = True
        dev.network.subscribe(TPDO5_COB, self._on_tpdo5)

    def _on_tpdo5(self, can_id, data, timestamp) -> None:
        if not self._active:
            return
        latest = self.dev.latest  # decoded by the client from TPDO1..4 of this set
        state, mode, fault, flags = latest["status"]
        with self._lock:
            seq = self.seq
            self.seq += 1
        s = Sample(seq=seq, t_s=seq * self.period_s, wall_s=float(timestamp), pos_mm=tuple(latest["pos"]),
                   vel_mm_s=tuple(latest["vel"]), force_n=tuple(latest["force"][:2]),
                   target_mm_s=struct.unpack("<ff", bytes(data[:8])), state=_name(STATES, state),
                   mode=MODE_NAMES.get(mode, f"unknown {mode}"), fault=_name(FAULTS, fault), flags=flags)
        self.on_sample(s)

    def close(self) -> None:
        self._active = False
        try:
            self.dev.network.unsubscribe(TPDO5_COB, self._on_tpdo5)
        except (KeyError, ValueError):
            pass
