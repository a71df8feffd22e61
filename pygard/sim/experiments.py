"""The paper's experiments (§6.2-6.6) as functions over the C core.

Each ``run_*`` function builds its map, runs the controller in C against the
plant model (speed and acceleration limited drives with a velocity-loop lag)
and a hand model, and returns a dict of figures in the paper's metrics. The
same functions drive the README's main job, the tests and the report; the
HIL versions (firmware + emulator) reuse the maps and hand models.

Choices where the paper is silent (docs/experiments.md has the why):
* workspace 650 x 550 mm, maps at 0.25 mm, centred at (325, 275) mm;
* Fig. 6 shapes: the lemniscate x^4 - x^2 + y^2 = 0 with 1 unit = 120 mm;
  the circle x^2 + y^2 - 25^2 = 0 with 1 unit = 4 mm (radius 100 mm);
  "hand-drawn" curves are seeded smooth random strokes (no human here);
* trajectory band 0.5 mm wide (two cells); Powered speed 50 mm/s;
* force noise (Table 3): each axis uniform in [-N, N], a new value per
  ADS1232 sample (80 Hz), seeded.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .. import maps, metrics
from ..core import ControlParams, Controller, Plant, SpringForceMap

RES_MM = 0.25
DT_S = 0.001
CENTER = (325.0, 275.0)
EXTENT = (0.0, 650.0, 0.0, 550.0)
BAND_MM = 0.5
FORCE_RATE_HZ = 80.0

PAPER = {
    "powered_mae_mm": {"lemniscate": 0.00823, "circle": 0.023, "hand_closed": 0.00878,
                       "hand_line": 0.00763, "mean": 0.012},
    "transparent_vel_mae_mm_s": {5: (2.45, 6.66), 10: (0.75, 1.0), 15: (0.41, 0.88),
                                 20: (0.46, 0.68), 25: (0.37, 0.73), 30: (0.35, 0.56)},
    "aan_hard_mae_mm": {("circle", 0.0): 0.067, ("circle", 3.8): 0.061, ("circle", 7.7): 0.032,
                        ("hand", 0.0): 0.134, ("hand", 3.8): 0.115, ("hand", 7.7): 0.113},
    "step_us": 10.0,
}


def hand_stroke(seed: int, closed: bool, n: int = 2000, size_mm: float = 110.0) -> np.ndarray:
    """A smooth 'hand-drawn' stroke: a circle (closed) or a line (open) with
    seeded low-frequency wobble, centred in the workspace. (n, 2) mm."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n, endpoint=not closed)
    if closed:
        a = 2 * np.pi * t
        r = size_mm * (1 + sum(rng.uniform(-0.06, 0.06) * np.cos(k * a + rng.uniform(0, 2 * np.pi))
                               for k in range(2, 5)))
        pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
    else:
        x = (t - 0.5) * 2 * size_mm * 1.6
        y = sum(rng.uniform(-12, 12) * np.sin(np.pi * k * t + rng.uniform(0, np.pi)) for k in range(1, 4))
        pts = np.column_stack([x, y])
    return pts + np.array(CENTER)


@dataclass
class Shape:
    """A trajectory: its map, its ideal curve, where and which way to start."""

    name: str
    mrm: object
    ideal_distance: Callable  # positions (n, 2) -> distance to the ideal curve (n,)
    ideal_pts: np.ndarray     # points along the ideal curve, in order (for hand models)
    start: tuple
    start_dir: tuple


SHAPES = ("lemniscate", "circle", "hand_closed", "hand_line")  # the names shape() knows


