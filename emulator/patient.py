"""Hand-force models: what the user's hand does to the handle, scripted from Python.

A model answers ``force(t_us, x_mm, y_mm, vx_mm_s, vy_mm_s) -> (fx, fy, fz)``
in newtons, given the end-effector state at ``t_us``.  The device is
non-backdrivable, so the force never moves the handle directly; it reaches
the control loop only through the load cell.  Models combine with ``+``.

Random parts draw from named seeded streams handed out by the rig
(:meth:`HandModel.attach`), and are held constant over buckets of
``hold_us``, so the value at a time does not depend on how often anyone asks.

Injected noise, as in the paper's Table 3 (0, 3.8, 7.7 N): the paper does not
define its distribution.  :class:`ForceNoise` draws, per axis (x and y)
independently, a uniform value in [-level, +level] N, held for one ADC
conversion period (12.5 ms) by default: band-limited white noise whose peak
equals the paper's "magnitude" (RMS = level / sqrt(3)).  ``kind="gaussian"``
uses a normal law with standard deviation = level instead.
"""

from __future__ import annotations

import abc
import math
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "HandModel", "ConstantForce", "SpringHand", "HoldAtPoints", "PushToward", "PushIntoWall",
    "ForceNoise", "Scripted", "Schedule", "NoHand", "circle", "polyline",
]

Force = Tuple[float, float, float]
Path = Callable[[float], Tuple[float, float]]


class HandModel(abc.ABC):
    """Base class.  Subclasses implement :meth:`force`; random ones override :meth:`attach`."""

    def attach(self, rng_for: Callable[[str], np.random.Generator]) -> None:
        """Receive the rig's named-stream factory (called once, when installed)."""

    @abc.abstractmethod
    def force(self, t_us: int, x: float, y: float, vx: float, vy: float) -> Force:
        """(fx, fy, fz) in N the hand applies at time t_us with the handle at (x, y) mm."""

    def __add__(self, other: "HandModel") -> "HandModel":
        return _Sum([self, other])


class _Sum(HandModel):
    def __init__(self, parts: List[HandModel]):
        self.parts = []
        for p in parts:
            self.parts.extend(p.parts if isinstance(p, _Sum) else [p])

    def attach(self, rng_for):
        for i, p in enumerate(self.parts):
            p.attach(lambda name, i=i: rng_for(f"{name}.{i}"))

    def force(self, t_us, x, y, vx, vy):
        fx = fy = fz = 0.0
        for p in self.parts:
            a, b, c = p.force(t_us, x, y, vx, vy)
            fx += a
            fy += b
            fz += c
        return fx, fy, fz


class NoHand(HandModel):
    """Nobody touches the handle."""

    def force(self, t_us, x, y, vx, vy):
        return 0.0, 0.0, 0.0


class ConstantForce(HandModel):
    def __init__(self, fx_n: float = 0.0, fy_n: float = 0.0, fz_n: float = 0.0):
        self.f = (float(fx_n), float(fy_n), float(fz_n))

    def force(self, t_us, x, y, vx, vy):
        return self.f


class _BucketNoise:
    """Sequential per-bucket draws: value(t) is fixed for t in [k*hold, (k+1)*hold)."""

    def __init__(self, gen: np.random.Generator, hold_us: int, kind: str, scale: float, dims: int):
        self._gen = gen
        self._hold = hold_us
        self._kind = kind
        self._scale = scale
        self._dims = dims
        self._k = -1
        self._val = (0.0,) * dims

    def _draw(self):
        if self._kind == "uniform":
            v = self._gen.uniform(-self._scale, self._scale, self._dims)
        else:
            v = self._gen.normal(0.0, self._scale, self._dims)
        return tuple(float(a) for a in v)

    def value(self, t_us: int):
        k = t_us // self._hold
        while self._k < k:
            self._k += 1
            self._val = self._draw()
        return self._val


class ForceNoise(HandModel):
    """Random force added to what the load cell measures (paper §6.5, Table 3)."""

    def __init__(self, level_n: float, kind: str = "uniform", hold_us: int = 12_500, stream: str = "noise"):
        if level_n < 0:
            raise ValueError(f"noise level must be >= 0 N, got {level_n}")
        if kind not in ("uniform", "gaussian"):
            raise ValueError(f"noise kind must be 'uniform' or 'gaussian', got {kind!r}")
        if hold_us <= 0:
            raise ValueError(f"hold_us must be > 0, got {hold_us}")
        self.level_n = float(level_n)
        self.kind = kind
        self.hold_us = int(hold_us)
        self.stream = stream
        self._noise: Optional[_BucketNoise] = None

    @property
    def rms_n(self) -> float:
        """Per-axis RMS of the injected force."""
        return self.level_n / math.sqrt(3.0) if self.kind == "uniform" else self.level_n

    def attach(self, rng_for):
        self._noise = _BucketNoise(rng_for(f"patient.{self.stream}"), self.hold_us, self.kind, self.level_n, 2)

    def force(self, t_us, x, y, vx, vy):
        if self.level_n == 0.0:
            return 0.0, 0.0, 0.0
        if self._noise is None:
            raise RuntimeError("ForceNoise must be installed on a rig (rig.set_patient) before use")
        a, b = self._noise.value(t_us)
        return a, b, 0.0


