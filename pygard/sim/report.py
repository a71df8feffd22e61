"""``gard report``: the paper's experiments hardware-in-the-loop on both plants, with a report.

Runs the bundled scenarios (scenarios/*.toml) on the emulated device — the C
firmware with the c_core controller, CiA 402 drives, ADS1232s, switches and a
patient model in virtual time — on the ``ideal`` plant and on the
``hardware`` plant (gard_emulator.plant: the paper's parts with datasheet
imperfections), and for the error budget on ``ideal+<imperfection>`` for each
imperfection alone. It writes ``report.md`` with PNG plots, a table of our
figures on both plants beside the paper's, in the paper's metric, and the
budget, and prints the table. Where a target is missed the table says so;
nothing is tuned to the metric.

Scenarios are independent: they run in parallel processes (``jobs``), each a
deterministic function of its scenario and plant, so the results are the same
for any number of processes (tested).
"""
from __future__ import annotations

import json
import math
import multiprocessing
import os
import pickle
import shutil
import signal
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from gard_emulator import plant as P

from . import experiments as E
from .. import outputs, progress, resources
from . import scenario as S
from ..errors import GardError, GardInvalidArgument

SCENARIOS = resources.scenarios_dir()  # the bundled scenarios (package data)

PLANTS = ("ideal", "hardware")
BUDGET = tuple(f"ideal+{n}" for n in P.IMPERFECTIONS)   # each imperfection alone
QUICK_SCALE = 0.4          # --quick: durations x this (at least 2 s; the Fig. 10 hold whole)
FAR_BELOW = 3.0            # a hardware figure better than the paper's by more than this factor

# (scenario, what, metric key, paper figure, unit, better, measured) — one row each;
# measured: the paper's figure is a measurement (else a target: "within the ROM", R^2 of Fig. 10)
ROWS = [
    *[(f"powered_{s}", f"Fig. 6 Powered {s} MAE", "mae_mm", E.PAPER["powered_mae_mm"][s], "mm", "lower", True)
      for s in ("lemniscate", "circle", "hand_closed", "hand_line")],
    *[(f"transparent_{m}kg", f"Table 2 {m} kg velocity MAE {ax}", ("vel_mae_mm_s", i),
       E.PAPER["transparent_vel_mae_mm_s"][m][i], "mm/s", "lower", True)
      for m in (5, 10, 15, 20, 25, 30) for i, ax in enumerate("xy")],
    *[(f"aan_hard_{sh}_{str(n).replace('.', 'p')}N", f"Table 3 {sh} {n} N MAE", "mae_mm",
       E.PAPER["aan_hard_mae_mm"][(sh, float(n))], "mm", "lower", True)
      for sh in ("circle", "hand") for n in (0, 3.8, 7.7)],
    ("rom_transparent", "Fig. 8 ROM: max distance outside", "max_outside_mm", 0.25, "mm", "lower", False),
    ("spring_zone_hold", "Fig. 10 spring zone R^2 vs Hooke", "hooke_r2", 0.999, "", "higher", False),
    ("guided_circle", "§6.6 guided: max distance outside", "max_outside_mm", 0.25, "mm", "lower", False),
]
NOTES = {
    "transparent_10kg": ("Table 2: the firmware feeds the drives' identified velocity lag forward in free "
                         "motion (docs/firmware.md; 2 ms on the ideal plant, ~0 on the hardware plant's PI "
                         "loop); without it the ideal plant's error was 0.5-0.75 mm/s"),
    "rom_transparent": "target: within one 0.25 mm cell (the paper: 'remained within the ROM')",
    "guided_circle": "target: within one cell of the band",
    "spring_zone_hold": "target R^2 >= 0.999 (docs/experiments.md); the paper shows the curve only",
}
# What the hardware plant does not model, per figure: said where its figure is still far below
# the paper's (the paper's measurement is on its device with a human subject).
NOT_MODELLED = {
    "Fig. 6": ("the paper's control loop on a laptop (C#, USB to the MCU): its period and jitter are "
               "unstated, ours runs at 1 kHz on the MCU; its integer-offset IEVC (Algorithm 1; ours aims "
               "at the band's centre line, docs/experiments.md 'IEVC variants')"),
    "Table 2": ("the human subject's faster, less regular force (the paper's 5 kg error comes from the "
                "acceleration limit under it; our hand pulls smoothly round a circle) and the PC-to-MCU "
                "latency of the paper's set-up"),
    "Table 3": ("the subject's speed and hand (the paper: the error depends on speed, and its subject "
                "slowed down under noise) and the PC-in-the-loop control period"),
}


def _value(res, key):
    v = res[key[0]][key[1]] if isinstance(key, tuple) else res[key]
    return float("nan") if v is None else float(v)


def _handle_key(key):
    return key if isinstance(key, tuple) or key == "hooke_r2" else "handle_" + key


PLOTS = ("fig6_powered.png", "table2_transparent.png", "fig8_fig9_restriction.png", "fig10_spring.png",
         "error_budget.png")
