"""The core's guarantees, measured: the wall holds, nothing sticks, Powered
completes, the handle recovers (``gard_ievc.h``, ``docs/algorithms.md``).

Adversarial patients push with 0-60 N in the patterns that broke walls
before: pushes into walls and corners, slides along walls into dead ends,
sudden reversals, spikes after rest, erratic force and a hand that drags
toward random targets; virtual masses 1-30 kg. Runs use the core's plant
(``gard_sim.h``: per-axis a_max and velocity lag) at 1 kHz through
:meth:`pygard.core.Controller.run`, maps from :mod:`pygard.maps.gen`. The
tests (``tests/test_guarantees.py``) and ``gard bench`` (section
``guarantees``) call the same functions with the same seeds.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..maps import gen as mapgen
from .. import metrics
from ..core import FLAGS, ControlParams, Controller, MotionRestrictionMap, Plant, SpringForceMap

DT_S = 0.001
FLAG_REVERSED = FLAGS["reversed"]
PATTERNS = ("push", "slide", "reversal", "spike", "erratic", "seek")


def _segments(rng: np.random.Generator, n: int, lo_s: float, hi_s: float):
    i = 0
    while i < n:
        k = max(1, int(rng.uniform(lo_s, hi_s) / DT_S))
        yield i, min(n, i + k)
        i += k


def _unit(a: float) -> np.ndarray:
    return np.array([np.cos(a), np.sin(a)])


def patient_force(rng: np.random.Generator, n: int, pattern: str, f_max_n: float = 60.0) -> np.ndarray:
    """(n, 2) hand forces in N of one adversarial pattern, |f| <= f_max_n."""
    f = np.zeros((n, 2))
    if pattern == "push":
        for a, b in _segments(rng, n, 0.2, 1.5):
            f[a:b] = rng.uniform(0.5, 1.0) * f_max_n * _unit(rng.uniform(0, 2 * np.pi))
    elif pattern == "slide":
        # press diagonally into whatever is ahead: along + into a wall at once
        for a, b in _segments(rng, n, 1.0, 3.0):
            f[a:b] = rng.uniform(0.5, 1.0) * f_max_n * _unit(rng.choice([0.25, 0.75, 1.25, 1.75]) * np.pi
                                                              + rng.uniform(-0.3, 0.3))
    elif pattern == "reversal":
        d = _unit(rng.uniform(0, 2 * np.pi))
        for a, b in _segments(rng, n, 0.3, 1.0):
            f[a:b] = f_max_n * d
            d = -d if rng.random() < 0.8 else _unit(rng.uniform(0, 2 * np.pi))
    elif pattern == "spike":
        for a, b in _segments(rng, n, 0.4, 1.2):
            k = int(rng.uniform(0.03, 0.2) / DT_S)
            f[b - min(k, b - a):b] = f_max_n * _unit(rng.uniform(0, 2 * np.pi))
    elif pattern == "erratic":
        w = rng.normal(0.0, 1.0, (n, 2))
        # low-pass white noise (~10 Hz) scaled to the cap, plus impulses
        alpha = 0.06
        y = np.zeros(2)
        for i in range(n):
            y = y + alpha * (w[i] * 4.0 - y)
            f[i] = y
        f *= f_max_n / max(1e-9, np.percentile(np.hypot(*f.T), 99))
        for i in rng.integers(0, n, max(1, n // 500)):
            f[i:i + 20] = f_max_n * _unit(rng.uniform(0, 2 * np.pi))
    elif pattern != "seek":
        raise ValueError(f"unknown pattern {pattern!r}; patterns are {PATTERNS}")
    m = np.hypot(*f.T)
    over = m > f_max_n
    f[over] *= (f_max_n / m[over])[:, None]
    return f


def seek_targets(rng: np.random.Generator, n: int, mrm: MotionRestrictionMap) -> np.ndarray:
    """(n, 2) hand targets: random points of the workspace (mostly beyond a
    wall), each held 1-3 s; a stiff hand dragging toward them slides along
    walls into corners and dead ends."""
    x0, x1, y0, y1 = mrm.extent_mm
    t = np.zeros((n, 2))
    for a, b in _segments(rng, n, 1.0, 3.0):
        t[a:b] = (rng.uniform(x0, x1), rng.uniform(y0, y1))
    return t


@dataclass
class Run:
    pos_mm: np.ndarray
    flags: np.ndarray
    breach_mm: np.ndarray  # distance outside the set the mode promises to keep


def outer_mask(scene: mapgen.Scene, spring: Optional[SpringForceMap]) -> MotionRestrictionMap:
    """The set a mode keeps the handle in: the map, or with a spring field
    the zone's outer edge (field < 255)."""
    if spring is None:
        return scene.map
    m = scene.map
    f = spring.to_array()
    k = 2 ** spring.shift
    if k > 1:
        f = np.kron(f, np.ones((k, k), dtype=np.uint8))[: m.height, : m.width]
    return MotionRestrictionMap.from_mask(f < 255, m.res_mm, m.origin_mm)