class SpringHand(HandModel):
    """A hand that tries to follow ``target(t_s) -> (x_mm, y_mm)`` through its own impedance.

    F = K (p_target - p) + B (v_target - v), limited to ``max_force_n`` in the
    plane, plus optional tremor (Gaussian, sd ``tremor_n`` per axis, held
    over ``hold_us``) and a constant vertical load ``fz_n`` (arm weight).
    K is in N/mm, B in N.s/mm.
    """

    def __init__(self, target: Path, stiffness_n_per_mm: float = 0.5, damping_n_s_per_mm: float = 0.02,
                 max_force_n: float = 40.0, tremor_n: float = 0.0, fz_n: float = 0.0,
                 hold_us: int = 5_000, stream: str = "hand"):
        if stiffness_n_per_mm < 0 or damping_n_s_per_mm < 0 or max_force_n <= 0 or tremor_n < 0:
            raise ValueError("stiffness, damping, tremor must be >= 0 and max force > 0")
        self.target = target
        self.k = float(stiffness_n_per_mm)
        self.b = float(damping_n_s_per_mm)
        self.max_force_n = float(max_force_n)
        self.tremor_n = float(tremor_n)
        self.fz_n = float(fz_n)
        self.hold_us = int(hold_us)
        self.stream = stream
        self._tremor: Optional[_BucketNoise] = None

    def attach(self, rng_for):
        if self.tremor_n > 0:
            self._tremor = _BucketNoise(rng_for(f"patient.{self.stream}"), self.hold_us, "gaussian",
                                        self.tremor_n, 2)

    def target_velocity(self, t_s: float) -> Tuple[float, float]:
        h = 1e-3
        x1, y1 = self.target(t_s + h)
        x0, y0 = self.target(max(0.0, t_s - h))
        dt = (t_s + h) - max(0.0, t_s - h)
        return (x1 - x0) / dt, (y1 - y0) / dt

    def force(self, t_us, x, y, vx, vy):
        t_s = t_us * 1e-6
        tx, ty = self.target(t_s)
        tvx, tvy = self.target_velocity(t_s)
        fx = self.k * (tx - x) + self.b * (tvx - vx)
        fy = self.k * (ty - y) + self.b * (tvy - vy)
        mag = math.hypot(fx, fy)
        if mag > self.max_force_n:
            s = self.max_force_n / mag
            fx *= s
            fy *= s
        if self._tremor is not None:
            a, b = self._tremor.value(t_us)
            fx += a
            fy += b
        return fx, fy, self.fz_n


class HoldAtPoints(SpringHand):
    """Move to each point in turn (minimum-jerk, ``move_s``) and hold it for ``hold_s`` (paper Fig. 10).

    ``hold_windows()`` lists the (start_s, end_s, point) of each hold, so an
    experiment can average the force where the hand is at rest.
    """

    def __init__(self, points: Sequence[Tuple[float, float]], start: Tuple[float, float],
                 move_s: float = 1.5, hold_s: float = 2.0, t0_s: float = 0.0, **kw):
        if not points:
            raise ValueError("HoldAtPoints needs at least one point")
        if move_s <= 0 or hold_s <= 0:
            raise ValueError("move_s and hold_s must be > 0")
        self.points = [tuple(map(float, p)) for p in points]
        self.start = tuple(map(float, start))
        self.move_s = float(move_s)
        self.hold_s = float(hold_s)
        self.t0_s = float(t0_s)
        super().__init__(self._path, **kw)

    def hold_windows(self) -> List[Tuple[float, float, Tuple[float, float]]]:
        out = []
        t = self.t0_s
        for p in self.points:
            t += self.move_s
            out.append((t, t + self.hold_s, p))
            t += self.hold_s
        return out

    def _path(self, t_s: float) -> Tuple[float, float]:
        t = t_s - self.t0_s
        prev = self.start
        if t <= 0:
            return prev
        seg = self.move_s + self.hold_s
        i = int(t // seg)
        if i >= len(self.points):
            return self.points[-1]
        if i > 0:
            prev = self.points[i - 1]
        p = self.points[i]
        u = (t - i * seg) / self.move_s
        if u >= 1.0:
            return p
        s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)      # minimum jerk
        return prev[0] + (p[0] - prev[0]) * s, prev[1] + (p[1] - prev[1]) * s