# scenarios whose telemetry the plots need (the others keep only their metrics in memory)
PLOTTED = {"powered_lemniscate", "powered_circle", "powered_hand_closed", "powered_hand_line",
           "transparent_30kg", "aan_hard_circle_7p7N", "aan_hard_hand_7p7N", "rom_transparent"}


# -- running ---------------------------------------------------------------------------------
def _scenario(name: str, plant: str, scale: float) -> dict:
    sc = S.load(SCENARIOS / f"{name}.toml")
    if scale != 1.0:
        skip = sc.get("metrics", {}).get("skip_s", 0.0)
        sc["duration_s"] = max(2.0, sc["duration_s"] * scale, skip + 1.0)
        if sc.get("patient", {}).get("kind") == "hold":
            sc["duration_s"] = 28.0  # every hold point is needed
    S.set_plant(sc, plant)
    return sc


def _run_task(task, booted=None) -> tuple:
    """One scenario on one plant: (key, metrics, telemetry or None, CPU s, clinical metrics).
    ``booted``: a copy of the plant's booted device (pygard.sim.scenario.boot) to run on; without
    it (via device, or no fork) the run boots its own."""
    name, plant, scale, out, via, force, keep = task
    t0 = time.process_time()
    sc = _scenario(name, plant, scale)
    out = None if out is None else Path(out)
    if booted is None:
        res = S.run(sc, out, via=via, force=force)
    else:
        res = S.run_on(sc, S.build(sc), booted, out, force=force)
    cpu = time.process_time() - t0
    # the clinical metrics need the telemetry and the map: computed here, kept without them
    clinical = progress.scenario_metrics(res) if out is not None else None
    tel = res.pop("_telemetry")
    res.pop("_built")
    if keep:  # only what the plots draw
        tel = {k: np.asarray(getattr(tel, k)) for k in ("t_s", "pos_mm", "true_pos_mm", "vel_mm_s", "desired_mm_s")}
    return (name, plant), res, (tel if keep else None), cpu, clinical


CPU_S: dict = {}   # (name, plant) -> CPU seconds of its run (machine load, not a result)
BOOT_CPU_S: dict = {}  # (plant, seed) -> CPU seconds of booting the device the plant's runs fork from
CLINICAL: dict = {}  # (name, plant) -> progress.scenario_metrics of a shown plant's run


def _cost(task) -> float:
    """Rough emulated seconds x plant cost, to start the longest first (balance only)."""
    name, plant, scale = task[:3]
    d = _scenario(name, plant, scale)["duration_s"]
    return (d + 1.0) * (1.7 if "velocity_loop" in P.parse(plant).terms else 1.0)


def _boot_key(task) -> tuple:
    """(plant, seed): what the device a task's run starts from depends on (scenario.boot)."""
    name, plant, scale = task[:3]
    return plant, int(_scenario(name, plant, scale).get("seed", 1))


def run_tasks(tasks, jobs: int, progress=print) -> dict:
    """Run (name, plant, scale, out, via, force, keep) tasks on ``jobs`` processes.
    {(name, plant): (metrics, telemetry)} — the same for any ``jobs``.

    Via hil, the device is booted and homed once per (plant, seed) in this process, and every
    run is a process forked from it (os.fork: the child's copy of the emulator, the firmware's
    C memory and the virtual clock is the booted state, bit for bit, whatever the firmware's
    structures point at), at most ``jobs`` at a time, longest first. The run is then the one
    scenario.run would give (it boots the same device first; tested). Without fork (or via
    device) each run boots its own, in a pool of ``jobs`` processes (1: here)."""
    order = sorted(tasks, key=_cost, reverse=True)
    out = {}
    for t in tasks:  # nothing left from an earlier call
        CLINICAL.pop((t[0], t[1]), None)

    def done(i, r):
        (name, plant), res, tel, cpu, clinical = r
        out[(name, plant)] = (res, tel)
        CPU_S[(name, plant)] = cpu
        if clinical is not None:
            CLINICAL[(name, plant)] = clinical
        progress(f"[{i:3d}/{len(tasks)}] {name} on {plant}: {res['duration_s']:.0f} s emulated, "
                 f"final state {res['final_state']}")

    if hasattr(os, "fork") and all(t[4] == "hil" for t in tasks):
        _run_forked(order, jobs, done)
        return out
    if jobs <= 1:
        for i, t in enumerate(order, 1):
            done(i, _run_task(t))
        return out
    # fork: the workers inherit the loaded binding; every task builds its own rig and controller
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork")) as ex:
        for i, r in enumerate(ex.map(_run_task, order, chunksize=1), 1):
            done(i, r)
    return out


