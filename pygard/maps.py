"""Making Motion Restriction Maps (paper §5.1.1, §6.3) and drawing them.

Every constructor returns a :class:`pygard.core.MotionRestrictionMap` with a
resolution in mm per cell and an origin in mm. Conventions:

* implicit trajectories ``f(x, y) = 0`` are permitted where the distance to
  the curve is below half the band width, the distance being estimated to
  first order as ``|f| / |grad f|`` — so ``band_mm`` is a real width in mm,
  not a level of ``f``;
* areas ``F(x, y) < 0``;
* images: dark pixels are permitted (a black trajectory drawn on white), the
  image's top row is the workspace's far edge (max y), as a picture of the
  workspace seen from above with y pointing up.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from .core import MotionRestrictionMap
from .errors import GardInvalidArgument

Extent = Sequence[float]  # (x0, x1, y0, y1) in mm


def _grid(extent: Extent, res_mm: float):
    x0, x1, y0, y1 = (float(v) for v in extent)
    if not (res_mm > 0 and np.isfinite(res_mm)):
        raise GardInvalidArgument(f"res_mm must be a positive number, got {res_mm}")
    if not (x1 > x0 and y1 > y0):
        raise GardInvalidArgument(f"extent must be (x0, x1, y0, y1) with x1 > x0, y1 > y0; got {extent}")
    w = int(round((x1 - x0) / res_mm))
    h = int(round((y1 - y0) / res_mm))
    xs = x0 + (np.arange(w) + 0.5) * res_mm
    ys = y0 + (np.arange(h) + 0.5) * res_mm
    return xs, ys, (x0, y0)


def _eval(fn: Callable, X, Y, what: str) -> np.ndarray:
    v = np.asarray(fn(X, Y), dtype=np.float64)
    if v.shape != X.shape:
        v = np.broadcast_to(v, X.shape)
    return v


def from_implicit(f: Callable, band_mm: float, extent: Extent, res_mm: float,
                  pool_tiles: Optional[int] = None, rows_per_chunk: int = 256) -> MotionRestrictionMap:
    """Trajectory map of ``f(x, y) = 0`` (x, y in mm, numpy-vectorised ``f``),
    permitted within ``band_mm / 2`` of the curve (first-order distance)."""
    if not (band_mm > 0):
        raise GardInvalidArgument(f"band_mm must be > 0 (a width in mm), got {band_mm}")
    xs, ys, origin = _grid(extent, res_mm)
    h = 0.25 * res_mm
    mask = np.zeros((len(ys), len(xs)), dtype=bool)
    for r0 in range(0, len(ys), rows_per_chunk):
        X, Y = np.meshgrid(xs, ys[r0:r0 + rows_per_chunk])
        v = _eval(f, X, Y, "f")
        gx = (_eval(f, X + h, Y, "f") - _eval(f, X - h, Y, "f")) / (2 * h)
        gy = (_eval(f, X, Y + h, "f") - _eval(f, X, Y - h, "f")) / (2 * h)
        g = np.hypot(gx, gy)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(g > 1e-12, np.abs(v) / g, np.where(np.abs(v) < 1e-12, 0.0, np.inf))
        mask[r0:r0 + rows_per_chunk] = d < 0.5 * band_mm
    return MotionRestrictionMap.from_mask(mask, res_mm, origin, pool_tiles)


def from_area(F: Callable, extent: Extent, res_mm: float, pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    """Area map: permitted where ``F(x, y) < 0``."""
    xs, ys, origin = _grid(extent, res_mm)
    X, Y = np.meshgrid(xs, ys)
    return MotionRestrictionMap.from_mask(_eval(F, X, Y, "F") < 0, res_mm, origin, pool_tiles)


def from_polyline(points_mm, width_mm: float, extent: Extent, res_mm: float, closed: bool = False,
                  pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    """Trajectory map of a thick polyline (e.g. a hand-drawn stroke)."""
    pts = np.asarray(points_mm, dtype=np.float32)
    if closed and len(pts) > 1:
        pts = np.vstack([pts, pts[:1]])
    m = empty(extent, res_mm, pool_tiles)
    for i in range(0, max(1, len(pts) - 1), 4095):
        m.polyline(pts[i:i + 4096], width_mm)
    return m


def from_rom(points_mm, extent: Extent, res_mm: float, pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    """Range-of-motion map from a recorded closed path: the fan of triangles
    from the first point (paper §6.3)."""
    m = empty(extent, res_mm, pool_tiles)
    m.rom_fan(points_mm)
    return m


def empty(extent: Extent, res_mm: float, pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    xs, ys, origin = _grid(extent, res_mm)
    return MotionRestrictionMap(len(xs), len(ys), res_mm, origin, pool_tiles)


def from_image(path, res_mm: float, origin_mm=(0.0, 0.0), threshold: int = 128, invert: bool = False,
               pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    """Map from a PNG/PGM/any Pillow image: pixels darker than ``threshold``
    are permitted (``invert`` swaps). One pixel = one cell of ``res_mm``."""
    from PIL import Image

    try:
        img = Image.open(path).convert("L")
    except (OSError, ValueError) as e:
        raise GardInvalidArgument(f"{path}: cannot read as an image ({e})") from e
    a = np.asarray(img)[::-1]  # image top row = max y
    mask = a < threshold
    if invert:
        mask = ~mask
    return MotionRestrictionMap.from_mask(mask, res_mm, origin_mm, pool_tiles)


def to_image(m: MotionRestrictionMap, path, spring=None) -> None:
    """Write the map as a grayscale PNG (permitted = black on white, y up);
    with ``spring`` the spring zone is drawn in grays."""
    from PIL import Image

    if spring is not None:
        field = spring.to_array().astype(np.float64)
        if field.shape != m.shape:
            k = 2 ** int(spring._c.shift)
            field = np.kron(field, np.ones((k, k)))[: m.height, : m.width]
        img = (field).clip(0, 255)
        img[m.to_mask()] = 0
    else:
        img = np.where(m.to_mask(), 0, 255)
    Image.fromarray(img[::-1].astype(np.uint8), mode="L").save(path)


# -- the paper's trajectories -------------------------------------------------

def lemniscate(scale_mm: float, center_mm=(0.0, 0.0)) -> Callable:
    """x^4 - x^2 + y^2 = 0 (paper Fig. 6A), x and y in units of ``scale_mm``."""
    cx, cy = center_mm

    def f(X, Y):
        x = (X - cx) / scale_mm
        y = (Y - cy) / scale_mm
        return x ** 4 - x ** 2 + y ** 2
    return f


def circle(radius_mm: float, center_mm=(0.0, 0.0)) -> Callable:
    """x^2 + y^2 - r^2 = 0 (paper Fig. 6B)."""
    cx, cy = center_mm

    def f(X, Y):
        return (X - cx) ** 2 + (Y - cy) ** 2 - radius_mm ** 2
    return f
