"""Making Motion Restriction Maps (paper §5.1.1, §6.3) and drawing them.

Every constructor returns a :class:`pygard.core.MotionRestrictionMap` with a
resolution in mm per cell and an origin in mm, and checks the size against
:data:`pygard.core.MAX_CELLS` before it allocates anything. Conventions:

* implicit trajectories ``f(x, y) = 0`` are permitted where the distance to
  the curve is below half the band width, the distance being estimated to
  first order as ``|f| / |grad f|`` — so ``band_mm`` is a real width in mm,
  not a level of ``f``. The band is at least one cell wide whatever
  ``band_mm`` is, and wherever ``f`` changes sign between two neighbouring
  cell centres (the curve passes between them) one of the two is permitted,
  so a curve is never broken by the grid (docs/algorithms.md);
* areas ``F(x, y) < 0``, or where ``F`` is true when it is a condition;
* images: one pixel = one cell, the image's top row is the workspace's far
  edge (max y), as a picture of the workspace seen from above with y up;
  ``permitted="dark"`` (default: a black trajectory drawn on white) or
  ``"light"``; transparent pixels are prohibited;
* range of motion from a trace: a closed trace grants its polygon (nonzero
  winding), an open one a band of ``ROM_BAND_MM`` along it; the paper's fan
  of triangles from the first point is ``method="fan"``.

An image of which under 1 % or over 95 % is permitted is probably not what
was meant (inverted, the wrong channel), nor is a map with no permitted cell
at all: the constructors then warn with :class:`GardMapWarning`.
"""
from __future__ import annotations

import math
import warnings
from typing import Callable, Optional, Sequence

import numpy as np

from .. import inputs
from ..core import MotionRestrictionMap, check_cells
from ..errors import GardInvalidArgument

Extent = Sequence[float]  # (x0, x1, y0, y1) in mm

# A trace is closed when its last point is within ROM_CLOSE_MM of its first
# or within ROM_CLOSE_STEPS of its own median step (a recording returns to
# where it started; a list of a polygon's vertices does not repeat the
# first). Closing the gap adds at most a sliver that wide.
ROM_CLOSE_MM = 10.0
ROM_CLOSE_STEPS = 3.0
# Width of the band an open range-of-motion trace grants (half each side).
ROM_BAND_MM = 10.0
ROM_METHODS = ("polygon", "fan")
# Below / above these fractions of permitted cells an image map is probably wrong.
COVERAGE_WARN = (0.01, 0.95)
# A points file (polyline, ROM trace) larger than this is refused unread:
# 65535 points (the C edits' limit) of "xxx.xxxxxx,yyy.yyyyyy" are ~1.4 MB.
MAX_POINTS_FILE_BYTES = 4 << 20
IMAGE_PERMITTED = {"dark": "dark", "black": "dark", "light": "light", "white": "light"}
# Expressions are evaluated this many cells at a time: each temporary array is
# then 2 MB, whatever the map's width (an expression may hold one per level).
CHUNK_CELLS = 1 << 18


class GardMapWarning(UserWarning):
    """A map was made as asked but is probably not what was meant."""


def _grid(extent: Extent, res_mm: float, what: str = "map"):
    try:
        ext = [float(v) for v in extent]
    except (TypeError, ValueError):
        raise GardInvalidArgument(f"extent must be four numbers (x0, x1, y0, y1) in mm, got {extent!r}") from None
    if len(ext) != 4 or not all(math.isfinite(v) for v in ext):
        raise GardInvalidArgument(f"extent must be four finite numbers (x0, x1, y0, y1) in mm, got {extent!r}")
    x0, x1, y0, y1 = ext
    res_mm = _positive(res_mm, "res_mm")
    if not (x1 > x0 and y1 > y0):
        raise GardInvalidArgument(f"extent must be (x0, x1, y0, y1) with x1 > x0, y1 > y0; got {tuple(ext)}")
    # refused before round() and arange(), which would overflow or exhaust memory
    check_cells((x1 - x0) / res_mm, (y1 - y0) / res_mm, f"{what} of extent {tuple(ext)} at res_mm {res_mm:g}")
    w, h = int(round((x1 - x0) / res_mm)), int(round((y1 - y0) / res_mm))
    if w < 1 or h < 1:
        raise GardInvalidArgument(f"extent {tuple(ext)} is smaller than one cell of res_mm {res_mm:g}")
    check_cells(w, h, f"{what} of extent {tuple(ext)} at res_mm {res_mm:g}")
    xs = x0 + (np.arange(w) + 0.5) * res_mm
    ys = y0 + (np.arange(h) + 0.5) * res_mm
    return xs, ys, (x0, y0)


