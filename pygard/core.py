"""Pythonic classes over the C core: maps, spring fields, the controller.

Layering (as in pynacl): ``_bindings/gard_core.h`` is the cdef, ``errors.check``
turns C status codes into exceptions, and the classes here own the C structs
and every buffer the C side points into, so nothing can be freed under it.
Units are the C core's: mm, mm/s, N, s, kg.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ._gard import ffi, lib
from .errors import GardInvalidArgument, check, error_for

from .names import FLAGS, MODE_NAMES, MODES, flag_names  # noqa: F401  (the C code's names)

TILE = int(lib.GARD_TILE)  # cells a tile side (gard_grid.h)
G_M_S2 = float(lib.GARD_G_M_S2)  # the admittance's g: its friction is mu m g (gard_admittance.h)


# The largest map, in cells (width x height), that pygard makes, loads or
# accepts from an image. The C grid allows 65504 cells a side (4.3 G cells,
# an index alone of 8 MB); on the host a map is also handled as a boolean
# mask (1 byte a cell) and as coordinate arrays while it is made, so 2^26
# cells (64 MB as a mask; the whole 650 x 550 mm workspace at 0.1 mm is 36 M)
# keeps every tool within a few hundred MB. Checked before anything is
# allocated.
MAX_CELLS = 1 << 26


def check_cells(width, height, what: str = "map") -> None:
    """Refuse a map of more than MAX_CELLS cells, naming it and the limit.
    Sizes may be floats (a size not yet rounded, possibly inf)."""
    n = width * height

    def show(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)
    if not n <= MAX_CELLS:  # (also NaN)
        raise GardInvalidArgument(f"{what} would be {show(width)} x {show(height)} = {show(n)} cells, more than "
                                  f"the limit of 2^26 = {MAX_CELLS} cells (pygard.core.MAX_CELLS); use "
                                  f"coarser cells or a smaller extent")


def _f32_xy(points, what: str) -> np.ndarray:
    """(n, 2) float32 C-contiguous view or copy of a point list, checked."""
    a = np.ascontiguousarray(np.asarray(points, dtype=np.float32))
    if a.ndim != 2 or a.shape[1] != 2:
        raise GardInvalidArgument(f"{what}: expected an (n, 2) array of points in mm, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GardInvalidArgument(f"{what}: points must be finite (NaN or Inf found)")
    return a


class _CBacked:
    """A Python object that owns a C object of the core (``_c``, a cffi pointer)."""

    @property
    def cdata(self):
        """The C object (a cffi pointer) for direct calls into ``pygard._gard``;
        owned by this object and valid while it lives."""
        return self._c


@dataclass(frozen=True)
class Rect:
    """A rectangle of map cells [x0, x1) x [y0, y1) touched by an edit."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def empty(self) -> bool:
        return self.x1 <= self.x0 or self.y1 <= self.y0


