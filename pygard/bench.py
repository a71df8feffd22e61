"""``gard bench``: speed and memory of the core, measured, not assumed.

Step times are measured in C around each ``gard_ctrl_step`` call
(clock_gettime, so ~20-40 ns of timer cost is included in every figure) on
input sequences recorded from closed-loop runs of each mode on each
2200 x 1700 map; the controller is re-created so the replay sees exactly the
recorded states. Percentiles are over all steps of one run.
"""
from __future__ import annotations

import datetime
import json
import os
import platform
import time

import numpy as np

from . import benchmaps, maps
from .sim import guarantees
from ._gard import ffi, lib
from .core import ControlParams, Controller, Plant, SpringForceMap
from .errors import check

DT_S = 0.001
ZONE_MM = 12.0
MODES = ["powered", "transparent", "aan_hard", "aan_soft", "guided"]


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "system": platform.platform(), "date": datetime.date.today().isoformat()}


def _start(name: str):
    return {"line": (100.0, 212.5), "circle": (275.0 + 180.0, 212.5), "maze": (12.5, 12.5)}[name]


def mode_params(mode: str) -> ControlParams:
    """The parameters of the accuracy experiments (pygard.sim.experiments), with
    Powered at the motors' full 160 mm/s."""
    p = ControlParams(mass_kg=3.0, friction_mu=0.02, k_n_per_mm=1.0, c_n_s_per_mm=0.02)
    if mode == "powered":
        p = p.replace(path_speed_mm_s=160.0)
    if mode == "guided":
        p = p.replace(path_speed_mm_s=50.0, mass_kg=2.0)
    return p


def _record(mrm, spring, mode, n, start):
    c = Controller(mrm, mode_params(mode), spring=spring if mode in ("aan_soft", "guided") else None)
    c.set_mode(mode, start)
    t = np.arange(n) * DT_S
    # The hand sweeps a circle of 150 mm through the map at up to ~160 mm/s.
    cx, cy = start
    targets = np.column_stack([cx + 150 * np.sin(1.0 * t), cy + 150 * np.sin(0.7 * t)])
    tr = c.run(n, DT_S, start, Plant(), hand_target_mm=targets, hand_k_n_per_mm=0.3, hand_f_max_n=40.0)
    inputs = ffi.new("gard_ctrl_input_t[]", n)
    buf = np.frombuffer(ffi.buffer(inputs), dtype=np.float32).reshape(n, 7)
    buf[:, 0:2] = tr.pos_mm
    buf[:, 2:4] = tr.vel_mm_s
    buf[:, 4:6] = tr.force_n
    buf[:, 6] = DT_S
    speed = np.hypot(*tr.vel_mm_s.T)
    return inputs, float(speed.max())


def time_steps(mrm, spring, mode, n=20000, start=(0.0, 0.0)) -> dict:
    inputs, vmax = _record(mrm, spring, mode, n, start)
    c = Controller(mrm, mode_params(mode), spring=spring if mode in ("aan_soft", "guided") else None)
    c.set_mode(mode, start)
    ns = np.zeros(n, dtype=np.uint64)
    check(lib.gard_bench_steps(c.cdata, inputs, n, ffi.from_buffer("uint64_t[]", ns)), "bench steps")
    ns = ns.astype(np.float64)
    return {"median": float(np.median(ns)), "p99": float(np.percentile(ns, 99)),
            "p9999": float(np.percentile(ns, 99.99)), "max": float(ns.max()),
            "mean": float(ns.mean()), "max_speed_mm_s": vmax}


def time_spring(mrm, method, repeat) -> float:
    s = SpringForceMap(mrm, ZONE_MM, method=method, build=False)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        s.build()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3)


def time_edit(mrm, spring, repeat=21) -> dict:
    """50 x 50 mm edits (alternately paint and erase) with the spring field
    update, across the map; median and max in microseconds."""
    rng = np.random.default_rng(0)
    x1, y1 = mrm.extent_mm[1], mrm.extent_mm[3]
    total, edit_only = [], []
    for i in range(repeat):
        x = rng.uniform(10, x1 - 60)
        y = rng.uniform(10, y1 - 60)
        t0 = time.perf_counter_ns()
        r = mrm.rect(x, y, x + 50, y + 50, permitted=bool(i % 2 == 0))
        t1 = time.perf_counter_ns()
        spring.update(r)
        t2 = time.perf_counter_ns()
        total.append((t2 - t0) / 1e3)
        edit_only.append((t1 - t0) / 1e3)
    return {"median": float(np.median(total)), "max": float(np.max(total)),
            "map_edit_median": float(np.median(edit_only))}