def random_start(rng: np.random.Generator, mrm: MotionRestrictionMap) -> np.ndarray:
    ys, xs = np.nonzero(mrm.to_mask())
    i = int(rng.integers(len(xs)))
    ox, oy = mrm.origin_mm
    return np.array([ox + (xs[i] + rng.uniform(0.05, 0.95)) * mrm.res_mm,
                     oy + (ys[i] + rng.uniform(0.05, 0.95)) * mrm.res_mm])


def wall_run(scene: mapgen.Scene, mode: str, seed: int, seconds: float = 6.0,
             mass_kg: Optional[float] = None, pattern: Optional[str] = None,
             zone_mm: float = 12.0, params: Optional[ControlParams] = None,
             plant: Optional[Plant] = None, keep: Optional[MotionRestrictionMap] = None) -> Run:
    """One adversarial run in ``mode`` (transparent, aan_hard, aan_soft) on
    the scene's map; breach measured against the map (or the soft zone's
    outer edge)."""
    rng = np.random.default_rng(seed)
    n = int(seconds / DT_S)
    mass = float(mass_kg if mass_kg is not None else rng.uniform(1.0, 30.0))
    pattern = pattern or PATTERNS[int(rng.integers(len(PATTERNS)))]
    p = (params or ControlParams()).replace(mass_kg=mass)
    spring = SpringForceMap(scene.map, zone_mm) if mode == "aan_soft" else None
    c = Controller(scene.map, p, spring=spring)
    start = random_start(rng, scene.map)
    c.set_mode(mode, start)
    force = patient_force(rng, n, pattern)
    targets = seek_targets(rng, n, scene.map) if pattern == "seek" else None
    tr = c.run(n, DT_S, start, plant or Plant(), hand_target_mm=targets,
               hand_k_n_per_mm=2.0 if targets is not None else 0.0,
               extra_force_n=force, hand_f_max_n=60.0)
    keep = keep if keep is not None else outer_mask(scene, spring)
    return Run(tr.pos_mm, tr.flags, metrics.distance_outside(keep, tr.pos_mm))


def tangent_at(scene: mapgen.Scene, p_mm) -> np.ndarray:
    """Unit tangent of the scene's path at the point nearest to p_mm."""
    path = scene.path_mm
    d = np.hypot(*(path - np.asarray(p_mm)).T)
    i = int(np.argmin(d))
    a, b = (i, i + 1) if i + 1 < len(path) else (i - 1, i)
    t = path[b] - path[a]
    return t / np.hypot(*t)


def push_moves(scene: mapgen.Scene, seed: int, pushes: int = 20, force_n: float = 5.0,
               seconds: float = 0.5, mode: str = "transparent", min_move_mm: float = 1.0,
               params: Optional[ControlParams] = None) -> dict:
    """Pushes of ``force_n`` along a band (its local tangent, either way)
    from random permitted starts, each for ``seconds`` from rest: a push is
    stuck when the handle moves less than ``min_move_mm``. Default
    parameters unless given. Returns the stuck fraction and the moves."""
    rng = np.random.default_rng(seed)
    p = params or ControlParams()
    n = int(seconds / DT_S)
    moves = []
    for _ in range(pushes):
        start = random_start(rng, scene.map)
        t = tangent_at(scene, start) * (1 if rng.random() < 0.5 else -1)
        c = Controller(scene.map, p)
        c.set_mode(mode, start)
        tr = c.run(n, DT_S, start, Plant(), extra_force_n=np.tile(force_n * t, (n, 1)))
        moves.append(float(np.hypot(*(tr.pos_mm[-1] - start))))
    moves = np.array(moves)
    return {"stuck_fraction": float(np.mean(moves < min_move_mm)), "moves_mm": moves}