class MotionRestrictionMap(_CBacked):
    """The paper's Motion Restriction Map: permitted (True) / prohibited cells.

    ``width`` x ``height`` cells of ``res_mm``; cell (0, 0) has its corner at
    ``origin_mm``; row = y. Storage is the C core's tiled bitmap; ``pool_tiles``
    bounds the mixed 32 x 32 tiles it may hold (default: enough for any map,
    as on the host; pass a small number to model an MCU's budget).
    """

    def __init__(self, width: int, height: int, res_mm: float, origin_mm=(0.0, 0.0),
                 pool_tiles: Optional[int] = None):
        for v in (width, height):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise GardInvalidArgument(f"map size must be whole cells, got {width!r} x {height!r}")
        if width > 0 and height > 0:
            check_cells(width, height, f"MotionRestrictionMap({width}, {height})")
        n_index = lib.gard_grid_index_len(int(width), int(height)) if width > 0 and height > 0 else 0
        if n_index == 0:
            raise GardInvalidArgument(
                f"map size {width} x {height} cells is out of range (1..65504 per side)")
        if pool_tiles is None:
            pool_tiles = n_index
        if pool_tiles < 0:
            raise GardInvalidArgument(f"pool_tiles must be >= 0, got {pool_tiles}")
        self._index = ffi.new("uint16_t[]", n_index)
        pool_bytes = int(pool_tiles) * int(lib.gard_grid_tile_bytes(1))  # 1 bit a cell
        self._pool = ffi.new("uint32_t[]", max(1, pool_bytes // 4))
        self._c = ffi.new("gard_map_t *")
        check(lib.gard_map_init(self._c, int(width), int(height), float(res_mm),
                                float(origin_mm[0]), float(origin_mm[1]), self._index, n_index,
                                self._pool, pool_bytes),
              f"MotionRestrictionMap({width}, {height}, res_mm={res_mm}, origin_mm={tuple(origin_mm)})")
        self.version = 0  # bumped by every edit, so dependants know to refresh

    # -- construction -----------------------------------------------------
    @classmethod
    def from_mask(cls, mask, res_mm: float, origin_mm=(0.0, 0.0), pool_tiles=None):
        """A map from a (height, width) boolean array (row = y)."""
        mask = np.asarray(mask)
        if mask.ndim != 2:
            raise GardInvalidArgument(f"mask must be 2-D (rows = y), got shape {mask.shape}")
        m = cls(mask.shape[1], mask.shape[0], res_mm, origin_mm, pool_tiles)
        m.load_mask(mask)
        return m

    def load_mask(self, mask) -> None:
        """Replace the whole map from a boolean array of the map's shape."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.shape:
            raise GardInvalidArgument(f"mask shape {mask.shape} does not match the map's {self.shape}")
        packed = np.ascontiguousarray(np.packbits(mask, axis=1, bitorder="little"))
        check(lib.gard_grid_load_bits(ffi.addressof(self._c.grid), ffi.from_buffer("uint8_t[]", packed),
                                      packed.shape[1]),
              f"load_mask ({self.slots} tiles in the pool)")
        self.version += 1

    # -- geometry ----------------------------------------------------------
    @property
    def width(self) -> int:
        return int(self._c.grid.width)

    @property
    def height(self) -> int:
        return int(self._c.grid.height)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    @property
    def res_mm(self) -> float:
        return float(self._c.res_mm)

    @property
    def origin_mm(self) -> tuple[float, float]:
        return (float(self._c.origin_mm[0]), float(self._c.origin_mm[1]))

    @property
    def extent_mm(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the covered workspace."""
        ox, oy = self.origin_mm
        return (ox, ox + self.width * self.res_mm, oy, oy + self.height * self.res_mm)

    @property
    def slots(self) -> int:
        return int(self._c.grid.slots)

    @property
    def slots_used(self) -> int:
        return int(self._c.grid.used)

    @property
    def bytes_used(self) -> int:
        """Bytes of index plus mixed tiles (what an MCU would need)."""
        return int(lib.gard_map_bytes_used(self._c))

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """x (width,) and y (height,) coordinates of the cell centres, mm."""
        ox, oy = self.origin_mm
        r = self.res_mm
        return ox + (np.arange(self.width) + 0.5) * r, oy + (np.arange(self.height) + 0.5) * r

    def to_mask(self) -> np.ndarray:
        """The map as a (height, width) boolean array."""
        stride = (self.width + 7) // 8
        packed = np.zeros((self.height, stride), dtype=np.uint8)
        check(lib.gard_grid_store_bits(ffi.addressof(self._c.grid), ffi.from_buffer("uint8_t[]", packed),
                                       stride), "to_mask")
        return np.unpackbits(packed, axis=1, bitorder="little", count=self.width).astype(bool)

    def permitted_at(self, x_mm: float, y_mm: float) -> bool:
        return bool(lib.gard_map_permitted_at(self._c, float(x_mm), float(y_mm)))

    # -- edits (atomic; return the touched cell rectangle) ------------------
    def _edit(self, status, rect, what) -> Rect:
        check(status, what)
        self.version += 1
        return Rect(rect.x0, rect.y0, rect.x1, rect.y1)

    def disc(self, cx_mm: float, cy_mm: float, radius_mm: float, permitted: bool = True) -> Rect:
        r = ffi.new("gard_rect_t *")
        return self._edit(lib.gard_map_disc(self._c, float(cx_mm), float(cy_mm), float(radius_mm),
                                            int(bool(permitted)), r), r,
                          f"disc(({cx_mm}, {cy_mm}), r={radius_mm} mm)")

    def rect(self, x0_mm, y0_mm, x1_mm, y1_mm, permitted: bool = True) -> Rect:
        r = ffi.new("gard_rect_t *")
        return self._edit(lib.gard_map_rect(self._c, float(x0_mm), float(y0_mm), float(x1_mm),
                                            float(y1_mm), int(bool(permitted)), r), r,
                          f"rect(({x0_mm}, {y0_mm}), ({x1_mm}, {y1_mm}))")

    def polyline(self, points_mm, width_mm: float, permitted: bool = True) -> Rect:
        """A thick polyline (round caps and joins); at most 4096 points per call."""
        pts = _f32_xy(points_mm, "polyline")
        r = ffi.new("gard_rect_t *")
        return self._edit(lib.gard_map_polyline(self._c, ffi.from_buffer("float[]", pts), len(pts),
                                                float(width_mm), int(bool(permitted)), r), r,
                          f"polyline({len(pts)} points, width={width_mm} mm)")

    def rom_fan(self, points_mm, permitted: bool = True) -> Rect:
        """Range-of-motion fill: union of triangles (P0, Pi, Pi+1), paper §6.3."""
        pts = _f32_xy(points_mm, "rom_fan")
        r = ffi.new("gard_rect_t *")
        return self._edit(lib.gard_map_rom_fan(self._c, ffi.from_buffer("float[]", pts), len(pts),
                                               int(bool(permitted)), r), r,
                          f"rom_fan({len(pts)} points)")

    def polygon(self, points_mm, permitted: bool = True) -> Rect:
        """Fill the closed polygon of a trace (last point joins the first),
        nonzero winding: what a closed range-of-motion trace encloses and
        nothing more (gard_map.h). At most 65535 points."""
        pts = _f32_xy(points_mm, "polygon")
        r = ffi.new("gard_rect_t *")
        nbytes = int(lib.gard_map_polygon_scratch_bytes(len(pts)))
        scratch = ffi.new("uint32_t[]", max(1, (nbytes + 3) // 4))
        return self._edit(lib.gard_map_polygon(self._c, ffi.from_buffer("float[]", pts), len(pts),
                                               int(bool(permitted)), scratch, nbytes, r), r,
                          f"polygon({len(pts)} points)")

    # -- files ---------------------------------------------------------------
    def save(self, target) -> None:
        """Save as .npz (pygard/maps/file.py) to a path, exactly that name, or
        to a binary file object (the CLI opens its -o with pygard.outputs)."""
        from .maps import file as mapfile

        if isinstance(target, (str, bytes, os.PathLike)):
            with open(target, "wb") as f:
                mapfile.write(self, f)
        else:
            mapfile.write(self, target)

    @classmethod
    def load(cls, path, pool_tiles=None) -> "MotionRestrictionMap":
        """Read a map file; sizes are checked before anything is allocated."""
        from .maps import file as mapfile
        from .errors import GardError

        mask, res, origin = mapfile.read(path)
        try:
            return cls.from_mask(mask, res, origin, pool_tiles)
        except GardError as e:  # e.g. a resolution the core refuses: the file is not a valid map
            raise GardInvalidArgument(f"{path}: not a GARD map file ({e})") from None

    def __repr__(self):
        return (f"MotionRestrictionMap({self.width}x{self.height} cells, {self.res_mm} mm/cell, "
                f"origin={self.origin_mm}, {self.slots_used} mixed tiles)")


SPRING_METHODS = {"distance": 0, "paper": 1}


class SpringForceMap(_CBacked):
    """The Spring Force Map of a Motion Restriction Map (paper §5.3).

    ``zone_mm`` is the impedance zone width (L_max); ``shift`` makes a field
    cell 2**shift map cells; ``method`` is ``"distance"`` (Hooke-exact) or
    ``"paper"`` (the paper's disc-convolution). Built on construction.
    """

    def __init__(self, mrm: MotionRestrictionMap, zone_mm: float, shift: int = 0,
                 method: str = "distance", pool_tiles: Optional[int] = None, build: bool = True):
        if method not in SPRING_METHODS:
            raise GardInvalidArgument(f"method must be one of {sorted(SPRING_METHODS)}, got {method!r}")
        if not (isinstance(shift, int) and 0 <= shift <= 4):
            raise GardInvalidArgument(f"shift must be an integer in 0..4, got {shift!r}")
        self.map = mrm
        w = lib.gard_spring_field_side(mrm.width, shift)
        h = lib.gard_spring_field_side(mrm.height, shift)
        n_index = lib.gard_grid_index_len(w, h)
        if pool_tiles is None:
            pool_tiles = n_index
        self._index = ffi.new("uint16_t[]", n_index)
        self._tile_bytes = int(lib.gard_grid_tile_bytes(8))  # a field cell is a byte
        pool_bytes = int(pool_tiles) * self._tile_bytes
        self._pool = ffi.new("uint32_t[]", max(1, pool_bytes // 4))
        self._c = ffi.new("gard_spring_field_t *")
        check(lib.gard_spring_init(self._c, mrm._c, shift, float(zone_mm), SPRING_METHODS[method],
                                   self._index, n_index, self._pool, pool_bytes),
              f"SpringForceMap(zone_mm={zone_mm}, shift={shift}, method={method!r})")
        # Scratch for a whole row of tiles: the host can afford the fastest build.
        nbytes = lib.gard_spring_scratch_bytes_run(self._c, int(self._c.grid.tiles_x))
        self._scratch = ffi.new("uint32_t[]", (nbytes + 3) // 4)
        self._scratch_bytes = ((nbytes + 3) // 4) * 4
        self.method = method
        self.built_version = None
        if build:
            self.build()

    @property
    def zone_mm(self) -> float:
        return float(self._c.zone_mm)

    @property
    def res_mm(self) -> float:
        return float(self._c.res_mm)

    @property
    def valid(self) -> bool:
        return bool(self._c.valid)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self._c.grid.height), int(self._c.grid.width))

    @property
    def shift(self) -> int:
        """A field cell is 2**shift map cells."""
        return int(self._c.shift)

    @property
    def tiles_used(self) -> int:
        """Tiles of the field's pool in use (uniform tiles take none)."""
        return int(self._c.grid.used)

    @property
    def scratch(self) -> tuple:
        """(cffi buffer, bytes): the build and update scratch this field owns."""
        return self._scratch, self._scratch_bytes

    @property
    def bytes_used(self) -> int:
        g = self._c.grid
        return int(g.tiles_x) * int(g.tiles_y) * 2 + int(g.used) * self._tile_bytes

    def build(self) -> None:
        check(lib.gard_spring_build(self._c, self.map._c, self._scratch, self._scratch_bytes),
              f"SpringForceMap.build ({int(self._c.grid.slots)} tiles in the pool)")
        self.built_version = self.map.version

    def update(self, touched: Rect) -> None:
        """Recompute the field around an edited rectangle of map cells."""
        r = ffi.new("gard_rect_t *", (touched.x0, touched.y0, touched.x1, touched.y1))
        check(lib.gard_spring_update(self._c, self.map._c, r, self._scratch, self._scratch_bytes),
              "SpringForceMap.update")
        self.built_version = self.map.version

    def sample(self, x_mm: float, y_mm: float) -> tuple[float, np.ndarray]:
        """(extension fraction 0..1, gradient per mm) at a point, bilinear."""
        p = ffi.new("float[2]", (float(x_mm), float(y_mm)))
        frac = ffi.new("float *")
        grad = ffi.new("float[2]")
        lib.gard_spring_sample(self._c, p, frac, grad)
        return float(frac[0]), np.array([grad[0], grad[1]])

    def to_array(self) -> np.ndarray:
        """Field values 0..255 as a (height, width) uint8 array."""
        h, w = self.shape
        out = np.zeros((h, w), dtype=np.uint8)
        check(lib.gard_grid_store_bytes(ffi.addressof(self._c.grid), ffi.from_buffer("uint8_t[]", out), w),
              "to_array")
        return out


class RingCache(_CBacked):
    """IEVC circle offsets for radii r_min..r_max (Algorithm 4's circleMap)."""

    def __init__(self, r_min: int = 2, r_max: int = 64):
        n = lib.gard_ring_cache_points(int(r_min), int(r_max))
        if n == 0:
            raise GardInvalidArgument(f"ring radii must satisfy 1 <= r_min <= r_max <= 126, got {r_min}, {r_max}")
        self._points = ffi.new("gard_ring_point_t[]", n)
        self._start = ffi.new("uint32_t[]", r_max - r_min + 2)
        self._c = ffi.new("gard_ring_cache_t *")
        check(lib.gard_ring_cache_init(self._c, r_min, r_max, self._points, n, self._start,
                                       r_max - r_min + 2), "RingCache")
        self.r_min, self.r_max, self.n_points = r_min, r_max, n

    @property
    def bytes(self) -> int:
        return self.n_points * ffi.sizeof("gard_ring_point_t") + (self.r_max - self.r_min + 2) * 4


# Where each ControlParams field lives in gard_ctrl_params_t (gard_ctrl.h).
# Fields are float unless they hold a 2-vector (a tuple), a flag (bool) or
# the IEVC variant (its name).
_C_PATH = {
    "v_max_mm_s": "v_max_mm_s", "a_max_mm_s2": "a_max_mm_s2",
    "workspace_min_mm": "workspace_min_mm", "workspace_max_mm": "workspace_max_mm",
    "lookahead_s": "ievc.lookahead_s", "recovery_speed_mm_s": "ievc.recovery_speed_mm_s",
    "brake_mm_s2": "ievc.brake_mm_s2", "wall_decel_mm_s2": "ievc.wall_decel_mm_s2",
    "lag_s": "ievc.lag_s", "ievc_variant": "ievc.variant", "ievc_centerline": "ievc.centerline",
    "path_speed_mm_s": "path_speed_mm_s", "path_dir": "path_dir", "path_centerline": "path_centerline",
    "mass_kg": "admittance.mass_kg", "damping_n_s_per_m": "admittance.damping_n_s_per_m",
    "friction_mu": "admittance.friction_mu", "k_n_per_mm": "impedance.k_n_per_mm",
    "c_n_s_per_mm": "impedance.c_n_s_per_mm", "guide_k_n_per_mm": "guide_k_n_per_mm",
    "guide_c_n_s_per_mm": "guide_c_n_s_per_mm", "guide_lead_mm": "guide_lead_mm",
}
_VECTORS = ("workspace_min_mm", "workspace_max_mm", "path_dir")
_BOOLS = ("ievc_centerline", "path_centerline")
IEVC_VARIANTS = {"subcell": 0, "paper": 1}  # gard_ievc_variant_t


def _c_member(p, path: str):
    *parents, last = path.split(".")
    for name in parents:
        p = getattr(p, name)
    return p, last


def _f32(v) -> float:
    """A C float as the shortest decimal that is that float (0.02f -> 0.02)."""
    return float(str(np.float32(v)))


def _params_from_c(p) -> dict:
    """The ControlParams fields of a gard_ctrl_params_t."""
    out = {}
    for name, path in _C_PATH.items():
        obj, last = _c_member(p, path)
        v = getattr(obj, last)
        if name in _VECTORS:
            out[name] = (_f32(v[0]), _f32(v[1]))
        elif name in _BOOLS:
            out[name] = bool(v)
        elif name == "ievc_variant":
            out[name] = {c: n for n, c in IEVC_VARIANTS.items()}[int(v)]
        else:
            out[name] = _f32(v)
    return out


def _c_defaults() -> dict:
    p = ffi.new("gard_ctrl_params_t *")
    lib.gard_ctrl_default_params(p)
    return _params_from_c(p)


# The defaults are the core's (gard_ctrl_default_params), read once.
_DEFAULTS = _c_defaults()


@dataclass
class ControlParams:
    """Every controller parameter, in the C core's units (see gard_ctrl.h).
    Defaults: gard_ctrl_default_params, read through the binding."""

    v_max_mm_s: float = _DEFAULTS["v_max_mm_s"]
    a_max_mm_s2: float = _DEFAULTS["a_max_mm_s2"]
    workspace_min_mm: tuple = _DEFAULTS["workspace_min_mm"]
    workspace_max_mm: tuple = _DEFAULTS["workspace_max_mm"]
    lookahead_s: float = _DEFAULTS["lookahead_s"]
    recovery_speed_mm_s: float = _DEFAULTS["recovery_speed_mm_s"]
    brake_mm_s2: float = _DEFAULTS["brake_mm_s2"]  # IEVC braking radius: stopping distance at this decel (0 = off)
    wall_decel_mm_s2: float = _DEFAULTS["wall_decel_mm_s2"]  # stopping guard: the deceleration it plans with
    lag_s: float = _DEFAULTS["lag_s"]  # stopping guard: the drives' lag it allows for
    ievc_variant: str = _DEFAULTS["ievc_variant"]  # "subcell" or "paper"
    ievc_centerline: bool = _DEFAULTS["ievc_centerline"]  # free motion aims at a band's centre line
    path_speed_mm_s: float = _DEFAULTS["path_speed_mm_s"]
    path_dir: tuple = _DEFAULTS["path_dir"]
    path_centerline: bool = _DEFAULTS["path_centerline"]  # Powered/guided aim at the band's centre line
    mass_kg: float = _DEFAULTS["mass_kg"]
    damping_n_s_per_m: float = _DEFAULTS["damping_n_s_per_m"]
    friction_mu: float = _DEFAULTS["friction_mu"]
    k_n_per_mm: float = _DEFAULTS["k_n_per_mm"]
    c_n_s_per_mm: float = _DEFAULTS["c_n_s_per_mm"]
    guide_k_n_per_mm: float = _DEFAULTS["guide_k_n_per_mm"]
    guide_c_n_s_per_mm: float = _DEFAULTS["guide_c_n_s_per_mm"]
    guide_lead_mm: float = _DEFAULTS["guide_lead_mm"]

    @classmethod
    def from_c(cls, p) -> "ControlParams":
        """The parameters a gard_ctrl_params_t holds."""
        return cls(**_params_from_c(p))

    def replace(self, **kw) -> "ControlParams":
        return dataclasses.replace(self, **kw)

    def to_c(self):
        if self.ievc_variant not in IEVC_VARIANTS:
            raise GardInvalidArgument(f"ievc_variant must be one of {sorted(IEVC_VARIANTS)}, "
                                      f"got {self.ievc_variant!r}")
        p = ffi.new("gard_ctrl_params_t *")
        for name, path in _C_PATH.items():
            obj, last = _c_member(p, path)
            v = getattr(self, name)
            if name in _VECTORS:
                v = [float(v[0]), float(v[1])]
            elif name in _BOOLS:
                v = int(bool(v))
            elif name == "ievc_variant":
                v = IEVC_VARIANTS[v]
            setattr(obj, last, v)
        return p

    def check(self) -> None:
        """Raise the C core's refusal (gard_ctrl_params_check) naming the
        fields at fault: those that the core refuses even alone, changed
        from the defaults; else every changed field (a refused combination)."""
        st = lib.gard_ctrl_params_check(self.to_c())
        if st >= 0:
            return
        base = ControlParams()
        changed = [f.name for f in dataclasses.fields(self) if getattr(self, f.name) != getattr(base, f.name)]
        alone = [n for n in changed
                 if lib.gard_ctrl_params_check(base.replace(**{n: getattr(self, n)}).to_c()) < 0]
        names = alone or changed
        what = ", ".join(f"{n} = {getattr(self, n)!r}" for n in names)
        raise error_for(st, f"ControlParams: {'the combination ' if not alone else ''}{what}")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _plant_defaults() -> dict:
    p = ffi.new("gard_plant_t *")
    lib.gard_plant_default(p, 0.0, 0.0)
    return {"v_max_mm_s": _f32(p.v_max_mm_s), "a_max_mm_s2": _f32(p.a_max_mm_s2), "tau_s": _f32(p.tau_s),
            "pos_min_mm": (_f32(p.pos_min_mm[0]), _f32(p.pos_min_mm[1])),
            "pos_max_mm": (_f32(p.pos_max_mm[0]), _f32(p.pos_max_mm[1]))}


_PLANT = _plant_defaults()  # gard_plant_default's, read once


@dataclass
class Plant:
    """Motor + ball-screw model for core-only simulation (gard_sim.h);
    defaults: gard_plant_default."""

    v_max_mm_s: float = _PLANT["v_max_mm_s"]
    a_max_mm_s2: float = _PLANT["a_max_mm_s2"]
    tau_s: float = _PLANT["tau_s"]
    pos_min_mm: tuple = _PLANT["pos_min_mm"]
    pos_max_mm: tuple = _PLANT["pos_max_mm"]


@dataclass
class Trace:
    """Per-tick record of a batch run (numpy arrays, one row per tick)."""

    t_s: np.ndarray
    pos_mm: np.ndarray
    vel_mm_s: np.ndarray
    cmd_mm_s: np.ndarray
    force_n: np.ndarray
    spring_n: np.ndarray
    flags: np.ndarray


class Controller(_CBacked):
    """The GARD mode controller (gard_ctrl.h) on a map, with optional spring field."""

    def __init__(self, mrm: MotionRestrictionMap, params: Optional[ControlParams] = None,
                 spring: Optional[SpringForceMap] = None, rings: Optional[RingCache] = None):
        self.params = params or ControlParams()
        self.map = mrm
        self.spring = spring
        if rings is None:
            # Radii up to the reach at the speed limit, plus room for recovery.
            v = self.params.v_max_mm_s
            reach = v * self.params.lookahead_s
            if self.params.brake_mm_s2 > 0:
                reach = max(reach, v * v / (2 * self.params.brake_mm_s2))
            r_max = min(126, max(8, int(math.ceil(reach / mrm.res_mm)) + 4))
            rings = RingCache(2, r_max)
        self.rings = rings
        self._c = ffi.new("gard_ctrl_t *")
        self._in = ffi.new("gard_ctrl_input_t *")
        self._out = ffi.new("gard_ctrl_output_t *")
        check(lib.gard_ctrl_init(self._c, self.params.to_c(), mrm._c,
                                 spring._c if spring is not None else ffi.NULL, rings._c),
              "Controller")

    def set_params(self, params: ControlParams) -> None:
        check(lib.gard_ctrl_set_params(self._c, params.to_c()), f"set_params({params})")
        self.params = params

    def set_spring(self, spring: Optional[SpringForceMap]) -> None:
        check(lib.gard_ctrl_set_field(self._c, spring._c if spring is not None else ffi.NULL), "set_spring")
        self.spring = spring

    @property
    def mode(self) -> str:
        return MODE_NAMES[int(self._c.mode)]

    def set_mode(self, mode: str, pos_mm) -> None:
        if mode not in MODES:
            raise GardInvalidArgument(f"unknown mode {mode!r}; modes are {sorted(MODES)}")
        check(lib.gard_ctrl_set_mode(self._c, MODES[mode], [float(pos_mm[0]), float(pos_mm[1])]),
              f"set_mode({mode!r})")

    def reset(self) -> None:
        lib.gard_ctrl_reset(self._c)

    @property
    def command_mm_s(self) -> np.ndarray:
        return np.array([self._c.v_cmd_mm_s[0], self._c.v_cmd_mm_s[1]])

    @property
    def vlp_mm(self) -> np.ndarray:
        return np.array([self._c.vlp_mm[0], self._c.vlp_mm[1]])

    def step(self, pos_mm, vel_mm_s, force_n, dt_s: float) -> tuple[np.ndarray, int]:
        """One tick; returns (target velocity mm/s, flags). Raises on bad input
        (the C side has then produced a safe decelerating output, see
        ``last_output``)."""
        i = self._in
        i.pos_mm = [float(pos_mm[0]), float(pos_mm[1])]
        i.vel_mm_s = [float(vel_mm_s[0]), float(vel_mm_s[1])]
        i.force_n = [float(force_n[0]), float(force_n[1])]
        i.dt_s = float(dt_s)
        check(lib.gard_ctrl_step(self._c, i, self._out),
              f"step(pos={tuple(pos_mm)}, vel={tuple(vel_mm_s)}, force={tuple(force_n)}, dt={dt_s})")
        o = self._out
        return np.array([o.v_mm_s[0], o.v_mm_s[1]]), int(o.flags)

    @property
    def last_output(self) -> dict:
        o = self._out
        return {"v_mm_s": (o.v_mm_s[0], o.v_mm_s[1]), "spring_n": (o.spring_n[0], o.spring_n[1]),
                "force_total_n": (o.force_total_n[0], o.force_total_n[1]), "flags": int(o.flags)}

    def run(self, n: int, dt_s: float, start_mm, plant: Optional[Plant] = None,
            hand_target_mm=None, hand_k_n_per_mm: float = 0.0, hand_c_n_s_per_mm: float = 0.0,
            extra_force_n=None, hand_f_max_n: float = 1000.0,
            start_vel_mm_s=(0.0, 0.0)) -> Trace:
        """Run ``n`` ticks in C against the plant model and a hand model.

        Hand force = k (target - p) - c v + extra (capped at ``hand_f_max_n``);
        ``hand_target_mm`` and ``extra_force_n`` are (n, 2) arrays or None.
        """
        n = int(n)
        if n < 0:
            raise GardInvalidArgument(f"n must be >= 0, got {n}")
        plant = plant or Plant()
        cp = ffi.new("gard_plant_t *")
        cp.v_max_mm_s, cp.a_max_mm_s2, cp.tau_s = plant.v_max_mm_s, plant.a_max_mm_s2, plant.tau_s
        cp.pos_min_mm, cp.pos_max_mm = list(plant.pos_min_mm), list(plant.pos_max_mm)
        cp.pos_mm = [float(start_mm[0]), float(start_mm[1])]
        cp.vel_mm_s = [float(start_vel_mm_s[0]), float(start_vel_mm_s[1])]
        keep = []

        def arr2(a, what):
            if a is None:
                return ffi.NULL
            a = np.ascontiguousarray(np.asarray(a, dtype=np.float32))
            if a.shape != (n, 2):
                raise GardInvalidArgument(f"{what} must have shape ({n}, 2), got {a.shape}")
            keep.append(a)
            return ffi.from_buffer("float[]", a)

        hand = ffi.new("gard_hand_t *")
        hand.target_mm = arr2(hand_target_mm, "hand_target_mm")
        hand.extra_n = arr2(extra_force_n, "extra_force_n")
        hand.k_n_per_mm, hand.c_n_s_per_mm = hand_k_n_per_mm, hand_c_n_s_per_mm
        hand.f_max_n = hand_f_max_n
        out = {k: np.zeros((n, 2), dtype=np.float32)
               for k in ("pos_mm", "vel_mm_s", "cmd_mm_s", "force_n", "spring_n")}
        flags = np.zeros(n, dtype=np.uint32)
        tr = ffi.new("gard_trace_t *")
        for k, a in out.items():
            setattr(tr, k, ffi.from_buffer("float[]", a))
        tr.flags = ffi.from_buffer("uint32_t[]", flags)
        done = ffi.new("size_t *")
        check(lib.gard_sim_run(self._c, cp, hand, n, float(dt_s), tr, done), f"run(n={n}, dt={dt_s})")
        return Trace(t_s=np.arange(n) * dt_s, flags=flags, **out)
