"""The console's map library: every map the therapist can put on the device.

Maps are made on the device's own grid (its 0x2300 geometry: on the emulated
controller 2600 x 2200 cells of 0.25 mm), with the project's map tools
(:mod:`pygard.maps`): bundled trajectories (the paper's circle and
lemniscate, hand-drawn strokes), the whole clinician workspace, a trajectory
drawn with the mouse (a polyline becomes a band of a chosen width), an
equation (parsed, never evaluated as code: :mod:`pygard.expr`), a PNG. A trajectory keeps its
points: path tracing follows them.
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..sim import experiments as E
from .. import maps
from ..core import MotionRestrictionMap
from ..errors import GardInvalidArgument
from .. import expr

MAX_POINTS = 20000


@dataclass(frozen=True)
class Grid:
    """The device's map geometry and the clinician workspace (mm)."""

    width: int
    height: int
    res_mm: float
    lo_mm: tuple = (5.0, 5.0)
    hi_mm: tuple = (645.0, 545.0)

    @property
    def extent(self) -> tuple:
        return (0.0, self.width * self.res_mm, 0.0, self.height * self.res_mm)

    def empty(self) -> MotionRestrictionMap:
        return MotionRestrictionMap(self.width, self.height, self.res_mm)


@dataclass
class LibraryMap:
    """A map and where it came from; ``path_mm`` for trajectories; ``ref``
    the store's name for it (pygard.store.records.map_ref: ``shape:NAME``, a
    patient's ``map:M-...``, ``app:KIND`` for a map only the console has, or
    None for the whole workspace)."""

    name: str
    mrm: MotionRestrictionMap
    kind: str                          # "trajectory" or "area"
    path_mm: Optional[np.ndarray] = None
    closed: bool = False
    width_mm: Optional[float] = None
    ref: Optional[str] = None

    def describe(self) -> dict:
        mask = self.mrm.to_mask()
        return {"name": self.name, "kind": self.kind, "closed": self.closed, "width_mm": self.width_mm,
                "permitted_mm2": round(float(mask.sum()) * self.mrm.res_mm ** 2, 1),
                "points": 0 if self.path_mm is None else int(len(self.path_mm))}


BUNDLED = {
    "workspace": "the whole clinician workspace (area)",
    "circle": "circle, r = 100 mm (paper Fig. 6B)",
    "lemniscate": "lemniscate x^4 - x^2 + y^2 = 0, 120 mm (paper Fig. 6A)",
    "hand_closed": "hand-drawn closed stroke (paper Fig. 9C)",
    "hand_line": "hand-drawn open stroke",
}


def points_checked(points, what: str = "trajectory", min_points: int = 2) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise GardInvalidArgument(f"{what}: points must be [[x, y], ...] in mm") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < min_points:
        raise GardInvalidArgument(f"{what}: needs at least {min_points} [x, y] points in mm, got shape {pts.shape}")
    if len(pts) > MAX_POINTS:
        raise GardInvalidArgument(f"{what}: {len(pts)} points, at most {MAX_POINTS}")
    if not np.isfinite(pts).all():
        raise GardInvalidArgument(f"{what}: points must be finite")
    return pts


def width_checked(width_mm, what="band width") -> float:
    try:
        w = float(width_mm)
    except (TypeError, ValueError):
        raise GardInvalidArgument(f"{what} {width_mm!r}: a number of mm") from None
    if not 0.25 <= w <= 100:
        raise GardInvalidArgument(f"{what} {w} mm: 0.25..100 mm")
    return w


def workspace(grid: Grid) -> LibraryMap:
    m = grid.empty()
    m.rect(grid.lo_mm[0], grid.lo_mm[1], grid.hi_mm[0], grid.hi_mm[1], permitted=True)
    return LibraryMap("workspace", m, "area")


def trajectory(grid: Grid, points, width_mm: float, closed: bool = False, name: str = "drawn") -> LibraryMap:
    """A band of ``width_mm`` along a polyline (round joins and caps)."""
    pts = points_checked(points)
    w = width_checked(width_mm)
    m = maps.from_polyline(pts, w, grid.extent, grid.res_mm, closed=closed)
    return LibraryMap(name, m, "trajectory", pts, closed, w, ref="app:drawn")


def bundled(grid: Grid, name: str, width_mm: float = 0.5) -> LibraryMap:
    if name == "workspace":
        return workspace(grid)
    if name not in BUNDLED:
        raise GardInvalidArgument(f"no bundled map {name!r}; the library has {sorted(BUNDLED)}")
    s = E.shape(name)
    closed = name != "hand_line"
    lm = trajectory(grid, s.ideal_pts, width_mm, closed=closed, name=name)
    lm.ref = f"shape:{name}"
    return lm


