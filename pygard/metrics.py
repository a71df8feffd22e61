"""The paper's error metrics.

* :func:`distance_outside` — the paper's error (§6.2, Fig. 6, Table 3): for
  each recorded position, the distance to the permitted area if the position
  is outside it, else 0. Cells are squares of the map's resolution, so the
  distance is to the nearest permitted cell's square, not its centre.
* :func:`distance_to_curve` — distance to the ideal curve (an implicit curve
  sampled densely, or a polyline), which does not hide errors inside the band.
* :func:`velocity_mae` — mean absolute error per axis (Table 2).
"""
from __future__ import annotations

import numpy as np

from .core import MotionRestrictionMap


def distance_outside(m: MotionRestrictionMap, pos_mm, max_search_mm: float = 20.0) -> np.ndarray:
    """Distance (mm) from each position to the permitted area; 0 inside.
    Positions farther than ``max_search_mm`` from any permitted cell get inf."""
    pos = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    mask = m.to_mask()
    res = m.res_mm
    ox, oy = m.origin_mm
    u = (pos[:, 0] - ox) / res
    v = (pos[:, 1] - oy) / res
    ci = np.floor(u).astype(np.int64)
    cj = np.floor(v).astype(np.int64)
    out = np.full(len(pos), np.inf)
    inside = (ci >= 0) & (ci < m.width) & (cj >= 0) & (cj < m.height)
    here = np.zeros(len(pos), dtype=bool)
    here[inside] = mask[cj[inside], ci[inside]]
    out[here] = 0.0
    todo = np.nonzero(~here)[0]
    k = int(np.ceil(max_search_mm / res))
    # Grow the search window until every point has found a permitted cell or
    # the search limit is reached; most points are resolved at small radii.
    radius = 2
    while len(todo) and radius <= k:
        offs = np.arange(-radius, radius + 1)
        dx, dy = np.meshgrid(offs, offs)
        dx, dy = dx.ravel(), dy.ravel()
        for chunk in np.array_split(todo, max(1, len(todo) // 4096 + 1)):
            cx = ci[chunk, None] + dx[None, :]
            cy = cj[chunk, None] + dy[None, :]
            ok = (cx >= 0) & (cx < m.width) & (cy >= 0) & (cy < m.height)
            perm = np.zeros_like(ok)
            perm[ok] = mask[cy[ok], cx[ok]]
            # distance from the point to the cell square [cx, cx+1) x [cy, cy+1)
            ddx = np.maximum(0.0, np.maximum(cx - u[chunk, None], u[chunk, None] - (cx + 1)))
            ddy = np.maximum(0.0, np.maximum(cy - v[chunk, None], v[chunk, None] - (cy + 1)))
            d = np.where(perm, np.hypot(ddx, ddy) * res, np.inf).min(axis=1)
            # Only trust a hit closer than the window's inner radius.
            good = d <= (radius - 1) * res
            out[chunk[good]] = d[good]
        todo = todo[~np.isfinite(out[todo])]
        radius *= 2
    return out


def mae_outside(m: MotionRestrictionMap, pos_mm) -> float:
    """The paper's MAE: mean of :func:`distance_outside` over all positions."""
    d = distance_outside(m, pos_mm)
    return float(np.mean(d))


def distance_to_points(curve_pts_mm, pos_mm, cell_mm: float = 1.0) -> np.ndarray:
    """Distance from each position to the nearest of a dense set of curve
    points (bucketed, so large sets stay fast)."""
    c = np.asarray(curve_pts_mm, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    key = np.floor(c / cell_mm).astype(np.int64)
    order = np.lexsort((key[:, 1], key[:, 0]))
    c, key = c[order], key[order]
    buckets: dict = {}
    uniq, start = np.unique(key, axis=0, return_index=True)
    ends = np.append(start[1:], len(c))
    for (kx, ky), s, e in zip(uniq.tolist(), start, ends):
        buckets[(kx, ky)] = c[s:e]
    out = np.empty(len(p))
    pk = np.floor(p / cell_mm).astype(np.int64)
    for i, (kx, ky) in enumerate(pk.tolist()):
        best = np.inf
        ring = 0
        while True:
            cand = [buckets[(kx + a, ky + b)] for a in range(-ring - 1, ring + 2)
                    for b in range(-ring - 1, ring + 2) if (kx + a, ky + b) in buckets]
            if cand:
                q = np.vstack(cand)
                best = float(np.min(np.hypot(q[:, 0] - p[i, 0], q[:, 1] - p[i, 1])))
                if best <= (ring + 1) * cell_mm:
                    break
            ring = ring * 2 + 1
            if ring > 512:
                break
        out[i] = best
    return out


def distance_to_polyline(points_mm, pos_mm, closed: bool = False, step_mm: float = 0.005) -> np.ndarray:
    """Distance to a polyline, by sampling it every ``step_mm`` (error <= step/2)."""
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    seg = np.diff(pts, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    dense = [pts[:1]]
    for a, d, n in zip(pts[:-1], seg, np.maximum(1, np.ceil(lens / step_mm)).astype(int)):
        t = (np.arange(1, n + 1) / n)[:, None]
        dense.append(a + t * d)
    return distance_to_points(np.vstack(dense), pos_mm)


def velocity_mae(desired_mm_s, measured_mm_s) -> tuple[float, float]:
    """Per-axis mean absolute velocity error (mm/s), Table 2's metric."""
    d = np.asarray(desired_mm_s, dtype=np.float64).reshape(-1, 2)
    m = np.asarray(measured_mm_s, dtype=np.float64).reshape(-1, 2)
    e = np.abs(d - m).mean(axis=0)
    return float(e[0]), float(e[1])


def hooke_r2(distance_mm, force_n) -> tuple[float, float, float]:
    """Least-squares line force = k d + b; returns (R^2, k, b)."""
    d = np.asarray(distance_mm, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    A = np.column_stack([d, np.ones_like(d)])
    (k, b), *_ = np.linalg.lstsq(A, f, rcond=None)
    pred = k * d + b
    ss_res = float(np.sum((f - pred) ** 2))
    ss_tot = float(np.sum((f - f.mean()) ** 2))
    return (1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0), float(k), float(b)