class PushToward(HandModel):
    """Push with constant magnitude ``force_n`` towards a point (ramped in over ``ramp_s``).

    Once the handle sits at the point (within ``deadband_mm``) the push stops.
    """

    def __init__(self, point: Tuple[float, float], force_n: float, ramp_s: float = 0.2,
                 t0_s: float = 0.0, deadband_mm: float = 0.5):
        self.point = tuple(map(float, point))
        self.force_n = float(force_n)
        self.ramp_s = float(ramp_s)
        self.t0_s = float(t0_s)
        self.deadband_mm = float(deadband_mm)

    def force(self, t_us, x, y, vx, vy):
        t = t_us * 1e-6 - self.t0_s
        if t <= 0:
            return 0.0, 0.0, 0.0
        dx, dy = self.point[0] - x, self.point[1] - y
        d = math.hypot(dx, dy)
        if d <= self.deadband_mm:
            return 0.0, 0.0, 0.0
        mag = self.force_n * (min(1.0, t / self.ramp_s) if self.ramp_s > 0 else 1.0)
        return mag * dx / d, mag * dy / d, 0.0


class PushIntoWall(HandModel):
    """Push in a fixed direction (degrees, 0 = +x) with ``force_n``, whatever the handle does."""

    def __init__(self, direction_deg: float, force_n: float, ramp_s: float = 0.2, t0_s: float = 0.0,
                 duration_s: Optional[float] = None):
        a = math.radians(direction_deg)
        self.ux, self.uy = math.cos(a), math.sin(a)
        self.force_n = float(force_n)
        self.ramp_s = float(ramp_s)
        self.t0_s = float(t0_s)
        self.duration_s = duration_s

    def force(self, t_us, x, y, vx, vy):
        t = t_us * 1e-6 - self.t0_s
        if t <= 0 or (self.duration_s is not None and t > self.duration_s):
            return 0.0, 0.0, 0.0
        mag = self.force_n * (min(1.0, t / self.ramp_s) if self.ramp_s > 0 else 1.0)
        return mag * self.ux, mag * self.uy, 0.0


class Scripted(HandModel):
    """Any function ``fn(t_s, x, y, vx, vy) -> (fx, fy[, fz])``."""

    def __init__(self, fn: Callable[..., Sequence[float]]):
        self.fn = fn

    def force(self, t_us, x, y, vx, vy):
        f = self.fn(t_us * 1e-6, x, y, vx, vy)
        return (float(f[0]), float(f[1]), float(f[2]) if len(f) > 2 else 0.0)


class Schedule(HandModel):
    """Switch between models over time: ``[(start_s, model), ...]``; before the first, no force."""

    def __init__(self, phases: Sequence[Tuple[float, HandModel]]):
        self.phases = sorted(((float(t), m) for t, m in phases), key=lambda p: p[0])

    def attach(self, rng_for):
        for i, (_t, m) in enumerate(self.phases):
            m.attach(lambda name, i=i: rng_for(f"{name}.phase{i}"))

    def force(self, t_us, x, y, vx, vy):
        t = t_us * 1e-6
        active = None
        for start, m in self.phases:
            if start <= t:
                active = m
            else:
                break
        return active.force(t_us, x, y, vx, vy) if active is not None else (0.0, 0.0, 0.0)


def circle(center: Tuple[float, float], radius_mm: float, period_s: float,
           phase_rad: float = 0.0, t0_s: float = 0.0) -> Path:
    """Target path: a circle traversed counter-clockwise once per ``period_s`` from ``t0_s``."""
    cx, cy = center
    w = 2.0 * math.pi / period_s

    def path(t_s: float) -> Tuple[float, float]:
        a = phase_rad + w * max(0.0, t_s - t0_s)
        return cx + radius_mm * math.cos(a), cy + radius_mm * math.sin(a)
    return path


def polyline(points: Sequence[Tuple[float, float]], speed_mm_s: float, t0_s: float = 0.0) -> Path:
    """Target path: along ``points`` at constant ``speed_mm_s`` from ``t0_s``, then stay at the end."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError("polyline needs at least two (x, y) points")
    if speed_mm_s <= 0:
        raise ValueError(f"speed must be > 0 mm/s, got {speed_mm_s}")
    seg = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])

    def path(t_s: float) -> Tuple[float, float]:
        s = max(0.0, t_s - t0_s) * speed_mm_s
        if s >= cum[-1]:
            return float(pts[-1, 0]), float(pts[-1, 1])
        i = int(np.searchsorted(cum, s, side="right") - 1)
        u = (s - cum[i]) / seg[i] if seg[i] > 0 else 0.0
        p = pts[i] + (pts[i + 1] - pts[i]) * u
        return float(p[0]), float(p[1])
    return path