def run(quick: bool = False, progress=None) -> dict:
    n = 4000 if quick else 20000
    out = {"machine": machine(), "dt_s": DT_S, "zone_mm": ZONE_MM,
           "map_cells": [benchmaps.W, benchmaps.H], "map_res_mm": benchmaps.RES,
           "params": {m: mode_params(m).as_dict() for m in MODES},
           "step_ns": {m: {} for m in MODES}, "spring_map_ms": {}, "spring_map_paper_ms": {},
           "edit_update_us": {}, "map_bytes": {}, "paper_step_ns": 10000.0}
    for name, make in benchmaps.ALL.items():
        if progress:
            progress(f"map {name}")
        mrm = make()
        spring = SpringForceMap(mrm, ZONE_MM)
        out["map_bytes"][name] = {"byte_per_cell": mrm.width * mrm.height,
                                  "bitpacked": (mrm.width * mrm.height + 7) // 8,
                                  "tiled": mrm.bytes_used, "spring_tiled": spring.bytes_used}
        out["spring_map_ms"][name] = time_spring(mrm, "distance", 3 if quick else 7)
        out["spring_map_paper_ms"][name] = time_spring(mrm, "paper", 1 if quick else 3)
        for mode in MODES:
            if progress:
                progress(f"  {mode}")
            out["step_ns"][mode][name] = time_steps(mrm, spring, mode, n, _start(name))
        out["edit_update_us"][name] = time_edit(mrm, spring, 7 if quick else 21)
    soft = out["step_ns"]["aan_soft"]
    out["summary"] = {
        "soft_median_ns": max(v["median"] for v in soft.values()),
        "soft_p99_ns": max(v["p99"] for v in soft.values()),
        "maze_over_line_median": soft["maze"]["median"] / soft["line"]["median"],
        "spring_map_ms_max": max(out["spring_map_ms"].values()),
        "edit_update_us_max_median": max(v["median"] for v in out["edit_update_us"].values()),
    }
    out["mcu_typical_map_bytes"] = typical_mcu_map()
    out["target"] = target_figures()
    out["guarantees"] = guarantees.measure(seeds=1 if quick else 3, seconds=2.0 if quick else 4.0,
                                           progress=progress)
    if progress:
        progress("HIL realtime factor")
    hil = hil_realtime_factor(3.0 if quick else 10.0)
    out["hil_realtime_factor"] = hil["realtime_factor"]
    out["hil"] = hil
    if progress:
        progress("app in the browser")
    from .app import bench as app_bench

    out["app"] = app_bench.run(quick)
    return out


def typical_mcu_map() -> dict:
    """A typical trajectory for the MCU: a 100 mm-radius circle, 0.5 mm band,
    on a 0.25 mm map of the whole 650 x 550 mm workspace."""
    m = maps.from_implicit(maps.circle(100.0, (325.0, 275.0)), 0.5, (0, 650, 0, 550), 0.25)
    spring = SpringForceMap(m, ZONE_MM, shift=2)
    return {"map_cells": [m.width, m.height], "map_tiled": m.bytes_used,
            "byte_per_cell": m.width * m.height, "spring_shift2_tiled": spring.bytes_used,
            "spring_res_mm": spring.res_mm}