def _run_forked(order, jobs: int, done) -> None:
    """The tasks, each in a child forked from its plant's booted device (booted here, when the
    first task needing it starts); results come back pickled through a file per child."""
    _import_what_runs_import()
    booted = {}
    running = {}   # pid -> (task, result file)
    tmp = Path(tempfile.mkdtemp(prefix="gard-report-"))
    finished = 0

    def reap(block: bool) -> None:
        nonlocal finished
        while True:
            for pid in list(running):
                got, status = os.waitpid(pid, os.WNOHANG)
                if got == 0:
                    continue
                task, path = running.pop(pid)
                try:
                    kind, value = pickle.loads(path.read_bytes())
                except (OSError, EOFError, pickle.UnpicklingError):
                    raise GardError(f"the run of {task[0]} on {task[1]} ended without a result "
                                    f"(exit status {status})") from None
                if kind == "error":
                    raise value
                finished += 1
                done(finished, value)
                return
            if not block:
                return
            time.sleep(0.005)

    try:
        for n, task in enumerate(order):
            while len(running) >= jobs:
                reap(True)
            key = _boot_key(task)
            if key not in booted:   # (while up to jobs - 1 runs go on)
                t0 = time.process_time()
                booted[key] = S.boot(P.parse(key[0]), key[1])
                BOOT_CPU_S[key] = time.process_time() - t0
            path = tmp / f"{n}.pickle"
            running[_fork(lambda: _run_task(task, booted[key]), path)] = (task, path)
        while running:
            reap(True)
    finally:
        for pid in running:      # (an error or an interrupt: the other runs are not wanted)
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        shutil.rmtree(tmp, ignore_errors=True)


def _import_what_runs_import() -> None:
    """Import here what a run imports on first use — the metrics' scipy (pygard.metrics), the
    store's telemetry rate (progress.scenario_metrics) — so that the forked runs inherit it:
    imported in each child it cost ~3 CPU s per run (as much as a run of the ideal plant)."""
    import scipy.signal  # noqa: F401
    import scipy.spatial  # noqa: F401

    from ..store import telemetry  # noqa: F401


def _fork(fn, path: Path) -> int:
    """Run ``fn()`` in a forked child; its result (or exception) pickled into ``path``."""
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid:
        return pid
    code = 0
    try:   # the child: never returns into the parent's code
        try:
            result = ("ok", fn())
        except BaseException as e:  # noqa: BLE001 - handed to the parent, which raises it
            result = ("error", e)
        try:
            data = pickle.dumps(result)
        except Exception:  # an exception that does not pickle: its type and text
            e = result[1]
            data = pickle.dumps(("error", GardError(f"{type(e).__name__}: {e}")))
        path.write_bytes(data)
    except BaseException:  # noqa: BLE001
        code = 1
    finally:
        os._exit(code)


def plan(plant: str = "both", budget: bool = True, via: str = "hil", names=None):
    """The plants the table shows and the budget's plants, checked."""
    if plant == "both":
        plants = PLANTS
    else:
        try:
            plants = (P.parse(plant).spec,)
        except ValueError as e:
            raise GardInvalidArgument(f"--plant: {e}") from None
    if via not in ("hil", "device"):
        raise GardInvalidArgument(f"via must be 'hil' or 'device', got {via!r}")
    if via == "device" and any(not P.parse(p).ideal for p in plants):
        raise GardInvalidArgument("--via device runs the ideal plant only (pygard.device.EmulatedBench builds "
                                  "its own rig); give --plant ideal, or --via hil for both plants")
    # the budget compares runs with one another: it needs the deterministic path and both plants
    budget_plants = BUDGET if budget and plants == PLANTS and via == "hil" else ()
    known = sorted({r[0] for r in ROWS})
    names = known if names is None else sorted(set(names))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise GardInvalidArgument(f"unknown report scenario(s) {', '.join(unknown)}; they are {', '.join(known)}")
    return plants, budget_plants, names


def _dirname(plant: str) -> str:
    return plant.replace("+", "_plus_").replace("-", "_minus_")