def equation(grid: Grid, text: str, kind: str = "curve", band_mm: float = 1.0) -> LibraryMap:
    """``kind="curve"``: permitted within band/2 of f(x, y) = 0; ``"area"``: F(x, y) < 0."""
    f = expr.parse(text, "equation", kind=expr.NUMBER if kind == "curve" else None)
    if kind == "curve":
        m = maps.from_implicit(f, width_checked(band_mm), grid.extent, grid.res_mm)
    elif kind == "area":
        m = maps.from_area(f, grid.extent, grid.res_mm)
    else:
        raise GardInvalidArgument(f"equation kind {kind!r}: 'curve' (f = 0) or 'area' (F < 0)")
    if not m.to_mask().any():
        raise GardInvalidArgument(f"equation {text!r} permits no cell of the workspace "
                                  "(x, y are mm from the home corner, 0..650 x 0..550)")
    return LibraryMap(f"{kind}: {text}", m, kind if kind == "area" else "trajectory", None, False,
                      band_mm if kind == "curve" else None, ref="app:equation")


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_SIGNATURES = ((b"\xff\xd8\xff", "a JPEG image"), (b"GIF8", "a GIF image"), (b"BM", "a BMP image"),
               (b"%PDF", "a PDF document"), (b"RIFF", "a WebP image"), (b"II*\x00", "a TIFF image"),
               (b"MM\x00*", "a TIFF image"), (b"<svg", "an SVG drawing"), (b"<?xml", "an XML file"))


def _looks_like(data: bytes) -> str:
    for sig, what in _SIGNATURES:
        if data.startswith(sig):
            return f"it is {what}"
    return f"its first bytes are {data[:8]!r}"


def png(grid: Grid, data: bytes, res_mm: float = 1.0, origin_mm=(0.0, 0.0), invert: bool = False) -> LibraryMap:
    """A PNG (dark = permitted, top row = far edge), ``res_mm`` per pixel, placed at ``origin_mm``."""
    if not data:
        raise GardInvalidArgument("PNG: no data received")
    if len(data) > 8 * 1024 * 1024:
        raise GardInvalidArgument(f"PNG: {len(data)} bytes, at most 8 MB")
    if not data.startswith(PNG_SIGNATURE):
        # the page loads PNGs only: a lossy JPEG's ringing would move a wall
        # by a cell or two, and text or a PDF is a wrong file, not a map
        raise GardInvalidArgument(f"PNG: the file is not a PNG ({_looks_like(data)}); "
                                  "save the map as PNG (dark = permitted)")
    r = width_checked(res_mm, "PNG pixel size")
    src = maps.from_image(io.BytesIO(data), r, tuple(float(v) for v in origin_mm),
                          permitted="light" if invert else "dark")
    m = maps.onto_grid(src, grid.width, grid.height, grid.res_mm)
    if not m.to_mask().any():
        raise GardInvalidArgument("PNG: no dark pixel inside the workspace (dark = permitted)")
    return LibraryMap("png", m, "area", ref="app:png")


def rom(grid: Grid, points) -> LibraryMap:
    """The range-of-motion map of a recorded path on the device's grid:
    pygard.maps.from_rom, the very function the store rebuilds a kept ROM
    with (MapRecord.build), so the preview is what is kept: a closed path
    grants what it encloses and nothing more (its polygon; the paper's fan
    of triangles grants area a non-convex path never reached), a path that
    does not come back to its start a band along it (``closed`` says which)."""
    pts = points_checked(points, "ROM recording", 3)
    m = maps.from_rom(pts, grid.extent, grid.res_mm)
    return LibraryMap("rom (preview)", m, "area", pts, maps.trace_is_closed(pts), ref="app:rom_preview")


def stored(grid: Grid, record) -> LibraryMap:
    """A patient's map from the store (pygard.store.MapRecord: a ROM or a
    prescribed path) on the device's grid: rebuilt by the store's own
    MapRecord.build, resampled only if it was kept on another grid."""
    m = record.build()
    if (m.width, m.height, m.res_mm, tuple(m.origin_mm)) != (grid.width, grid.height, grid.res_mm, (0.0, 0.0)):
        m = maps.onto_grid(m, grid.width, grid.height, grid.res_mm)
    pts = np.asarray(record.points_mm, dtype=np.float64)
    if record.kind == "rom":
        return LibraryMap(f"ROM {record.id}", m, "area", pts, True, ref=f"map:{record.id}")
    return LibraryMap(f"path {record.id}", m, "trajectory", pts, record.closed, record.band_mm,
                      ref=f"map:{record.id}")


def view_mask(m: MotionRestrictionMap, mm_per_pixel: float = 1.0) -> np.ndarray:
    """The map at ``mm_per_pixel`` for the page: a pixel is permitted if any
    of its cells is (a 0.5 mm band stays visible), row 0 = y 0."""
    k = max(1, int(round(mm_per_pixel / m.res_mm)))
    mask = m.to_mask()
    h, w = (mask.shape[0] // k) * k, (mask.shape[1] // k) * k
    return mask[:h, :w].reshape(h // k, k, w // k, k).any(axis=(1, 3))


def view_png(m: MotionRestrictionMap, mm_per_pixel: float = 1.0) -> bytes:
    """The map as a PNG for the page's view (permitted light, prohibited dark, y up)."""
    from PIL import Image

    img = np.where(view_mask(m, mm_per_pixel), 236, 52).astype(np.uint8)[::-1]
    buf = io.BytesIO()
    Image.fromarray(img, mode="L").save(buf, format="PNG", optimize=False)
    return buf.getvalue()