def shape(name: str, res_mm: float = RES_MM, band_mm: float = BAND_MM, pool_tiles=None) -> Shape:
    cx, cy = CENTER
    if name == "lemniscate":
        f = maps.lemniscate(120.0, CENTER)
        ext = (cx - 140, cx + 140, cy - 70, cy + 70)
        m = maps.from_implicit(f, band_mm, _snap(ext, res_mm), res_mm, pool_tiles)
        t = np.linspace(0, 2 * np.pi, 4000, endpoint=False)  # x = cos t, y = sin t cos t
        pts = np.column_stack([cx + 120 * np.cos(t), cy + 120 * np.sin(t) * np.cos(t)])
        return Shape(name, m, lambda p: metrics.distance_to_implicit(f, p), pts, (cx + 120.0, cy), (0.0, 1.0))
    if name == "circle":
        f = maps.circle(100.0, CENTER)
        ext = (cx - 110, cx + 110, cy - 110, cy + 110)
        m = maps.from_implicit(f, band_mm, _snap(ext, res_mm), res_mm, pool_tiles)
        t = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
        pts = np.column_stack([cx + 100 * np.cos(t), cy + 100 * np.sin(t)])
        return Shape(name, m, lambda p: metrics.distance_to_implicit(f, p), pts, (cx + 100.0, cy), (0.0, 1.0))
    if name in ("hand_closed", "hand_line"):
        closed = name == "hand_closed"
        pts = hand_stroke(7 if closed else 11, closed)
        lo = pts.min(axis=0) - 10
        hi = pts.max(axis=0) + 10
        ext = _snap((lo[0], hi[0], lo[1], hi[1]), res_mm)
        m = maps.from_polyline(pts, band_mm, ext, res_mm, closed=closed, pool_tiles=pool_tiles)
        d = pts[1] - pts[0]
        return Shape(name, m, lambda p: metrics.distance_to_polyline(pts, p, closed), pts,
                     tuple(pts[0]), tuple(d / np.hypot(*d)))
    raise ValueError(f"unknown shape {name!r}; shapes are {', '.join(SHAPES)}")


def _snap(ext, res):
    x0, x1, y0, y1 = ext
    return (np.floor(x0 / res) * res, np.ceil(x1 / res) * res, np.floor(y0 / res) * res,
            np.ceil(y1 / res) * res)


def sampled_noise(n_ticks: int, magnitude_n: float, seed: int, dt_s: float = DT_S) -> np.ndarray:
    """Per-axis uniform noise in [-N, N], a new value per 80 Hz force sample."""
    rng = np.random.default_rng(seed)
    per = max(1, int(round(1.0 / (FORCE_RATE_HZ * dt_s))))
    k = n_ticks // per + 1
    vals = rng.uniform(-magnitude_n, magnitude_n, size=(k, 2))
    return np.repeat(vals, per, axis=0)[:n_ticks]


# -- Powered Mode (Fig. 6) ----------------------------------------------------

def run_powered(name: str, speed_mm_s: float = 50.0, laps_s: float = 20.0,
                params: Optional[ControlParams] = None) -> dict:
    s = shape(name)
    p = (params or ControlParams()).replace(path_speed_mm_s=speed_mm_s, path_dir=s.start_dir)
    c = Controller(s.mrm, p)
    c.set_mode("powered", s.start)
    n = int(laps_s / DT_S)
    tr = c.run(n, DT_S, s.start, Plant())
    d_out = metrics.distance_outside(s.mrm, tr.pos_mm)
    d_ideal = s.ideal_distance(tr.pos_mm[::10])
    return {"shape": name, "speed_mm_s": speed_mm_s, "ticks": n,
            "mae_mm": float(d_out.mean()), "max_outside_mm": float(d_out.max()),
            "ideal_mean_mm": float(d_ideal.mean()), "ideal_max_mm": float(d_ideal.max()),
            "path_mm": float(np.sum(np.hypot(*np.diff(tr.pos_mm, axis=0).T))),
            "trace": tr, "map": s.mrm, "ideal_pts": s.ideal_pts}


# -- Transparent Mode, admittance (Fig. 7, Table 2) ---------------------------

def circle_targets(n: int, radius_mm: float, period_s: float, dt_s: float = DT_S,
                   center=CENTER, phase_lead: float = 0.0) -> np.ndarray:
    t = np.arange(n) * dt_s
    a = 2 * np.pi * t / period_s + phase_lead
    return np.column_stack([center[0] + radius_mm * np.cos(a), center[1] + radius_mm * np.sin(a)])