def _positive(v, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise GardInvalidArgument(f"{name} must be a positive number in mm, got {v!r}")
    f = float(v)
    if not (f > 0 and math.isfinite(f)):
        raise GardInvalidArgument(f"{name} must be a positive number in mm, got {v!r}")
    return f


def _eval(fn: Callable, X, Y) -> np.ndarray:
    v = np.asarray(fn(X, Y))
    if v.dtype != bool:
        v = v.astype(np.float64, copy=False)
    return np.broadcast_to(v, X.shape)


def warn_coverage(m: MotionRestrictionMap, what: str, bounds=COVERAGE_WARN) -> None:
    """Warn (GardMapWarning) when the permitted fraction of m is outside
    ``bounds``: an image under 1 % or over 95 % (an inverted picture, the
    wrong channel); a curve, area, polyline or trace that permits nothing
    (bounds = (0, 1): it missed the extent)."""
    frac = float(m.to_mask().mean())
    lo, hi = bounds
    if frac < lo or frac > hi or (lo == 0 and frac == 0):
        if lo == 0:
            msg = f"{what}: no cell of the map is permitted; check the extent and the numbers"
        else:
            side = f"under {100 * lo:g} %" if frac < lo else f"over {100 * hi:g} %"
            msg = (f"{what}: {100 * frac:.3g} % of the map's cells are permitted ({side}); check that this "
                   f"is the map you meant")
        warnings.warn(msg, GardMapWarning, stacklevel=3)


_NOTHING = (0.0, 1.0)  # the bounds of warn_coverage for maps that may be thin or full


def from_implicit(f: Callable, band_mm: float, extent: Extent, res_mm: float,
                  pool_tiles: Optional[int] = None, rows_per_chunk: int = 256) -> MotionRestrictionMap:
    """Trajectory map of ``f(x, y) = 0`` (x, y in mm, numpy-vectorised ``f``),
    permitted within ``band_mm / 2`` of the curve (first-order distance),
    at least one cell wide and without gaps."""
    band_mm = _positive(band_mm, "band_mm")
    xs, ys, origin = _grid(extent, res_mm)
    res_mm = float(res_mm)
    half = max(0.5 * band_mm, 0.5 * res_mm)  # at least one cell wide
    h = 0.25 * res_mm
    mask = np.zeros((len(ys), len(xs)), dtype=bool)
    rows = max(1, min(rows_per_chunk, CHUNK_CELLS // len(xs)))
    prev = None  # (v, d) of the row above the chunk, for the vertical pairs
    for r0 in range(0, len(ys), rows):
        X, Y = np.meshgrid(xs, ys[r0:r0 + rows])
        v = _eval(f, X, Y)
        if v.dtype == bool:
            raise GardInvalidArgument("a curve is f(x, y) = 0 with f a number, not a condition")
        gx = (_eval(f, X + h, Y) - _eval(f, X - h, Y)) / (2 * h)
        gy = (_eval(f, X, Y + h) - _eval(f, X, Y - h)) / (2 * h)
        g = np.hypot(gx, gy)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(g > 1e-12, np.abs(v) / g, np.where(np.abs(v) < 1e-12, 0.0, np.inf))
        d = np.where(np.isfinite(v), d, np.inf)
        m = d < half
        # Continuity: where f changes sign between neighbours the curve passes
        # between them; if the band missed both, permit the nearer one.
        _fill_crossings(m, v, d, axis=1)
        if prev is not None:
            pv, pd, pm = prev
            vv, dd, mm = np.vstack([pv, v[:1]]), np.vstack([pd, d[:1]]), np.vstack([pm, m[:1]])
            _fill_crossings(mm, vv, dd, axis=0)
            mask[r0 - 1] |= mm[0]
            m[0] |= mm[1]
        _fill_crossings(m, v, d, axis=0)
        mask[r0:r0 + rows] = m
        prev = (v[-1:], d[-1:], m[-1:])
    out = MotionRestrictionMap.from_mask(mask, res_mm, origin, pool_tiles)
    warn_coverage(out, "curve", _NOTHING)
    return out


def _fill_crossings(m: np.ndarray, v: np.ndarray, d: np.ndarray, axis: int) -> None:
    """For each pair of neighbours along ``axis`` between which v changes
    sign, permit the one nearer the curve if neither is (in place)."""
    a = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1), slice(None))
    b = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
    va, vb = v[a], v[b]
    cross = np.isfinite(va) & np.isfinite(vb) & ((va < 0) != (vb < 0))
    gap = cross & ~m[a] & ~m[b]
    if not gap.any():
        return
    nearer_a = d[a] <= d[b]
    m[a] |= gap & nearer_a
    m[b] |= gap & ~nearer_a


def from_area(F: Callable, extent: Extent, res_mm: float, pool_tiles: Optional[int] = None,
              rows_per_chunk: int = 256) -> MotionRestrictionMap:
    """Area map: permitted where ``F(x, y) < 0`` or, when ``F`` gives
    booleans (a condition), where it is true."""
    xs, ys, origin = _grid(extent, res_mm)
    mask = np.zeros((len(ys), len(xs)), dtype=bool)
    rows = max(1, min(rows_per_chunk, CHUNK_CELLS // len(xs)))
    for r0 in range(0, len(ys), rows):
        X, Y = np.meshgrid(xs, ys[r0:r0 + rows])
        v = _eval(F, X, Y)
        mask[r0:r0 + rows] = v if v.dtype == bool else v < 0
    out = MotionRestrictionMap.from_mask(mask, float(res_mm), origin, pool_tiles)
    warn_coverage(out, "area", _NOTHING)
    return out


def from_polyline(points_mm, width_mm: float, extent: Extent, res_mm: float, closed: bool = False,
                  pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    """Trajectory map of a thick polyline (e.g. a hand-drawn stroke), at
    least one cell wide."""
    width_mm = max(_positive(width_mm, "band_mm"), float(_positive(res_mm, "res_mm")))
    pts = _points(points_mm, "polyline", 1)
    if closed and len(pts) > 1:
        pts = np.vstack([pts, pts[:1]])
    m = empty(extent, res_mm, pool_tiles)
    _band(m, pts, width_mm)
    warn_coverage(m, "polyline", _NOTHING)
    return m


def _band(m: MotionRestrictionMap, pts: np.ndarray, width_mm: float) -> None:
    # the C edit takes 4096 points a call; consecutive calls share a point
    for i in range(0, max(1, len(pts) - 1), 4095):
        m.polyline(pts[i:i + 4096], width_mm)


def _points(points_mm, what: str, at_least: int) -> np.ndarray:
    pts = np.asarray(points_mm, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise GardInvalidArgument(f"{what}: expected (n, 2) points x, y in mm, got shape {pts.shape}")
    if len(pts) < at_least:
        raise GardInvalidArgument(f"{what}: needs at least {at_least} points, got {len(pts)}")
    if not np.all(np.isfinite(pts)):
        raise GardInvalidArgument(f"{what}: points must be finite numbers (NaN or Inf found)")
    return pts


def trace_is_closed(points_mm) -> bool:
    """True when a trace ends near where it started: within ROM_CLOSE_MM,
    or within ROM_CLOSE_STEPS of its median step."""
    pts = np.asarray(points_mm, dtype=np.float64)
    if len(pts) < 3:
        return False
    gap = float(np.hypot(*(pts[-1] - pts[0])))
    steps = np.hypot(*np.diff(pts, axis=0).T)
    steps = steps[steps > 1e-6]  # a handle at rest repeats its point (up to rounding): no step
    return gap <= ROM_CLOSE_MM or (len(steps) > 0 and gap <= ROM_CLOSE_STEPS * float(np.median(steps)))


def from_rom(points_mm, extent: Extent, res_mm: float, pool_tiles: Optional[int] = None,
             method: str = "polygon", closed: Optional[bool] = None,
             band_mm: float = ROM_BAND_MM) -> MotionRestrictionMap:
    """Range-of-motion map from a recorded trace (paper §6.3: the area the
    patient can move in without injury — the map must not grant more).

    ``method="polygon"`` (default): a closed trace (``closed=None``:
    :func:`trace_is_closed`) grants the cells inside its polygon, nonzero winding
    (gard_map_polygon); an open trace a band of ``band_mm`` along it.
    ``method="fan"``: the paper's union of triangles (P0, Pi, Pi+1), which
    on a non-convex trace also grants area outside it."""
    if method not in ROM_METHODS:
        raise GardInvalidArgument(f"ROM method must be one of {', '.join(ROM_METHODS)}, got {method!r}")
    pts = _points(points_mm, "ROM trace", 3 if method == "fan" else 2)
    m = empty(extent, res_mm, pool_tiles)
    if method == "fan":
        m.rom_fan(pts)
    elif (trace_is_closed(pts) if closed is None else closed) and len(pts) >= 3:
        m.polygon(pts)
    else:
        _band(m, pts, max(_positive(band_mm, "band_mm"), float(res_mm)))
    warn_coverage(m, "ROM", _NOTHING)
    return m


def onto_grid(mrm: MotionRestrictionMap, width: int, height: int, res_mm: float) -> MotionRestrictionMap:
    """``mrm`` resampled at the cell centres of another grid (origin 0, 0): a
    map made at any resolution and place, as a device of that grid holds it."""
    xs = (np.arange(width) + 0.5) * res_mm
    ys = (np.arange(height) + 0.5) * res_mm
    ox, oy = mrm.origin_mm
    i = np.floor((xs - ox) / mrm.res_mm).astype(np.int64)
    j = np.floor((ys - oy) / mrm.res_mm).astype(np.int64)
    okx = (i >= 0) & (i < mrm.width)
    oky = (j >= 0) & (j < mrm.height)
    src = mrm.to_mask()
    out = np.zeros((height, width), dtype=bool)
    out[np.ix_(oky, okx)] = src[np.ix_(j[oky], i[okx])]
    return MotionRestrictionMap.from_mask(out, res_mm)


def empty(extent: Extent, res_mm: float, pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    xs, ys, origin = _grid(extent, res_mm)
    return MotionRestrictionMap(len(xs), len(ys), float(res_mm), origin, pool_tiles)


def read_points(path, what: str = "points file") -> np.ndarray:
    """(n, 2) points from a text/CSV file of ``x,y`` lines in mm: one
    optional header line (the first line that is not numbers), blank lines
    and ``#`` comments skipped; fields separated by commas, semicolons, tabs
    or spaces. Bounded: regular files of at most MAX_POINTS_FILE_BYTES.
    Messages name the file and line, never echo its content."""
    data = inputs.read_bounded(path, MAX_POINTS_FILE_BYTES, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise GardInvalidArgument(f"{what} {path}: not a text file (not UTF-8)") from None
    pts = []
    header_seen = False
    for no, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        fields = [t for t in s.replace(",", " ").replace(";", " ").split()]
        try:
            vals = [float(t) for t in fields]
        except ValueError:
            if not pts and not header_seen:  # a header line such as "x,y" or "x_mm,y_mm"
                header_seen = True
                continue
            raise GardInvalidArgument(f"{what} {path}: line {no} is not two numbers x, y in mm") from None
        if len(vals) != 2:
            raise GardInvalidArgument(f"{what} {path}: line {no} has {len(vals)} fields, expected two "
                                      f"numbers x, y in mm")
        if not all(math.isfinite(v) for v in vals):
            raise GardInvalidArgument(f"{what} {path}: line {no} is not finite")
        pts.append(vals)
    if not pts:
        raise GardInvalidArgument(f"{what} {path}: no points (expected lines of x, y in mm)")
    return np.array(pts, dtype=np.float64)


def from_image(path, res_mm: float, origin_mm=(0.0, 0.0), threshold: float = 0.5, permitted: str = "dark",
               pool_tiles: Optional[int] = None) -> MotionRestrictionMap:
    """Map from a PNG/PGM/any single-frame Pillow image (a path, or a binary
    file object), one pixel = one
    cell of ``res_mm``. ``permitted``: ``"dark"`` (or ``"black"``) pixels,
    luminance below ``threshold`` (a fraction of white, 0.5 = mid grey), or
    ``"light"`` (``"white"``) pixels at or above it. Transparent pixels
    (alpha below half) are prohibited. 1-bit, 8- and 16-bit grey, palette,
    RGB(A) and grey-alpha images are read at their full depth; the EXIF
    orientation is applied; multi-frame images are refused."""
    from PIL import Image, ImageOps

    side = IMAGE_PERMITTED.get(permitted) if isinstance(permitted, str) else None
    if side is None:
        raise GardInvalidArgument(f"permitted must be one of {', '.join(IMAGE_PERMITTED)}, got {permitted!r}")
    if isinstance(threshold, bool) or not (isinstance(threshold, (int, float)) and 0 < threshold < 1):
        raise GardInvalidArgument(f"threshold must be a fraction of white in (0, 1), got {threshold!r}")
    res_mm = _positive(res_mm, "res_mm")
    if hasattr(path, "read"):
        name = "image data"  # bytes from a caller (the app's upload), already bounded by it
    else:
        inputs.regular_file(path, "image")
        name = path
    try:
        with Image.open(path) as img:
            w, h = img.size
            check_cells(w, h, f"{name}: the image")  # before its pixels are decoded
            frames = getattr(img, "n_frames", 1)
            if frames > 1:
                raise GardInvalidArgument(f"{name}: has {frames} frames (animated or multi-page); a map is one "
                                          f"frame: save the one you mean as a PNG")
            img = ImageOps.exif_transpose(img)
            lum, alpha = _luminance_alpha(img, name)
    except GardInvalidArgument:
        raise
    except (OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombError) as e:
        # (Pillow raises SyntaxError for some malformed headers)
        raise GardInvalidArgument(f"{name}: cannot read as an image ({type(e).__name__}: {e})") from None
    mask = (lum < threshold) if side == "dark" else (lum >= threshold)
    mask &= alpha >= 0.5
    out = MotionRestrictionMap.from_mask(mask[::-1], res_mm, origin_mm, pool_tiles)  # image top row = max y
    warn_coverage(out, f"image {name} ({side} permitted)")
    return out


def _luminance_alpha(img, path):
    """Luminance and alpha of every pixel as fractions (h, w)."""
    mode = img.mode
    if mode.startswith("I;16") or mode == "I":
        a = np.asarray(img, dtype=np.float64)
        if a.size and (a.min() < 0 or a.max() > 65535):
            raise GardInvalidArgument(f"{path}: {mode} pixels outside 0..65535; save it as 8- or 16-bit grey")
        return a / 65535.0, np.ones(a.shape)
    if mode == "F":
        raise GardInvalidArgument(f"{path}: floating-point pixels (mode F) are not supported; save it as "
                                  f"8- or 16-bit grey")
    has_alpha = "A" in mode or "a" in mode or "transparency" in img.info
    lum = np.asarray(img.convert("L"), dtype=np.float64) / 255.0
    if has_alpha:
        alpha = np.asarray(img.convert("RGBA").getchannel("A"), dtype=np.float64) / 255.0
    else:
        alpha = np.ones(lum.shape)
    return lum, alpha


def to_image(m: MotionRestrictionMap, target, spring=None) -> None:
    """Write the map as a grayscale PNG (permitted = black on white, y up)
    to a path or a binary file object; with ``spring`` the spring zone is
    drawn in grays."""
    from PIL import Image

    if spring is not None:
        field = spring.to_array().astype(np.float64)
        if field.shape != m.shape:
            k = 2 ** spring.shift
            field = np.kron(field, np.ones((k, k)))[: m.height, : m.width]
        img = (field).clip(0, 255)
        img[m.to_mask()] = 0
    else:
        img = np.where(m.to_mask(), 0, 255)
    Image.fromarray(img[::-1].astype(np.uint8), mode="L").save(target, format="PNG")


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