def run_all(out_dir: Path, quick: bool = False, progress=print, via: str = "hil", force: bool = False,
            plant: str = "both", budget: bool = True, jobs=None, names=None, scale=None, docs=None) -> list:
    """The report into ``out_dir``; with ``docs`` (a file with the DOCS_BEGIN / DOCS_END lines,
    docs/experiments.md) its findings also go into that file, between those lines. Every refusal
    comes before the first run."""
    plants, budget_plants, names = plan(plant, budget, via, names)
    scale = (QUICK_SCALE if quick else 1.0) if scale is None else float(scale)
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise GardInvalidArgument(f"--jobs must be >= 1, got {jobs}")
    if docs is not None:
        if not budget_plants or scale != 1.0 or names != sorted({r[0] for r in ROWS}):
            raise GardInvalidArgument("--docs records the whole report: every scenario at full length on both "
                                      "plants with the error budget (no --quick, --plant or --no-budget)")
        docs = Path(docs)
        _doc_parts(docs)
    # every output is refused before the first run (links, or existing without force)
    out_dir = outputs.prepare_dir(out_dir, ["report.md", "results.json", *PLOTS, *map(_dirname, plants)], force=force)
    for p in plants:
        outputs.prepare_dir(out_dir / _dirname(p), names, force=force)
    t0 = time.time()
    tasks = [(n, p, scale, str(out_dir / _dirname(p) / n), via, force, n in PLOTTED) for p in plants for n in names]
    tasks += [(n, p, scale, None, via, force, False) for p in budget_plants for n in names]
    progress(f"{len(names)} scenarios on {len(plants) + len(budget_plants)} plants, {jobs} processes, via {via}")
    results = run_tasks(tasks, jobs, progress)
    rows = make_rows(results, plants, budget_plants, names)
    pngs = _plots(results, rows, plants, out_dir, scale)
    seconds = time.time() - t0
    _write(rows, results, plants, budget_plants, out_dir, seconds, via, jobs, pngs)
    if docs is not None:
        write_docs(docs, [f"`gard report --docs` of {time.strftime('%Y-%m-%d', time.gmtime())} (seed 1; the same "
                          f"numbers on any machine and for any --jobs):", "",
                          *findings(rows, plants, budget_plants, run_line(results, seconds, jobs, via, plants,
                                                                          budget_plants), level="###")])
    return rows


# -- the table and the budget -------------------------------------------------------------------
def _ok(v, paper, better):
    if not math.isfinite(v):
        return False
    return v <= paper if better == "lower" else v >= paper


def _worse(v, base, better):
    """How much worse ``v`` is than ``base`` (positive: worse), in the row's unit."""
    return (v - base) if better == "lower" else (base - v)


def make_rows(results, plants, budget_plants, names) -> list:
    rows = []
    for name, what, key, paper, unit, better, measured in ROWS:
        if name not in names:
            continue
        r = {"scenario": name, "what": what, "paper": paper, "unit": unit, "better": better,
             "measured": measured, "note": NOTES.get(name, ""), "plants": {}}
        for p in plants:
            res = results[(name, p)][0]
            v = _value(res, key)
            r["plants"][p] = {"ours": v, "handle": _value(res, _handle_key(key)), "ok": _ok(v, paper, better)}
        if budget_plants:
            base = r["plants"]["ideal"]["ours"]
            hw = r["plants"]["hardware"]["ours"]
            parts = {}
            for p in budget_plants:
                res = results[(name, p)][0]
                term = p.split("+", 1)[1]
                v = _value(res, key)
                parts[term] = {"value": v, "delta": _worse(v, base, better),
                               "handle_delta": _worse(_value(res, _handle_key(key)),
                                                      r["plants"]["ideal"]["handle"], better)}
            r["budget"] = parts
            r["hardware_delta"] = _worse(hw, base, better)
            r["why"] = _why(parts, r["hardware_delta"], unit)
        if "hardware" in r["plants"] and measured:
            hw = r["plants"]["hardware"]["ours"]
            far = hw * FAR_BELOW <= paper if better == "lower" else False
            r["not_modelled"] = NOT_MODELLED[what.split(" ")[0] + " " + what.split(" ")[1]] if far else ""
        rows.append(r)
    return rows


def _why(parts: dict, total: float, unit: str) -> str:
    """The imperfections that make the hardware figure what it is: the largest contributions."""
    ranked = sorted(parts.items(), key=lambda kv: -kv[1]["delta"])
    big = [(k, v["delta"]) for k, v in ranked if v["delta"] > 0 and v["delta"] >= 0.2 * max(ranked[0][1]["delta"], 0)]
    if not big or ranked[0][1]["delta"] <= 1e-9:
        return "no imperfection alone makes it worse" + (f" (all together: {total:+.3g} {unit})" if total else "")
    return ", ".join(f"{k} {d:+.2g}" for k, d in big[:3]) + f" {unit}".rstrip()


def summary_lines(rows, plants) -> list:
    """One line per plant: how many of the rows shown are at or better than the paper."""
    out = []
    for p in plants:
        n_ok = sum(r["plants"][p]["ok"] for r in rows)
        out.append(f"{p} plant: {n_ok} of {len(rows)} figures at or better than the paper")
    return out


def _fmt(v):
    return "n/a" if not math.isfinite(v) else f"{v:.4g}"


def table(rows, plants=None) -> str:
    plants = plants or (list(rows[0]["plants"]) if rows else [])
    head = "| experiment | paper | unit | " + " | ".join(f"ours, {p}" for p in plants)
    sep = "|---|---|---|" + "---|" * len(plants)
    if "hardware" in plants:
        head += " | hardware, at the handle"
        sep += "---|"
    lines = [head + " |", sep]
    for r in rows:
        cells = []
        for p in plants:
            c = r["plants"][p]
            cells.append(f"{_fmt(c['ours'])} {'ok' if c['ok'] else '**missed**'}")
        line = f"| {r['what']} | {r['paper']:.4g} | {r['unit']} | " + " | ".join(cells)
        if "hardware" in plants:
            line += f" | {_fmt(r['plants']['hardware']['handle'])}"
        lines.append(line + " |")
    return "\n".join(lines)