def run_transparent_mass(mass_kg: float, mu: float = 0.02, seconds: float = 12.0,
                         radius_mm: float = 60.0, period_s: float = 3.0) -> dict:
    """A hand pulling the virtual mass round a circle; velocity MAE between
    the admittance's desired velocity and the drives' measured velocity."""
    m = maps.from_area(lambda X, Y: -np.ones_like(X), EXTENT, 1.0)  # whole workspace permitted
    p = ControlParams(mass_kg=mass_kg, friction_mu=mu)
    c = Controller(m, p)
    start = (CENTER[0] + radius_mm, CENTER[1])
    c.set_mode("transparent", start)
    n = int(seconds / DT_S)
    targets = circle_targets(n, radius_mm, period_s, phase_lead=0.35)
    tr = c.run(n, DT_S, start, Plant(), hand_target_mm=targets, hand_k_n_per_mm=0.15,
               hand_c_n_s_per_mm=0.0, hand_f_max_n=40.0)
    skip = int(2.0 / DT_S)  # the first lap spins the mass up
    # Desired velocity of tick i is what the drives are asked for; the
    # measured one is the drives' velocity one tick later.
    ex, ey = metrics.velocity_mae(tr.cmd_mm_s[skip:-1], tr.vel_mm_s[skip + 1:])
    return {"mass_kg": mass_kg, "mu": mu, "mean_force_n": float(np.mean(np.hypot(*tr.force_n[skip:].T))),
            "vel_mae_mm_s": (ex, ey), "trace": tr}


# -- Assist-As-Needed hard boundary with noise (Fig. 9, Table 3) ---------------

def run_aan_hard(name: str, noise_n: float, seconds: float = 10.0, seed: int = 1,
                 mass_kg: float = 3.0) -> dict:
    s = shape("circle" if name == "circle" else "hand_closed")
    p = ControlParams(mass_kg=mass_kg, friction_mu=0.02)
    c = Controller(s.mrm, p)
    c.set_mode("aan_hard", s.start)
    n = int(seconds / DT_S)
    # The subject pulls toward a point moving along the ideal curve, one lap
    # per 6 s, a little ahead of the end-effector.
    pts = s.ideal_pts
    k = (np.floor(np.arange(n) * DT_S / 6.0 * len(pts) + 0.03 * len(pts)).astype(int)) % len(pts)
    targets = pts[k]
    extra = sampled_noise(n, noise_n, seed) if noise_n > 0 else None
    tr = c.run(n, DT_S, s.start, Plant(), hand_target_mm=targets, hand_k_n_per_mm=0.1,
               hand_f_max_n=30.0, extra_force_n=extra)
    d = metrics.distance_outside(s.mrm, tr.pos_mm)
    return {"shape": name, "noise_n": noise_n, "mae_mm": float(d.mean()), "max_mm": float(d.max()),
            "mean_speed_mm_s": float(np.mean(np.hypot(*tr.vel_mm_s.T))), "trace": tr, "map": s.mrm}


# -- Impedance zone (Fig. 10) --------------------------------------------------

def run_spring_zone(method: str = "distance", zone_mm: float = 140.0, k_n_per_mm: float = 0.1,
                    forces_n=(2, 4, 6, 8, 10, 12), directions: int = 4, res_mm: float = 1.0) -> dict:
    """Hold test: a permitted point at the centre, a 14 cm zone; the hand
    pushes with a constant force in several directions until the end-effector
    comes to rest; record (distance from centre, force)."""
    cx, cy = CENTER
    m = maps.empty(_snap((cx - 200, cx + 200, cy - 200, cy + 200), res_mm), res_mm)
    m.disc(cx, cy, 0.75 * res_mm)  # the four cells around the centre
    spring = SpringForceMap(m, zone_mm, method=method)
    p = ControlParams(mass_kg=2.0, friction_mu=0.02, k_n_per_mm=k_n_per_mm, c_n_s_per_mm=0.02)
    c = Controller(m, p, spring=spring)
    dist, force = [], []
    n = int(4.0 / DT_S)
    for j in range(directions):
        a = 2 * np.pi * (j + 0.5) / directions
        u = np.array([np.cos(a), np.sin(a)])
        for f in forces_n:
            c.reset()
            c.set_mode("aan_soft", (cx, cy))
            extra = np.tile(u * f, (n, 1))
            tr = c.run(n, DT_S, (cx, cy), Plant(), extra_force_n=extra)
            pos = tr.pos_mm[-1]
            dist.append(float(np.hypot(pos[0] - cx, pos[1] - cy)))
            force.append(float(f))
    r2, k, b = metrics.hooke_r2(dist, force)
    return {"method": method, "zone_mm": zone_mm, "r2": r2, "k_fit_n_per_mm": k,
            "intercept_n": b, "k_set_n_per_mm": k_n_per_mm, "distance_mm": dist, "force_n": force}


