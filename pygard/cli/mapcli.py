"""``gard map``: make and inspect Motion Restriction Maps from the shell."""
from __future__ import annotations

import json

from .. import expr, maps, outputs
from ..core import MotionRestrictionMap, SpringForceMap

BAND_MM = 0.5  # default trajectory width of --curve and --polyline


def add_parser(sub) -> None:
    m = sub.add_parser("map", help="make or inspect Motion Restriction Maps")
    ms = m.add_subparsers(dest="map_cmd", required=True)
    mk = ms.add_parser("make", help="make a map (.npz) from an equation, image, polyline or ROM recording")
    src = mk.add_mutually_exclusive_group(required=True)
    src.add_argument("--curve", help="trajectory f(x, y) = 0, an expression in x, y (mm): numbers, + - * / %% **, "
                                     "sin cos sqrt hypot ... (pygard/expr.py)")
    src.add_argument("--area", help="area F(x, y) < 0, or a condition such as 'x**2 + y**2 < 50**2'")
    src.add_argument("--image", help="PNG/PGM/... image, 1 pixel = 1 cell (see --permitted)")
    src.add_argument("--polyline", help="text/CSV file of x,y points (mm), a header line allowed")
    src.add_argument("--rom", help="text/CSV file of a recorded range-of-motion trace x,y (mm)")
    mk.add_argument("--band-mm", type=float, default=None,
                    help=f"band width in mm: curve and polyline (default {BAND_MM}), open ROM trace "
                         f"(default {maps.ROM_BAND_MM}); never less than one cell")
    mk.add_argument("--res-mm", type=float, default=0.25, help="cell size in mm")
    mk.add_argument("--extent", type=float, nargs=4, default=(0, 650, 0, 550), metavar=("X0", "X1", "Y0", "Y1"))
    mk.add_argument("--closed", action="store_true", help="close the polyline")
    mk.add_argument("--permitted", choices=sorted(maps.IMAGE_PERMITTED), default="dark",
                    help="image: which pixels are permitted (default dark; transparent ones never are)")
    mk.add_argument("--threshold", type=float, default=0.5,
                    help="image: luminance threshold as a fraction of white (default 0.5)")
    mk.add_argument("--rom-method", choices=maps.ROM_METHODS, default="polygon",
                    help="polygon (default): the trace's polygon, nothing outside it; fan: the paper's "
                         "triangles from the first point")
    mk.add_argument("--rom-trace", choices=("auto", "closed", "open"), default="auto",
                    help=f"auto (default): closed when it ends within {maps.ROM_CLOSE_MM:g} mm or "
                         f"{maps.ROM_CLOSE_STEPS:g} of its steps of its start; open: a band of --band-mm")
    mk.add_argument("-o", "--out", required=True, help="output .npz")
    mk.add_argument("--png", help="also render to this PNG")
    mk.add_argument("--force", action="store_true", help="overwrite existing output files")
    mk.set_defaults(func=_make)
    info = ms.add_parser("info", help="print a map's size, memory and permitted area as JSON")
    info.add_argument("path")
    info.add_argument("--zone-mm", type=float, default=12.0, help="spring zone for the memory figure")
    info.set_defaults(func=_info)
    ren = ms.add_parser("render", help="render a map (and its spring zone) to PNG")
    ren.add_argument("path")
    ren.add_argument("-o", "--out", required=True, help="output .png")
    ren.add_argument("--zone-mm", type=float, default=None, help="draw the spring zone of this width")
    ren.add_argument("--force", action="store_true", help="overwrite an existing output file")
    ren.set_defaults(func=_render)


def build(a) -> MotionRestrictionMap:
    """The map ``gard map make`` arguments describe."""
    ext = tuple(a.extent)
    band = BAND_MM if a.band_mm is None else a.band_mm
    if a.curve is not None:
        return maps.from_implicit(expr.parse(a.curve, "--curve", kind=expr.NUMBER), band, ext, a.res_mm)
    if a.area is not None:
        return maps.from_area(expr.parse(a.area, "--area"), ext, a.res_mm)
    if a.image is not None:
        return maps.from_image(a.image, a.res_mm, (ext[0], ext[2]), threshold=a.threshold, permitted=a.permitted)
    if a.polyline is not None:
        return maps.from_polyline(maps.read_points(a.polyline, "--polyline"), band, ext, a.res_mm, a.closed)
    closed = {"auto": None, "closed": True, "open": False}[a.rom_trace]
    return maps.from_rom(maps.read_points(a.rom, "--rom"), ext, a.res_mm, method=a.rom_method, closed=closed,
                         band_mm=maps.ROM_BAND_MM if a.band_mm is None else a.band_mm)


def _make(a) -> int:
    # refuse the outputs before the work, write them after it
    outputs.check_file(a.out, a.force, ".npz", "-o")
    if a.png:
        outputs.check_file(a.png, a.force, ".png", "--png")
    m = build(a)
    with outputs.open_file(a.out, a.force, ".npz", "-o") as f:
        m.save(f)
    if a.png:
        with outputs.open_file(a.png, a.force, ".png", "--png") as f:
            maps.to_image(m, f)
    print(json.dumps(_summary(m)))
    return 0


def _summary(m: MotionRestrictionMap) -> dict:
    mask = m.to_mask()
    return {"cells": [m.width, m.height], "res_mm": m.res_mm, "origin_mm": m.origin_mm,
            "permitted_cells": int(mask.sum()), "permitted_mm2": float(mask.sum() * m.res_mm ** 2),
            "tiled_bytes": m.bytes_used, "byte_per_cell_bytes": m.width * m.height}


def _info(a) -> int:
    m = MotionRestrictionMap.load(a.path)
    s = _summary(m)
    s["spring_bytes"] = SpringForceMap(m, a.zone_mm).bytes_used
    print(json.dumps(s, indent=1))
    return 0


def _render(a) -> int:
    outputs.check_file(a.out, a.force, ".png", "-o")
    m = MotionRestrictionMap.load(a.path)
    spring = SpringForceMap(m, a.zone_mm) if a.zone_mm else None
    with outputs.open_file(a.out, a.force, ".png", "-o") as f:
        maps.to_image(m, f, spring)
    return 0