def budget_table(rows) -> str:
    terms = list(P.IMPERFECTIONS)
    lines = ["| experiment | ideal | " + " | ".join(f"+{t}" for t in terms) + " | hardware | why |",
             "|---|---|" + "---|" * len(terms) + "---|---|"]
    for r in rows:
        if "budget" not in r:
            continue
        cells = [f"{r['budget'][t]['delta']:+.2g}" for t in terms]
        lines.append(f"| {r['what']} | {_fmt(r['plants']['ideal']['ours'])} | " + " | ".join(cells) +
                     f" | {_fmt(r['plants']['hardware']['ours'])} | {r['why']} |")
    return "\n".join(lines)


def handle_budget_table(rows) -> str:
    terms = [t for t, i in P.IMPERFECTIONS.items()]
    lines = ["| experiment | ideal | " + " | ".join(f"+{t}" for t in terms) + " | hardware |",
             "|---|---|" + "---|" * len(terms) + "---|"]
    for r in rows:
        if "budget" not in r or r["unit"] != "mm":
            continue
        cells = [f"{r['budget'][t]['handle_delta']:+.2g}" for t in terms]
        lines.append(f"| {r['what']} | {_fmt(r['plants']['ideal']['handle'])} | " + " | ".join(cells) +
                     f" | {_fmt(r['plants']['hardware']['handle'])} |")
    return "\n".join(lines)


# -- plots ---------------------------------------------------------------------------------------
COLORS = {"ideal": "tab:blue", "hardware": "tab:orange"}