def _nearest_index(path: np.ndarray, pos: np.ndarray, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest path point to each position, and the distance."""
    idx = np.empty(len(pos), dtype=np.int64)
    dist = np.empty(len(pos))
    for a in range(0, len(pos), chunk):
        d = np.hypot(pos[a:a + chunk, None, 0] - path[None, :, 0], pos[a:a + chunk, None, 1] - path[None, :, 1])
        idx[a:a + chunk] = np.argmin(d, axis=1)
        dist[a:a + chunk] = d[np.arange(len(d)), idx[a:a + chunk]]
    return idx, dist


def powered_run(scene: mapgen.Scene, speed_mm_s: float, params: Optional[ControlParams] = None,
                slack: float = 1.5, mode: str = "powered") -> dict:
    """Powered Mode (or the guided point) along a band from its start, in
    its drawing direction, at ``speed_mm_s``: completed when an open path's
    far end (within 2 mm) or a closed path's full lap is reached within
    ``slack`` times the path's length at that speed (plus 2 s). Reversals
    away from an end, progress lost, and the breach are reported."""
    path = scene.path_mm
    seg = np.hypot(*np.diff(path, axis=0).T)
    s_path = np.concatenate([[0.0], np.cumsum(seg)])
    length = s_path[-1]
    d0 = path[min(4, len(path) - 1)] - path[0]
    p = (params or ControlParams()).replace(path_speed_mm_s=float(speed_mm_s),
                                          path_dir=(float(d0[0]), float(d0[1])))
    c = Controller(scene.map, p)
    start = path[0].copy()
    c.set_mode(mode, start)
    n = int((slack * length / speed_mm_s + 2.0) / DT_S)
    step = 10  # progress is read every 10 ticks
    done, reached_at, reversals_away = False, None, 0
    progress = 0.0
    plant = Plant()
    pos0 = start
    vel0 = (0.0, 0.0)
    breach = 0.0
    chunk = int(20.0 / DT_S)
    t = 0
    prev_idx = 0
    while t < n and not done:
        k = min(chunk, n - t)
        tr = c.run(k, DT_S, pos0, plant, start_vel_mm_s=vel0)
        pos0, vel0 = tr.pos_mm[-1].astype(float), tr.vel_mm_s[-1].astype(float)
        breach = max(breach, float(metrics.distance_outside(scene.map, tr.pos_mm[::step]).max()))
        idx, _ = _nearest_index(path, tr.pos_mm[::step].astype(float))
        s = s_path[idx]
        rev = np.nonzero(tr.flags[::step] & FLAG_REVERSED)[0]
        for i in rev:
            if min(s[i], length - s[i]) > 5.0:
                reversals_away += 1
        if scene.closed:
            # unwrap the progress around the loop
            for si in s:
                ds = si - (progress % length)
                if ds < -length / 2:
                    ds += length
                elif ds > length / 2:
                    ds -= length
                if abs(ds) < 20.0:
                    progress += ds
            if progress >= length - 2.0:
                done = True
        else:
            near_end = np.nonzero(length - s <= 2.0)[0]
            progress = max(progress, float(s.max()))
            if len(near_end):
                done = True
        if done:
            reached_at = (t + k) * DT_S
        t += k
        prev_idx = idx[-1]
    return {"completed": bool(done), "time_s": reached_at, "progress_mm": float(progress),
            "length_mm": float(length), "reversals_away": int(reversals_away), "max_breach_mm": breach}


def wall_crossings(mrm: MotionRestrictionMap, pos_mm: np.ndarray, slack_mm: float = 20.0) -> int:
    """Excursions out of the permitted cells that come back in somewhere the
    permitted cells do not join within ``slack_mm`` of path: the handle went
    through a wall (a soft boundary's spring zone spans walls thinner than
    two zones). Entry and exit are joined by a bounded search in the map."""
    from collections import deque

    mask = mrm.to_mask()
    res = mrm.res_mm
    c = np.floor((np.asarray(pos_mm, dtype=float) - mrm.origin_mm) / res).astype(int)
    cx = np.clip(c[:, 0], 0, mrm.width - 1)
    cy = np.clip(c[:, 1], 0, mrm.height - 1)
    inside = mask[cy, cx]
    crossings = 0
    i = 0
    n = len(inside)
    while i < n:
        if inside[i]:
            i += 1
            continue
        j = i
        while j < n and not inside[j]:
            j += 1
        if i == 0 or j == n:
            i = j
            continue
        a = (cx[i - 1], cy[i - 1])
        b = (cx[j], cy[j])
        straight = np.hypot(a[0] - b[0], a[1] - b[1])
        limit = int(straight + slack_mm / res) + 2
        seen = {a: 0}
        q = deque([a])
        found = False
        while q and not found:
            p = q.popleft()
            d = seen[p]
            if d >= limit:
                continue
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
                nx, ny = p[0] + dx, p[1] + dy
                if (nx, ny) in seen or not (0 <= nx < mrm.width and 0 <= ny < mrm.height) or not mask[ny, nx]:
                    continue
                if (nx, ny) == b:
                    found = True
                    break
                seen[(nx, ny)] = d + 1
                q.append((nx, ny))
        crossings += 0 if found or a == b else 1
        i = j
    return crossings


def recovery_ms(scene: mapgen.Scene, seed: int, depth_mm: float, mode: str = "transparent",
                params: Optional[ControlParams] = None, limit_s: float = 2.0) -> float:
    """Milliseconds until a handle put ``depth_mm`` outside the permitted set
    (straight out from a random boundary cell, at rest, no force: as after an
    edit or at power-up) is back inside; inf if not within ``limit_s``."""
    rng = np.random.default_rng(seed)
    m = scene.map
    mask = m.to_mask()
    # boundary cells: permitted with a prohibited 4-neighbour
    pad = np.pad(mask, 1)
    edge = mask & ~(pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:])
    ys, xs = np.nonzero(edge)
    res = m.res_mm
    for _ in range(100):
        i = int(rng.integers(len(xs)))
        c = np.array([xs[i] + 0.5, ys[i] + 0.5])
        # outward: toward one of its prohibited neighbours
        outs = [(dx, dy) for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if not pad[ys[i] + 1 + dy, xs[i] + 1 + dx]]
        out = np.array(outs[int(rng.integers(len(outs)))], dtype=float)
        start = np.asarray(m.origin_mm) + c * res + out * (0.5 * res + depth_mm)
        d0 = metrics.distance_outside(m, start[None])[0]
        if np.isfinite(d0) and d0 > 0:
            break
    else:
        raise ValueError("no boundary cell with room outside")
    p = params or ControlParams()
    c_ = Controller(m, p)
    c_.set_mode(mode, start)
    n = int(limit_s / DT_S)
    tr = c_.run(n, DT_S, start, Plant())
    inside = metrics.distance_outside(m, tr.pos_mm) == 0
    k = np.argmax(inside)
    return float(k * DT_S * 1e3) if inside[k] else float("inf")


SPEEDS_MM_S = (5.0, 20.0, 40.0, 100.0, 160.0)


def measure(seeds: int = 3, seconds: float = 4.0, res_mm=(0.25, 0.5, 1.0), progress=None) -> dict:
    """The ``guarantees`` section of ``gard bench``: per map kind and mode,
    the worst breach (mm and cells), AAN soft's excursions through a wall
    (wall_crossings), the stuck fraction of 5 and 30 N pushes
    along bands, Powered completion over the speed sweep and the recovery
    time from one cell out; the generators and patients of the tests, seeds
    0 .. seeds-1 at every resolution."""
    out: dict = {"seeds": seeds, "seconds_per_run": seconds, "res_mm": list(res_mm),
                 "patterns": list(PATTERNS), "speeds_mm_s": list(SPEEDS_MM_S), "kinds": {}}
    for kind in mapgen.KINDS:
        if progress:
            progress(f"guarantees: {kind}")
        k: dict = {"max_breach_mm": {}, "max_breach_cells": {}}
        stuck, pushes, done, runs, reversals, rec = 0, 0, 0, 0, 0, []
        for res in res_mm:
            for seed in range(seeds):
                sc = mapgen.make(kind, seed, res_mm=res)
                for mode in ("transparent", "aan_hard", "aan_soft"):
                    for i, pattern in enumerate(PATTERNS):
                        r = wall_run(sc, mode, 1000 * seed + i, seconds=seconds, pattern=pattern)
                        b = float(r.breach_mm.max())
                        k["max_breach_mm"][mode] = max(k["max_breach_mm"].get(mode, 0.0), b)
                        k["max_breach_cells"][mode] = max(k["max_breach_cells"].get(mode, 0.0), b / res)
                        if mode == "aan_soft":  # through a wall thinner than two zones
                            k["soft_wall_crossings"] = (k.get("soft_wall_crossings", 0) +
                                                        wall_crossings(sc.map, r.pos_mm))
                            k["soft_runs"] = k.get("soft_runs", 0) + 1
                rec.append(recovery_ms(sc, seed, res))
                if sc.band_mm <= 0.0 or sc.path_mm is None:
                    continue  # an area: no path to push along or follow
                for force in (5.0, 30.0):
                    pm = push_moves(sc, seed, pushes=10, force_n=force)
                    stuck += int(round(pm["stuck_fraction"] * 10))
                    pushes += 10
                for speed in SPEEDS_MM_S:
                    pr = powered_run(sc, speed)
                    done += int(pr["completed"])
                    reversals += pr["reversals_away"]
                    runs += 1
                    k["max_breach_mm"]["powered"] = max(k["max_breach_mm"].get("powered", 0.0),
                                                        pr["max_breach_mm"])
                    k["max_breach_cells"]["powered"] = max(k["max_breach_cells"].get("powered", 0.0),
                                                           pr["max_breach_mm"] / res)
        k["recovery_ms_one_cell"] = {"median": float(np.median(rec)), "max": float(np.max(rec))}
        if pushes:
            k["stuck_fraction"] = stuck / pushes
            k["pushes"] = pushes
            k["powered_completed"] = done / runs
            k["powered_runs"] = runs
            k["powered_reversals_away"] = reversals
        out["kinds"][kind] = k
    return out
