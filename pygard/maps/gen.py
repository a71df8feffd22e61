"""Random Motion Restriction Maps of the kinds a new user draws, from a seed.

The core's guarantees (``gard_ievc.h``, ``docs/algorithms.md``) are promised
for every map; a property that holds on a handful of hand-made maps proves
little, so the tests and ``gard bench`` (section ``guarantees``) draw maps
from these generators: mazes with dead ends, narrow bands along free curves,
Archimedean spirals, closed Fourier curves, hairpins and tight turns,
crossings at shallow angles, and non-convex star-shaped areas (ROM-like),
at random placement and resolutions 0.25-1 mm.

Every generator is a pure function of its arguments (numpy ``Generator``
seeded by the caller) and returns a :class:`Scene`: the map, the path it was
drawn from (for bands: the centre line, in order, so completion along it can
be measured) and the kind.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..core import MotionRestrictionMap
from .. import maps

WORKSPACE_MM = (650.0, 550.0)
KINDS = ("maze", "band", "spiral", "fourier", "hairpin", "crossing", "star")


@dataclass
class Scene:
    kind: str
    map: MotionRestrictionMap
    #: centre line of a band (n, 2) mm, in drawing order; None for areas
    path_mm: Optional[np.ndarray] = None
    closed: bool = False
    band_mm: float = 0.0
    #: a permitted start point (mm)
    start_mm: tuple = (0.0, 0.0)
    info: dict = field(default_factory=dict)


def _extent(res_mm: float, size_mm=WORKSPACE_MM):
    return (0.0, size_mm[0], 0.0, size_mm[1])


def _band(kind: str, pts: np.ndarray, band_mm: float, res_mm: float, closed: bool,
          info: dict) -> Scene:
    m = maps.from_polyline(pts, band_mm, _extent(res_mm), res_mm, closed=closed)
    path = np.vstack([pts, pts[:1]]) if closed else pts
    return Scene(kind, m, path, closed, band_mm, tuple(float(v) for v in pts[0]), info)


def _resample(pts: np.ndarray, step_mm: float) -> np.ndarray:
    """Points every ``step_mm`` along a polyline (keeps its ends)."""
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(s[-1] / step_mm)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])


def carve_maze(m: MotionRestrictionMap, rng: np.random.Generator, nx: int, ny: int,
               centre: Callable[[int, int], tuple], half: float) -> None:
    """Paint a perfect maze of nx x ny cells into ``m`` (randomised depth-first
    search): each cell a square of side 2 * half around centre(i, j), each step
    of the search a corridor of that width between two cell centres."""
    seen = np.zeros((ny, nx), dtype=bool)
    seen[0, 0] = True
    stack = [(0, 0)]
    x, y = centre(0, 0)
    m.rect(x - half, y - half, x + half, y + half)
    while stack:
        i, j = stack[-1]
        nb = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
              if 0 <= i + di < nx and 0 <= j + dj < ny and not seen[j + dj, i + di]]
        if not nb:
            stack.pop()
            continue
        a, b = nb[rng.integers(len(nb))]
        seen[b, a] = True
        (x0, y0), (x1, y1) = centre(i, j), centre(a, b)
        m.rect(min(x0, x1) - half, min(y0, y1) - half, max(x0, x1) + half, max(y0, y1) + half)
        stack.append((a, b))


def maze(rng: np.random.Generator, res_mm: float = 0.25, corridor_mm: float = 30.0,
         wall_mm: float = 5.0, size_mm=WORKSPACE_MM) -> Scene:
    """A perfect maze (randomised depth-first search) over the workspace:
    corridors ``corridor_mm`` wide separated by walls ``wall_mm`` thick, every
    branch a dead end."""
    pitch = corridor_mm + wall_mm
    nx, ny = int((size_mm[0] - wall_mm) // pitch), int((size_mm[1] - wall_mm) // pitch)
    ox = (size_mm[0] - nx * pitch + wall_mm) / 2
    oy = (size_mm[1] - ny * pitch + wall_mm) / 2
    m = maps.empty(_extent(res_mm, size_mm), res_mm)
    half = corridor_mm / 2

    def centre(i, j):
        return (ox + i * pitch + half, oy + j * pitch + half)

    carve_maze(m, rng, nx, ny, centre, half)
    return Scene("maze", m, None, False, corridor_mm, centre(0, 0),
                 {"corridor_mm": corridor_mm, "wall_mm": wall_mm, "cells": [nx, ny]})


def free_curve(rng: np.random.Generator, res_mm: float = 0.25, band_mm: float = 1.0,
               n_knots: int = 6, margin_mm: float = 60.0, simple: bool = True) -> Scene:
    """An open band along a smooth random curve (Catmull-Rom through random
    knots), turns as tight as the knots make them; ``simple``: knots are
    drawn again until the band does not touch itself (a self-crossing is a
    crossing, which :func:`crossing` draws on purpose)."""
    lo = np.array([margin_mm, margin_mm])
    hi = np.array(WORKSPACE_MM) - margin_mm
    for _ in range(200):
        knots = lo + rng.random((n_knots, 2)) * (hi - lo)
        pts = _resample(_catmull_rom(knots, 40), 0.5)
        if not simple or _is_simple(pts, 4.0 * band_mm + 2.0 * res_mm):
            break
    return _band("band", pts, band_mm, res_mm, False, {"knots": n_knots})


def _is_simple(pts: np.ndarray, clearance_mm: float) -> bool:
    """No two points of the polyline farther apart along it than
    ``3 * clearance`` come closer than ``clearance`` (it neither crosses nor
    touches itself). Points are binned in cells of the clearance, so only
    neighbouring bins are compared."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    key = np.floor(pts / clearance_mm).astype(np.int64)
    bins: dict = {}
    for i, (kx, ky) in enumerate(key):
        bins.setdefault((int(kx), int(ky)), []).append(i)
    for (kx, ky), own in bins.items():
        near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in bins.get((kx + dx, ky + dy), ())]
        a = np.array(own)
        b = np.array(near)
        d = np.hypot(*(pts[a, None, :] - pts[None, b, :]).transpose(2, 0, 1))
        far = np.abs(s[a, None] - s[None, b]) > 3.0 * clearance_mm
        if np.any((d < clearance_mm) & far):
            return False
    return True