def _plots(results, rows, plants, out: Path, scale: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    masks = {}

    def built(name):
        if name not in masks:
            masks[name] = S.build(_scenario(name, plants[0], scale)).mrm
        return masks[name]

    def draw_map(ax, m, label="permitted (map)"):
        x0, x1, y0, y1 = m.extent_mm
        ax.imshow(m.to_mask(), origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", alpha=0.35, vmin=0, vmax=1,
                  interpolation="nearest")
        ax.plot([], [], "s", color="0.7", label=label)

    def over_map(ax, name, title, inset=True):
        m = built(name)
        draw_map(ax, m)
        worst = None
        for p in plants:
            tel = results[(name, p)][1]
            ax.plot(tel["pos_mm"][:, 0], tel["pos_mm"][:, 1], lw=0.6, color=COLORS.get(p, "tab:green"),
                    label=f"{p} (encoders)")
            if p == "hardware":
                d = _outside(m, tel["true_pos_mm"])
                worst = tel["true_pos_mm"][int(np.argmax(d))] if len(d) else None
        ax.set_title(title, fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)", fontsize=7)
        ax.set_ylabel("y (mm)", fontsize=7)
        ax.tick_params(labelsize=6)
        tel0 = results[(name, plants[0])][1]["pos_mm"]
        pad = 15.0
        ax.set_xlim(tel0[:, 0].min() - pad, tel0[:, 0].max() + pad)
        ax.set_ylim(tel0[:, 1].min() - pad, tel0[:, 1].max() + pad)
        if inset and worst is not None:
            # a 2 mm window round the hardware handle's worst point: the band, both plants, the handle
            ins = ax.inset_axes([0.66, 0.58, 0.32, 0.32])   # (its title stays inside the axes)
            draw_map(ins, m)
            for p in plants:
                tel = results[(name, p)][1]
                ins.plot(tel["pos_mm"][:, 0], tel["pos_mm"][:, 1], lw=0.8, color=COLORS.get(p, "tab:green"))
            hw = results[(name, "hardware")][1]["true_pos_mm"]
            ins.plot(hw[:, 0], hw[:, 1], lw=0.8, ls=":", color="tab:red", label="hardware handle")
            ins.set_xlim(worst[0] - 1.0, worst[0] + 1.0)
            ins.set_ylim(worst[1] - 1.0, worst[1] + 1.0)
            ins.set_aspect("equal")
            ins.tick_params(labelsize=5)
            ins.set_title("2 mm round the handle's worst point", fontsize=5)
            ax.plot([], [], ls=":", color="tab:red", label="hardware, handle")
        ax.legend(fontsize=5, loc="lower left")

    by = {r["scenario"]: r for r in rows}

    def fig_of(names):
        return all(any(k == (n, p) for k in results) for n in names for p in plants)

    written = []
    shapes = [s for s in ("lemniscate", "circle", "hand_closed", "hand_line") if fig_of([f"powered_{s}"])]
    if shapes:
        rows_, cols = (1, len(shapes)) if len(shapes) < 3 else (2, 2)
        fig, axs = plt.subplots(rows_, cols, figsize=(4.5 * cols, 3.8 * rows_), squeeze=False)
        for ax in axs.ravel()[len(shapes):]:
            ax.set_visible(False)
        for ax, s in zip(axs.ravel(), shapes):
            r = by[f"powered_{s}"]
            vals = ", ".join(f"{p} {_fmt(r['plants'][p]['ours'])}" for p in plants)
            over_map(ax, f"powered_{s}", f"Fig. 6 Powered, {s}\nMAE (mm) {vals}; paper {r['paper']:g}")
        fig.tight_layout()
        written.append(_save(fig, out / "fig6_powered.png"))
        plt.close(fig)

    masses = [m for m in (5, 10, 15, 20, 25, 30) if f"transparent_{m}kg" in by]
    if masses:
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
        if fig_of(["transparent_30kg"]):
            for p in plants:
                tel = results[("transparent_30kg", p)][1]
                t = tel["t_s"] - tel["t_s"][0]
                sel = (t >= 2.0) & (t <= 4.0)
                c = COLORS.get(p, "tab:green")
                axs[0].plot(t[sel], tel["desired_mm_s"][sel, 0], lw=0.8, color=c, label=f"{p}: desired x")
                axs[0].plot(t[sel], tel["vel_mm_s"][sel, 0], lw=0.6, color=c, ls="--", label=f"{p}: measured x")
        axs[0].set_title("Table 2 (Fig. 7C), 30 kg: desired and measured velocity", fontsize=8)
        axs[0].set_xlabel("time (s)")
        axs[0].set_ylabel("velocity x (mm/s)")
        axs[0].legend(fontsize=6)
        for p in plants:
            c = COLORS.get(p, "tab:green")
            for i, mk in ((0, "o-"), (1, "^-")):
                axs[1].plot(masses, [by[f"transparent_{m}kg"]["plants"][p]["ours"] if i == 0 else
                                     next(r for r in rows if r["what"] == f"Table 2 {m} kg velocity MAE y")
                                     ["plants"][p]["ours"] for m in masses], mk, color=c, ms=4,
                            label=f"ours {p}, {'xy'[i]}")
        for i, mk in ((0, "s--"), (1, "v--")):
            axs[1].plot(masses, [E.PAPER["transparent_vel_mae_mm_s"][m][i] for m in masses], mk, color="0.3", ms=4,
                        label=f"paper, {'xy'[i]}")
        axs[1].set_yscale("log")
        axs[1].set_xlabel("virtual mass (kg)")
        axs[1].set_ylabel("velocity MAE (mm/s)")
        axs[1].legend(fontsize=6, ncol=2)
        axs[1].set_title("Table 2: velocity MAE, ours on both plants and the paper", fontsize=8)
        fig.tight_layout()
        written.append(_save(fig, out / "table2_transparent.png"))
        plt.close(fig)

    panels = [("aan_hard_circle_7p7N", "Fig. 9A / Table 3: AAN hard, circle, 7.7 N noise"),
              ("aan_hard_hand_7p7N", "Fig. 9C / Table 3: AAN hard, hand-drawn, 7.7 N noise"),
              ("rom_transparent", "Fig. 8C: Transparent in a recorded ROM, pushing out")]
    panels = [pn for pn in panels if fig_of([pn[0]])]
    if panels:
        fig, axs = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2), squeeze=False)
        for ax, (name, title) in zip(axs[0], panels):
            over_map(ax, name, title)
        fig.tight_layout()
        written.append(_save(fig, out / "fig8_fig9_restriction.png"))
        plt.close(fig)

    if "spring_zone_hold" in by:
        fig, ax = plt.subplots(figsize=(5, 3.8))
        dmax = 1.0
        for p in plants:
            res = results[("spring_zone_hold", p)][0]
            d = np.asarray(res["hold_distance_mm"])
            f = np.asarray(res["hold_force_n"])
            ax.plot(d, f, "o", ms=4, color=COLORS.get(p, "tab:green"), mfc="none" if p == "hardware" else None,
                    label=f"{p}: held positions, R^2 {res['hooke_r2']:.5f}")
            dmax = max(dmax, float(d.max()) if len(d) else dmax)
        xs = np.linspace(0, dmax * 1.05, 10)
        ax.plot(xs, 0.1 * xs, "--", color="0.3", label="ideal spring 0.1 N/mm")
        ax.set_xlabel("distance from the centre (mm)")
        ax.set_ylabel("hand force (N)")
        ax.set_title("Fig. 10B spring zone: force at rest vs distance", fontsize=8)
        ax.legend(fontsize=6)
        fig.tight_layout()
        written.append(_save(fig, out / "fig10_spring.png"))
        plt.close(fig)

    brows = [r for r in rows if "budget" in r]
    if brows:
        terms = list(P.IMPERFECTIONS)
        # each contribution as a fraction of the paper's figure (R^2: of 1 - target)
        scale_of = [(r["paper"] if r["better"] == "lower" else 1.0 - r["paper"]) for r in brows]
        grid = np.array([[r["budget"][t]["delta"] / s for t in terms] + [r["hardware_delta"] / s]
                         for r, s in zip(brows, scale_of)])
        fig, ax = plt.subplots(figsize=(9, 0.28 * len(brows) + 2.2))
        lim = max(1e-3, float(np.nanmax(np.abs(grid))))
        im = ax.imshow(grid, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
        ax.set_xticks(range(len(terms) + 1), [f"+{t}" for t in terms] + ["hardware\n(all)"], fontsize=7,
                      rotation=30, ha="right")
        ax.set_yticks(range(len(brows)), [r["what"] for r in brows], fontsize=6)
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if abs(grid[i, j]) >= 0.005:
                    ax.text(j, i, f"{grid[i, j]:+.2f}", ha="center", va="center", fontsize=5)
        cb = fig.colorbar(im, ax=ax)
        cb.set_label("worse than the ideal plant, fraction of the paper's figure", fontsize=7)
        ax.set_title("Error budget: each imperfection alone on the ideal plant (paper's metric)", fontsize=8)
        fig.tight_layout()
        written.append(_save(fig, out / "error_budget.png"))
        plt.close(fig)
    return written


def _outside(m, pos):
    from .. import metrics

    d = metrics.distance_outside(m, pos)
    return np.where(np.isfinite(d), d, 0.0)


def _save(fig, path: Path) -> str:
    with outputs.open_file(path, force=True, what="report") as f:  # (checked by run_all)
        fig.savefig(f, dpi=110, format="png")
    return path.name


# -- writing -------------------------------------------------------------------------------------
def run_line(results, seconds: float, jobs: int, via: str, plants, budget_plants) -> str:
    """How many runs, how long (machine load, not a result)."""
    shown = (*plants, *budget_plants)
    boot = sum(v for (p, _), v in BOOT_CPU_S.items() if p in shown)
    return (f"{len(results)} runs in {seconds:.0f} s wall on {jobs} process{'es' if jobs > 1 else ''} "
            f"({sum(CPU_S.get(k, 0.0) for k in results):.0f} CPU s in the runs"
            + (f", {boot:.0f} CPU s booting the {len(shown)} plants' devices they start from" if via == "hil" else "")
            + ").")


def findings(rows, plants, budget_plants, runs: str, pngs=(), level: str = "##") -> list:
    """The report's findings as Markdown lines: the table on the plants shown, the summary lines
    (they count the rows above them), what is not modelled where the hardware plant is far below
    the paper, and the error budget. report.md has them, and docs/experiments.md (``--docs``)."""
    md = [table(rows, list(plants)),
          "",
          *[s + "." for s in summary_lines(rows, plants)],
          "",
          runs,
          "",
          "Notes: " + "; ".join(f"{k}: {v}" for k, v in NOTES.items()) + ".",
          ""]
    far = [r for r in rows if r.get("not_modelled")]
    if far:
        md += [f"{level} Where the hardware plant is still far below the paper",
               "",
               f"These figures are better than the paper's by more than a factor {FAR_BELOW:g} even on the",
               "hardware plant; what the emulation does not model:",
               ""]
        seen = {}
        for r in far:
            seen.setdefault(r["not_modelled"], []).append(r["what"])
        for text, whats in seen.items():
            md.append(f"- {', '.join(whats)}: {text}.")
        md.append("")
    if any("budget" in r for r in rows):
        md += [f"{level} Error budget",
               "",
               "Each imperfection switched on alone on the ideal plant (`ideal+<name>`): how much worse",
               "than the ideal plant's figure it makes each one (in the row's unit; R^2: its loss).",
               "*why*: the largest contributions. The sum of the parts need not be the hardware figure",
               "(they interact: e.g. the encoder's velocity noise drives the PI loop).",
               "",
               budget_table(rows),
               "",
               "At the handle (mm rows): the same budget on the handle's true position.",
               "",
               handle_budget_table(rows),
               "",
               *(["![Error budget](error_budget.png)"] if "error_budget.png" in pngs else []),
               ""]
    elif not budget_plants:
        md += ["Error budget: not run here (`gard report --plant both` via hil without `--no-budget` runs",
               "each imperfection alone; docs/experiments.md has its figures).", ""]
    return md


# docs/experiments.md's generated part lies between these lines (gard report --docs)
DOCS_BEGIN = "<!-- begin: generated by gard report --docs (do not edit by hand) -->"
DOCS_END = "<!-- end: generated by gard report --docs -->"
MAX_DOC_BYTES = 1 << 20


def _doc_parts(path: Path) -> tuple:
    """(text before and including the begin marker, text from the end marker on) of a doc."""
    from .. import inputs

    text = inputs.read_bounded(path, MAX_DOC_BYTES, "--docs").decode("utf-8", errors="strict")
    if text.count(DOCS_BEGIN) != 1 or text.count(DOCS_END) != 1 or text.index(DOCS_BEGIN) > text.index(DOCS_END):
        raise GardInvalidArgument(f"--docs {path}: needs one line {DOCS_BEGIN!r} and after it one line "
                                  f"{DOCS_END!r} (the generated part goes between them)")
    i = text.index(DOCS_BEGIN) + len(DOCS_BEGIN)
    return text[:i], text[text.index(DOCS_END):]


def write_docs(path: Path, lines: list) -> None:
    """Replace the generated part of ``path`` with ``lines``; the rest stays as it is."""
    head, tail = _doc_parts(path)
    outputs.write_bytes(path, (head + "\n" + "\n".join(lines).strip("\n") + "\n" + tail).encode(), force=True,
                        what="--docs")


def _write(rows, results, plants, budget_plants, out: Path, seconds: float, via: str, jobs: int,
           pngs=()) -> None:
    summary = {f"{name}@{p}": res for (name, p), (res, _) in results.items()}
    ident = {p: P.identify(P.parse(p)).__dict__ for p in plants}
    outputs.write_bytes(out / "results.json", json.dumps(
        {"rows": rows, "plants": list(plants), "budget_plants": list(budget_plants), "identified": ident,
         "scenarios": summary}, indent=1, default=float).encode())
    how = ("driven over CANopen by pygard.device as a clinician's PC would: map upload, "
           "parameters, move to the start, mode, and the TPDO telemetry at 100 Hz" if via == "device" else
           "driven directly (pygard.sim.hil): deterministic for a seed, telemetry every tick")
    md = [
        "# GARD: the paper's experiments, hardware-in-the-loop, on two plants",
        "",
        "Each scenario (`scenarios/*.toml`) ran on the emulated device: the C firmware with the",
        "c_core controller at 1 kHz, two CiA 402 drives on CAN, three pin-level ADS1232s on the",
        "load cell (80 SPS), home switches and a patient model, in virtual time, " + how + ".",
        "Plants (gard_emulator.plant, docs/emulator.md): **ideal** (first-order 2 ms drive lag, exact",
        "mechanics) and **hardware** (" + "; ".join(i.what for i in P.IMPERFECTIONS.values()) + ").",
        "The metric is the paper's: the distance to the permitted area when outside it, averaged",
        "over all samples, on the positions the paper measured (the firmware's, from the motor",
        "encoders). *At the handle*: the same on the handle's true position, which the encoders",
        "do not see (lead error, backlash, compliance).",
        "",
    ]
    md += findings(rows, plants, budget_plants, run_line(results, seconds, jobs, via, plants, budget_plants),
                   pngs)
    md += ["## Drives identified (x axis, `gard_emulator.plant.identify`)",
           "",
           "| plant | loop bandwidth (Hz) | 0x606C lag behind a ramp (us) | extra stopping lag (ms) |",
           "|---|---|---|---|"]
    for p in plants:
        i = ident[p]
        md.append(f"| {p} | {i['bandwidth_hz']:.1f} | {i['ramp_lag_us']:.0f} | {i['stop_lag_s'] * 1e3:.2f} |")
    md += ["",
           "The device configuration follows them: the firmware's drive-lag feed-forward is the",
           "ramp lag, and the stopping guard's lag_s keeps its margin over the ideal drive's",
           "(gard_emulator.plant.device_settings): " + "; ".join(
               f"{p}: {P.device_settings(P.parse(p))}" for p in plants) + ".",
           "",
           *[f"![{n[:-4]}]({n})" for n in pngs if n != "error_budget.png"],
           "",
           "Per plant and scenario: `<plant>/<name>/metrics.json` and `<plant>/<name>/telemetry.npz`",
           "(per-tick firmware telemetry and the handle's true positions).",
           "",
           "## Clinical kinematic metrics per scenario",
           "",
           "What a therapist's store computes for each trial (`pygard.metrics.clinical`, docs/metrics.md),",
           "on each run's telemetry at 100 Hz (the handle's true position); — where a metric does not apply.",
           "",
           progress.metrics_markdown({f"{name} ({p})": CLINICAL[(name, p)] for (name, p) in results
                                      if (name, p) in CLINICAL})]
    outputs.write_bytes(out / "report.md", ("\n".join(md) + "\n").encode())


def main(out: str = "out/report", quick: bool = False, via: str = "hil", force: bool = False,
         plant: str = "both", budget: bool = True, jobs=None, docs=None) -> int:
    rows = run_all(Path(out), quick=quick, progress=lambda s: print(s, flush=True), via=via, force=force,
                   plant=plant, budget=budget, jobs=jobs, docs=docs)
    plants = list(rows[0]["plants"]) if rows else []
    print()
    print(table(rows, plants))
    if any("budget" in r for r in rows):
        print("\nError budget (each imperfection alone, worse than ideal by):\n")
        print(budget_table(rows))
    print()
    for s in summary_lines(rows, plants):
        print(s + ".")
    print(f"Report: {out}/report.md")
    return 0 if all(r["plants"][p]["ok"] for r in rows for p in plants if P.parse(p).ideal) else 1


if __name__ == "__main__":
    sys.exit(main())
