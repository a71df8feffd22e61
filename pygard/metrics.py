"""The paper's error metrics.

* :func:`distance_outside` — the paper's error (§6.2, Fig. 6, Table 3): for
  each recorded position, the distance to the permitted area if the position
  is outside it, else 0. Cells are squares of the map's resolution, so the
  distance is to the nearest permitted cell's square, not its centre.
* :func:`distance_to_implicit`, :func:`distance_to_polyline` — distance to the
  ideal curve, which does not hide errors inside the band.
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


def distance_to_implicit(f, pos_mm, iterations: int = 4, h_mm: float = 1e-4) -> np.ndarray:
    """Distance from each position to the curve f(x, y) = 0: Newton projection
    p <- p - f grad f / |grad f|^2 from the position (exact for positions
    near the curve, where the recorded trajectories are)."""
    p0 = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    p = p0.copy()
    for _ in range(iterations):
        x, y = p[:, 0], p[:, 1]
        v = f(x, y)
        gx = (f(x + h_mm, y) - f(x - h_mm, y)) / (2 * h_mm)
        gy = (f(x, y + h_mm) - f(x, y - h_mm)) / (2 * h_mm)
        g2 = gx * gx + gy * gy
        ok = g2 > 1e-18
        step = np.where(ok, v / np.where(ok, g2, 1.0), 0.0)
        p = p - np.column_stack([step * gx, step * gy])
    return np.hypot(*(p - p0).T)


def distance_to_polyline(points_mm, pos_mm, closed: bool = False, chunk: int = 2048) -> np.ndarray:
    """Exact distance from each position to a polyline (point-to-segment)."""
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    a = pts[:-1]
    d = pts[1:] - a
    dd = np.maximum((d * d).sum(axis=1), 1e-30)
    p = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    out = np.empty(len(p))
    for i in range(0, len(p), chunk):
        q = p[i:i + chunk, None, :] - a[None, :, :]
        t = np.clip((q * d[None]).sum(axis=2) / dd[None], 0.0, 1.0)
        r = q - t[..., None] * d[None]
        out[i:i + chunk] = np.sqrt((r * r).sum(axis=2).min(axis=1))
    return out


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