def _catmull_rom(knots: np.ndarray, per_segment: int, closed: bool = False) -> np.ndarray:
    p = np.vstack([knots[-1:], knots, knots[:2]]) if closed else np.vstack([knots[:1], knots, knots[-1:]])
    out = []
    segs = len(knots) if closed else len(knots) - 1
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)[:, None]
    for i in range(segs):
        p0, p1, p2, p3 = p[i], p[i + 1], p[i + 2], p[i + 3]
        out.append(0.5 * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
                          + (-p0 + 3 * p1 - 3 * p2 + p3) * t ** 3))
    if not closed:
        out.append(knots[-1:])
    return np.vstack(out)


def spiral(rng: np.random.Generator, res_mm: float = 0.25, band_mm: float = 1.0,
           pitch_mm: float = 40.0, turns: float = 2.5, r0_mm: float = 15.0) -> Scene:
    """An Archimedean spiral r = r0 + pitch * theta / 2 pi, open, at a random
    centre and phase; its inner turn is the tightest curve."""
    th = np.linspace(0.0, 2 * np.pi * turns, int(400 * turns))
    r = r0_mm + pitch_mm * th / (2 * np.pi)
    rmax = r[-1] + band_mm
    c = np.array([rng.uniform(rmax + 5, WORKSPACE_MM[0] - rmax - 5),
                  rng.uniform(rmax + 5, WORKSPACE_MM[1] - rmax - 5)])
    ph = rng.uniform(0, 2 * np.pi)
    pts = c + np.column_stack([r * np.cos(th + ph), r * np.sin(th + ph)])
    return _band("spiral", _resample(pts, 0.5), band_mm, res_mm, False,
                 {"pitch_mm": pitch_mm, "turns": turns, "r0_mm": r0_mm})


def fourier(rng: np.random.Generator, res_mm: float = 0.25, band_mm: float = 1.0,
            r0_mm: float = 150.0, harmonics: int = 5, amp: float = 0.25) -> Scene:
    """A closed band whose radius is a random Fourier series
    r(theta) = r0 (1 + sum a_k cos(k theta + phi_k)), sum |a_k| <= amp."""
    a = rng.random(harmonics)
    a *= amp / a.sum()
    phi = rng.uniform(0, 2 * np.pi, harmonics)
    th = np.linspace(0.0, 2 * np.pi, 2000, endpoint=False)
    r = r0_mm * (1 + sum(a[k] * np.cos((k + 2) * th + phi[k]) for k in range(harmonics)))
    rmax = r0_mm * (1 + amp) + band_mm
    c = np.array([rng.uniform(rmax + 5, WORKSPACE_MM[0] - rmax - 5),
                  rng.uniform(rmax + 5, WORKSPACE_MM[1] - rmax - 5)])
    pts = c + np.column_stack([r * np.cos(th), r * np.sin(th)])
    return _band("fourier", pts, band_mm, res_mm, True, {"r0_mm": r0_mm, "harmonics": harmonics})


