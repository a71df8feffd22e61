"""Emulator speed: realtime factor of the rig under firmware-like HAL traffic, and per-frame CAN costs.

``realtime_factor()`` runs the rig at 1 kHz with both drives in cyclic
synchronous velocity, three ADS1232 read by bit-banging at 80 SPS and a
patient model, and returns emulated seconds per wall second.  By default the
load is :class:`ReferenceTraffic`: exactly the HAL calls the firmware makes
per tick (SYNC, two RPDOs, draining TPDOs, DRDY polls, 25-SCLK reads, limit
reads, heartbeat) with no control computation, so the figure is the
emulator's own cost.  Pass ``master_factory`` to measure another load: a
callable taking the rig and returning an object whose ``attach()`` registers
its HAL traffic (the firmware itself on the rig is ``gard bench``'s HIL figure).

Run ``python -m gard_emulator.bench`` for a JSON report; ``--master
file.py:factory`` adds the figure for such a load.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
import struct
import time
from typing import Callable, Dict, Optional

from . import contract as C
from .patient import ForceNoise, SpringHand, circle
from .rig import Rig, RigConfig

__all__ = ["ReferenceTraffic", "realtime_factor", "frame_costs_us", "report"]

_RPDO = struct.Struct("<Hi")


class ReferenceTraffic:
    """Per-tick HAL traffic of the firmware, without its computation.

    Boot uses the drives' default PDO mapping (equal to the contract's), so
    no SDO; then NMT start and the controlword sequence over RPDO1.  The
    velocity command is a slow circle, so the drives never go quiet.
    """

    def __init__(self, rig: Rig):
        self.hal = rig
        self.booted = 0
        self.started = False
        self.sw = {C.NODE_X: 0, C.NODE_Y: 0}
        self.pos = {C.NODE_X: 0, C.NODE_Y: 0}
        self.vel = {C.NODE_X: 0, C.NODE_Y: 0}
        self.codes = {k: 0 for k in "xyz"}
        self.reads = 0
        self._n = 0
        self._adc = [(C.ADC_X_SCLK, C.ADC_X_DOUT, "x"), (C.ADC_Y_SCLK, C.ADC_Y_DOUT, "y"),
                     (C.ADC_Z_SCLK, C.ADC_Z_DOUT, "z")]

    def attach(self) -> None:
        h = self.hal
        for pin in (C.ADC_SPEED, C.ADC_GAIN0, C.ADC_GAIN1, C.ADC_PDWN, C.DRIVE_ENABLE):
            h.gpio_write(pin, 1)
        h.set_tick(self.tick)

    def tick(self) -> None:
        h = self.hal
        recv = h.can_receive
        while True:
            f = recv()
            if f is None:
                break
            cid, data = f
            fn, node = cid & 0x780, cid & 0x7F
            if fn == C.COB_TPDO1:
                self.sw[node], self.pos[node] = _RPDO.unpack(data)
            elif fn == C.COB_TPDO2:
                self.vel[node] = struct.unpack("<i", data)[0]
            elif fn == C.COB_HEARTBEAT and data == b"\x00":
                self.booted += 1
        self._n += 1
        send = h.can_send
        if self._n % 100 == 0:
            send(C.COB_HEARTBEAT + C.NODE_CONTROLLER, b"\x05")
        if not self.started:
            if self.booted >= 2:
                for node in (C.NODE_X, C.NODE_Y):          # mode 9 (CSV): one expedited SDO write
                    send(C.COB_SDO_RX + node, struct.pack("<BHBi", 0x2F, 0x6060, 0, C.MODE_CSV))
                send(C.COB_NMT, b"\x01\x00")
                self.started = True
        else:
            send(C.COB_SYNC, b"")
            t = h.now_us() * 1e-6
            for node, phase in ((C.NODE_X, 0.0), (C.NODE_Y, 1.5707963)):
                sw = self.sw[node]
                cw = 0x06 if sw & 0x4F == 0x40 else (0x07 if sw & 0x6F == 0x21 else 0x0F)
                v = int(40000.0 * math.sin(0.5 * t + phase))
                send(C.COB_RPDO1 + node, _RPDO.pack(cw, v))
        w, r = h.gpio_write, h.gpio_read
        for sclk, dout, k in self._adc:
            if r(dout) == 0:
                v = 0
                for _ in range(24):
                    w(sclk, 1)
                    v = (v << 1) | r(dout)
                    w(sclk, 0)
                w(sclk, 1)
                w(sclk, 0)
                self.codes[k] = v
                self.reads += 1
        r(C.LIMIT_X)
        r(C.LIMIT_Y)


def _default_patient():
    return SpringHand(circle((300.0, 250.0), 80.0, 8.0), stiffness_n_per_mm=0.3, tremor_n=0.5) + ForceNoise(3.8)


def realtime_factor(emulated_s: float = 10.0, seed: int = 0,
                    master_factory: Optional[Callable[[Rig], object]] = None,
                    warmup_s: float = 0.5, repeats: int = 3) -> float:
    """Emulated seconds per wall second (best of ``repeats``) for the full rig at 1 kHz."""
    best = 0.0
    for _ in range(repeats):
        rig = Rig(RigConfig(seed=seed), patient=_default_patient())
        master = (master_factory or ReferenceTraffic)(rig)
        master.attach()
        rig.run_for(int(warmup_s * 1e6))
        t0 = time.perf_counter()
        rig.run_for(int(emulated_s * 1e6))
        wall = time.perf_counter() - t0
        best = max(best, emulated_s / wall)
    return best


def frame_costs_us(n: int = 20000) -> Dict[str, float]:
    """Wall cost of one CAN frame: python-can virtual (deep copy per receiver) vs. the in-process bus."""
    import can

    from .canbus import CanBus
    from .clock import Clock

    out: Dict[str, float] = {}
    a = can.Bus(interface="virtual", channel="gard-bench", receive_own_messages=False)
    b = can.Bus(interface="virtual", channel="gard-bench", receive_own_messages=False)
    try:
        msg = can.Message(arbitration_id=0x181, data=b"\x27\x06\x00\x10\x00\x00", is_extended_id=False)
        t0 = time.perf_counter()
        for _ in range(n):
            a.send(msg)
            b.recv(0)
        out["python_can_virtual_send_recv_us"] = (time.perf_counter() - t0) / n * 1e6
    finally:
        a.shutdown()
        b.shutdown()
    clock = Clock()
    bus = CanBus(clock)
    tx = bus.port("tx")
    rx = bus.port("rx", queue=True, rx_depth=n + 1)
    data = b"\x27\x06\x00\x10\x00\x00"
    t0 = time.perf_counter()
    for _ in range(n):
        tx.send(0x181, data)
        clock.run_until(clock.now_us + 100)
        rx.recv()
    out["inprocess_send_deliver_recv_us"] = (time.perf_counter() - t0) / n * 1e6
    return out


def load_factory(spec: str) -> Callable[[Rig], object]:
    """``"path/to/file.py:name"`` -> the callable ``name`` defined in that file."""
    path, _, name = spec.rpartition(":")
    if not path or not name:
        raise ValueError(f"master spec must be 'file.py:callable', got {spec!r}")
    sys.path.insert(0, os.path.dirname(os.path.abspath(path)))
    mod_spec = importlib.util.spec_from_file_location("_bench_master", path)
    if mod_spec is None or mod_spec.loader is None:
        raise ValueError(f"cannot load {path!r}")
    mod = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(mod)
    try:
        return getattr(mod, name)
    except AttributeError:
        raise ValueError(f"{path!r} defines no {name!r}") from None


def report(emulated_s: float = 10.0, master: Optional[str] = None) -> Dict[str, float]:
    res = dict(frame_costs_us())
    rtf = realtime_factor(emulated_s)
    res["rig_realtime_factor_reference_traffic"] = rtf
    res["rig_us_per_emulated_ms_reference_traffic"] = 1000.0 / rtf
    if master:
        rtf = realtime_factor(emulated_s, master_factory=load_factory(master))
        res["rig_realtime_factor_master"] = rtf
        res["rig_us_per_emulated_ms_master"] = 1000.0 / rtf
    return res


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m gard_emulator.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="emulated seconds per measurement")
    ap.add_argument("--master", help="also measure a controller: 'file.py:factory' taking the rig")
    args = ap.parse_args(argv)
    print(json.dumps(report(args.seconds, args.master), indent=2))


if __name__ == "__main__":
    main()