def main(as_json: bool, quick: bool) -> int:
    import sys

    res = run(quick, progress=None if as_json else (lambda s: print(s, file=sys.stderr)))
    if as_json:
        print(json.dumps(res, indent=1))
    else:
        s = res["summary"]
        print(f"soft-boundary step: median {s['soft_median_ns']:.0f} ns, p99 {s['soft_p99_ns']:.0f} ns "
              f"(paper 10000 ns); maze/line {s['maze_over_line_median']:.2f}")
        print(f"spring map (2200x1700, 12 mm): {s['spring_map_ms_max']:.1f} ms; "
              f"50x50 mm edit + spring update: {s['edit_update_us_max_median']:.0f} us")
        print(f"HIL (firmware + 2 drives + 3 ADCs + patient, 1 kHz): {res['hil_realtime_factor']:.1f}x real time")
        for kind, g in res["guarantees"]["kinds"].items():
            line = (f"  {kind:9s} breach (cells) " + " ".join(f"{m} {v:.2f}" for m, v in g["max_breach_cells"].items())
                    + f"; recovery from a cell out {g['recovery_ms_one_cell']['max']:.0f} ms"
                    + f"; soft-zone wall crossings {g.get('soft_wall_crossings', 0)} in {g.get('soft_runs', 0)} runs")
            if "stuck_fraction" in g:
                line += (f"; stuck {g['stuck_fraction']:.3f} of {g['pushes']} pushes; Powered completed "
                         f"{g['powered_completed']:.2f} of {g['powered_runs']} runs")
            print(line)
        a = res["app"]
        if a.get("available"):
            print(f"app in the browser: {a['messages_per_s']} telemetry msg/s, sample-to-browser "
                  f"{a['latency_ms']['median']}/{a['latency_ms']['p99']} ms (median/p99), click round trip "
                  f"{a['click_round_trip_ms']['median']} ms, {a['frame_rate_hz']} frames/s")
        else:
            print(f"app figures: {a['why']}")
        for mode, per in res["step_ns"].items():
            print(f"  {mode:12s} " + "  ".join(f"{k}: {v['median']:.0f}/{v['p99']:.0f} ns" for k, v in per.items()))
        t = res.get("target", {})
        if t.get("available"):
            print(f"STM32F405: flash {t['flash_bytes']} B, RAM {t['ram_total_bytes']} B, tick stack "
                  f"{t['tick_stack_bytes']} B")
            if t.get("tick_instructions_worst") is not None:
                print(f"  worst tick {t['tick_instructions_worst']} instructions "
                      f"({t['tick_instructions_worst_phase']}), worst RUNNING tick "
                      f"{t.get('tick_instructions_worst_running_steady')}; worst RUNNING ms with the CAN "
                      f"interrupts {t.get('cpu_instructions_per_ms_worst_running')} = "
                      f"{100 * t.get('cpu_fraction_worst_running_at_168mhz', 0):.1f} % at 168 MHz, 1 CPI")
        else:
            print(f"STM32F405 figures: {t.get('why', 'not built')}")
    return 0