def hairpin(rng: np.random.Generator, res_mm: float = 0.25, band_mm: float = 1.0,
            turn_radius_mm: float = 10.0, legs: int = 4, leg_mm: float = 200.0) -> Scene:
    """A meander: straight legs joined by half-circle turns of
    ``turn_radius_mm`` (down to 10 mm), at a random place and angle."""
    pts = [np.array([0.0, 0.0])]
    y = 0.0
    for k in range(legs):
        x0, x1 = (0.0, leg_mm) if k % 2 == 0 else (leg_mm, 0.0)
        seg = np.column_stack([np.linspace(x0, x1, 50), np.full(50, y)])
        pts.append(seg)
        if k < legs - 1:
            th = np.linspace(-np.pi / 2, np.pi / 2, 60)
            cx = x1
            sgn = 1.0 if k % 2 == 0 else -1.0
            turn = np.column_stack([cx + sgn * turn_radius_mm * np.cos(th),
                                    y + turn_radius_mm + turn_radius_mm * np.sin(th)])
            pts.append(turn)
            y += 2 * turn_radius_mm
    p = np.vstack(pts)
    ang = rng.uniform(-0.3, 0.3)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    p = (p - p.mean(axis=0)) @ rot.T
    c = np.array(WORKSPACE_MM) / 2 + rng.uniform(-60, 60, 2)
    return _band("hairpin", _resample(p + c, 0.5), band_mm, res_mm, False,
                 {"turn_radius_mm": turn_radius_mm, "legs": legs})


def crossing(rng: np.random.Generator, res_mm: float = 0.25, band_mm: float = 1.0,
             angle_deg: float = 20.0, length_mm: float = 300.0) -> Scene:
    """Two straight bands crossing at ``angle_deg`` (15-30 is the hard case:
    a long, thin crossing region); the path to follow is the first band."""
    c = np.array(WORKSPACE_MM) / 2 + rng.uniform(-50, 50, 2)
    base = rng.uniform(0, np.pi)
    half = length_mm / 2
    d1 = np.array([np.cos(base), np.sin(base)])
    a2 = base + np.radians(angle_deg)
    d2 = np.array([np.cos(a2), np.sin(a2)])
    p1 = np.vstack([c - half * d1, c + half * d1])
    p2 = np.vstack([c - half * d2, c + half * d2])
    m = maps.from_polyline(p1, band_mm, _extent(res_mm), res_mm)
    m.polyline(p2, band_mm)
    path = _resample(p1, 0.5)
    return Scene("crossing", m, path, False, band_mm, tuple(float(v) for v in path[0]),
                 {"angle_deg": angle_deg})


def star_polygon(rng: np.random.Generator, n_tips: int = 7, r_in_mm: float = 60.0,
                 r_out_mm: float = 170.0, jitter: float = 0.25, per_edge: int = 12,
                 start: Optional[int] = None) -> np.ndarray:
    """A closed, non-convex, star-shaped trace (n, 2) mm around the
    workspace centre, like a patient's ROM recording; it starts at tip
    ``start`` (random if None), the fan's worst case."""
    k = 2 * n_tips
    th = np.sort(rng.uniform(0, 2 * np.pi, 1))[0] + np.arange(k) * (2 * np.pi / k)
    r = np.where(np.arange(k) % 2 == 0, r_out_mm, r_in_mm) * (1 + rng.uniform(-jitter, jitter, k))
    c = np.array(WORKSPACE_MM) / 2
    v = c + np.column_stack([r * np.cos(th), r * np.sin(th)])
    s = int(rng.integers(n_tips)) * 2 if start is None else 2 * start
    v = np.roll(v, -s, axis=0)
    closed = np.vstack([v, v[:1]])
    t = np.linspace(0, 1, per_edge, endpoint=False)[:, None]
    pts = np.vstack([closed[i] + (closed[i + 1] - closed[i]) * t for i in range(k)])
    return pts


def star(rng: np.random.Generator, res_mm: float = 0.5, **kw) -> Scene:
    """A non-convex star-shaped area (a ROM map drawn from its polygon)."""
    poly = star_polygon(rng, **kw)
    m = maps.empty(_extent(res_mm), res_mm)
    m.polygon(poly)
    c = tuple(float(v) for v in np.array(WORKSPACE_MM) / 2)
    return Scene("star", m, np.vstack([poly, poly[:1]]), True, 0.0, c, {"polygon_mm": poly})


GENERATORS: dict[str, Callable[..., Scene]] = {
    "maze": maze, "band": free_curve, "spiral": spiral, "fourier": fourier,
    "hairpin": hairpin, "crossing": crossing, "star": star,
}


def make(kind: str, seed: int, res_mm: Optional[float] = None, **kw) -> Scene:
    """One scene of ``kind`` from ``seed`` (resolution drawn in 0.25-1 mm
    from the seed when not given)."""
    if kind not in GENERATORS:
        raise ValueError(f"unknown map kind {kind!r}; kinds are {list(GENERATORS)}")
    rng = np.random.default_rng(seed)
    if res_mm is None:
        res_mm = float(rng.choice([0.25, 0.5, 1.0]))
    return GENERATORS[kind](rng, res_mm=res_mm, **kw)