# -- ROM recording then Transparent inside it (Fig. 8) ----------------------------

def run_rom(seconds: float = 8.0) -> dict:
    path = hand_stroke(3, True, n=600, size_mm=120.0)
    m = maps.from_rom(path, EXTENT, RES_MM)
    p = ControlParams(mass_kg=3.0, friction_mu=0.02)
    c = Controller(m, p)
    start = tuple(path[0] * 0.5 + np.array(CENTER) * 0.5)
    c.set_mode("transparent", start)
    n = int(seconds / DT_S)
    # Wander inside, then push hard outward at three places (A, B, C).
    t = np.arange(n) * DT_S
    targets = np.column_stack([CENTER[0] + 200 * np.cos(0.9 * t), CENTER[1] + 200 * np.sin(1.3 * t)])
    tr = c.run(n, DT_S, start, Plant(), hand_target_mm=targets, hand_k_n_per_mm=0.2, hand_f_max_n=25.0)
    d = metrics.distance_outside(m, tr.pos_mm)
    pushing = np.mean(np.hypot(*tr.force_n.T) > 15.0)
    return {"mae_mm": float(d.mean()), "max_outside_mm": float(d.max()), "push_fraction": float(pushing),
            "map": m, "trace": tr, "rom_path": path}


# -- Robot-guided path following (§6.6) ----------------------------------------

def run_guided(seconds: float = 15.0, speed_mm_s: float = 30.0) -> dict:
    s = shape("circle")
    p = ControlParams(path_speed_mm_s=speed_mm_s, path_dir=s.start_dir, mass_kg=2.0,
                      guide_k_n_per_mm=0.5, guide_c_n_s_per_mm=0.05)
    c = Controller(s.mrm, p)
    c.set_mode("guided", s.start)
    n = int(seconds / DT_S)
    tr = c.run(n, DT_S, s.start, Plant())
    d = metrics.distance_outside(s.mrm, tr.pos_mm)
    arc = float(np.sum(np.hypot(*np.diff(tr.pos_mm, axis=0).T)))
    return {"speed_mm_s": speed_mm_s, "mae_mm": float(d.mean()), "max_outside_mm": float(d.max()),
            "mean_speed_mm_s": arc / seconds, "trace": tr, "map": s.mrm}


# -- IEVC variants: does each refinement beat the paper's Algorithm 1? -------------

IEVC_VARIANTS = {
    "paper": {"ievc_variant": "paper", "path_centerline": False},
    "subcell": {"ievc_variant": "subcell", "path_centerline": False},
    "subcell+centerline": {"ievc_variant": "subcell", "path_centerline": True},
}


def compare_ievc_variants(speed_mm_s: float = 50.0, laps_s: float = 10.0) -> dict:
    """Powered Mode on the four Fig. 6 shapes with each IEVC variant: the
    paper's MAE and the distance to the ideal curve."""
    out = {}
    for name, kw in IEVC_VARIANTS.items():
        rows = {}
        for s in ("lemniscate", "circle", "hand_closed", "hand_line"):
            r = run_powered(s, speed_mm_s, laps_s, ControlParams(**kw))
            rows[s] = {k: r[k] for k in ("mae_mm", "max_outside_mm", "ideal_mean_mm", "ideal_max_mm")}
        out[name] = rows
    return out