def target_figures(build_dir="build/stm32f405") -> dict:
    """Cortex-M4F figures from the cross build (scripts/target_size.py) and the
    QEMU smoke run's instruction count (scripts/target_smoke.sh, -icount
    shift=3: 8 ns per instruction). Absent when the cross build was not made."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    elf = root / build_dir / "firmware" / "gard_stm32f405.elf"
    if not elf.exists():
        return {"available": False, "why": f"{elf} not built (cmake --preset stm32f405; scripts/target_smoke.sh)"}
    r = subprocess.run([sys.executable, str(root / "scripts" / "target_size.py"), "--elf", str(elf)],
                       capture_output=True, text=True, cwd=root)
    out = {"available": True}
    if r.returncode in (0, 1) and r.stdout.strip():
        rep = json.loads(r.stdout)
        out.update({k: rep[k] for k in ("flash_bytes", "ram_bytes", "ccm_bytes", "ram_total_bytes",
                                         "tick_stack_bytes")})
        out["budget_ok"] = rep["ok"]
        out["can_isr_code_instructions"] = rep["stack"].get("isr_code_instructions")
    smoke = root / build_dir / "target-smoke.txt"
    if smoke.exists():
        m = re.search(r"AAN soft boundary, (\d+) steps: (\d+) us in all, worst step (\d+) us", smoke.read_text())
        if m:
            steps, us, worst = int(m.group(1)), int(m.group(2)), int(m.group(3))
            instr = us * 1000 / 8 / steps  # icount shift=3: 8 ns per instruction
            out["core_step_instructions_mean"] = instr
            out["core_step_instructions_worst"] = worst * 1000 / 8  # 1 us resolution = 125 instructions
            out["core_step_fraction_of_1khz_tick_at_168mhz"] = instr / 168e6 / 1e-3
        t = re.search(r"tick duration max (\d+) us", smoke.read_text())
        if t:  # the device with absent CAN/ADCs (QEMU): every tick a stopped one
            out["tick_instructions_worst_stopped_smoke"] = int(t.group(1)) * 1000 / 8
    out.update(tick_cost_figures(root / build_dir))
    isr = out.get("can_isr_code_instructions")
    steady = out.get("tick_instructions", {}).get("running_aan_soft")
    if isr and steady and "tick_instructions_worst_running_steady" in out:
        # The bxCAN interrupts, which QEMU cannot run: one pass of each
        # handler's code per frame (static length) plus 12 cycles of
        # exception entry and exit, for a RUNNING tick's frames.
        calls = steady["calls"]
        per_tick = (calls["can_send"] * (isr["can_tx"] + 12)
                    + calls["can_receive"] * (isr["can_rx0"] + 12))
        out["can_isr_instructions_per_tick_bound"] = per_tick
        out["cpu_instructions_per_ms_worst_running"] = out["tick_instructions_worst_running_steady"] + per_tick
        out["cpu_fraction_worst_running_at_168mhz"] = out["cpu_instructions_per_ms_worst_running"] / 168e3
    out.setdefault("tick_instructions_worst", None)
    return out


def tick_cost_figures(build: "Path") -> dict:
    """Instructions per control tick on the Cortex-M4F, by state and mode.

    Two QEMU runs of scripts/target_smoke.sh: gard_fw_tick_cost.elf counts
    the firmware's own instructions per tick (the port's buffers and
    configuration, fake drives and ADCs, HAL callbacks excluded) and the HAL
    calls it makes per tick; the STM32F405 smoke run counts the port's HAL
    code per call. A phase's worst tick is bounded by its worst firmware
    tick plus its most calls of each kind times that call's cost."""
    import re

    out: dict = {}
    tc, smoke = build / "target-tick-cost.txt", build / "target-smoke.txt"
    if not tc.exists() or not smoke.exists():
        return out
    h = re.search(r"^hal_cost (.*)$", smoke.read_text(), re.M)
    if not h:
        return out
    words = h.group(1).split()
    hal = {k: int(v) for k, v in zip(words[::2], words[1::2])}
    phases = {}
    for m in re.finditer(r"^tick_cost (\S+) ticks (\d+) median (\d+) p99 (\d+) max (\d+) calls (.*)$",
                         tc.read_text(), re.M):
        w = m.group(6).split()
        calls = {k: int(v) for k, v in zip(w[::2], w[1::2])}
        hal_max = sum(n * hal.get(k, 0) for k, n in calls.items())
        phases[m.group(1)] = {"ticks": int(m.group(2)), "firmware_median": int(m.group(3)),
                              "firmware_p99": int(m.group(4)), "firmware_max": int(m.group(5)),
                              "hal_max": hal_max, "worst": int(m.group(5)) + hal_max, "calls": calls}
    if not phases:
        return out
    out["tick_instructions"] = phases
    out["hal_instructions_per_call"] = hal
    worst = max(phases.items(), key=lambda kv: kv[1]["worst"])
    out["tick_instructions_worst"] = worst[1]["worst"]
    out["tick_instructions_worst_phase"] = worst[0]
    running = {k: v for k, v in phases.items() if k.startswith("running_")}
    steady = {k: v for k, v in running.items() if "background" not in k}
    if steady:
        out["tick_instructions_worst_running_steady"] = max(v["worst"] for v in steady.values())
    out["tick_fraction_of_1khz_at_168mhz_worst"] = out["tick_instructions_worst"] / 168e3
    for key, pat in (("background_paint_instructions", r"^background_paint instructions (\d+)"),
                     ("background_tile_instructions_max", r"^background_step tiles \d+ median \d+ max (\d+)")):
        m = re.search(pat, tc.read_text(), re.M)
        if m:
            out[key] = int(m.group(1))
    return out


def hil_realtime_factor(seconds: float = 10.0, seed: int = 1) -> dict:
    """Emulated seconds per wall second of the full HIL loop: the C firmware
    (host port) at 1 kHz in Transparent Mode with both CiA 402 drives, three
    pin-level ADS1232s and a patient pulling the handle round a circle."""
    import math

    from gard_emulator.patient import SpringHand
    from gard_emulator.rig import Rig, RigConfig

    from .sim.hil import EmulatedDevice

    m = maps.from_area(lambda X, Y: -np.ones_like(X), (0, 650, 0, 550), 1.0)
    ctrl = Controller(m, ControlParams(mass_kg=3.0, workspace_min_mm=(5, 5), workspace_max_mm=(645, 545)))
    rig = Rig(RigConfig(seed=seed))
    dev = EmulatedDevice(rig, ctrl)
    t0 = time.perf_counter()
    boot_s = dev.boot_and_home()
    boot_wall = time.perf_counter() - t0
    dev.move_to(325.0, 275.0, 100.0)
    rig.set_patient(SpringHand(lambda t: (325.0 + 80.0 * math.cos(t), 275.0 + 80.0 * math.sin(t)),
                               stiffness_n_per_mm=0.3, tremor_n=0.5))
    dev.run("transparent")
    t0 = time.perf_counter()
    dev.run_for(seconds)
    wall = time.perf_counter() - t0
    vmax = float(np.hypot(*rig.velocity_mm_s()))
    return {"realtime_factor": seconds / wall, "emulated_s": seconds, "wall_s": wall,
            "boot_and_home_factor": boot_s / boot_wall, "state": dev.state, "ticks": dev.ticks,
            "final_speed_mm_s": vmax}
