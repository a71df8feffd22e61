"""``gard map``: make and inspect Motion Restriction Maps from the shell."""
from __future__ import annotations

import json

import numpy as np

from . import maps
from .core import MotionRestrictionMap, SpringForceMap


def add_parser(sub) -> None:
    m = sub.add_parser("map", help="make or inspect Motion Restriction Maps")
    ms = m.add_subparsers(dest="map_cmd", required=True)
    mk = ms.add_parser("make", help="make a map (.npz) from an equation, image, polyline or ROM recording")
    src = mk.add_mutually_exclusive_group(required=True)
    src.add_argument("--curve", help="trajectory f(x, y) = 0, numpy expression in x, y (mm)")
    src.add_argument("--area", help="area F(x, y) < 0, numpy expression in x, y (mm)")
    src.add_argument("--image", help="PNG/PGM image: dark pixels permitted, 1 pixel = 1 cell")
    src.add_argument("--polyline", help="text/CSV file of x,y points (mm)")
    src.add_argument("--rom", help="text/CSV file of a recorded closed path x,y (mm)")
    mk.add_argument("--band-mm", type=float, default=0.5, help="trajectory width in mm (curve, polyline)")
    mk.add_argument("--res-mm", type=float, default=0.25, help="cell size in mm")
    mk.add_argument("--extent", type=float, nargs=4, default=(0, 650, 0, 550), metavar=("X0", "X1", "Y0", "Y1"))
    mk.add_argument("--closed", action="store_true", help="close the polyline")
    mk.add_argument("-o", "--out", required=True, help="output .npz")
    mk.add_argument("--png", help="also render to this PNG")
    mk.set_defaults(func=_make)
    info = ms.add_parser("info", help="print a map's size, memory and permitted area as JSON")
    info.add_argument("path")
    info.add_argument("--zone-mm", type=float, default=12.0, help="spring zone for the memory figure")
    info.set_defaults(func=_info)
    ren = ms.add_parser("render", help="render a map (and its spring zone) to PNG")
    ren.add_argument("path")
    ren.add_argument("-o", "--out", required=True)
    ren.add_argument("--zone-mm", type=float, default=None, help="draw the spring zone of this width")
    ren.set_defaults(func=_render)


def _expr(text):
    env = {k: getattr(np, k) for k in ("sin", "cos", "tan", "sqrt", "abs", "exp", "log", "pi", "hypot",
                                       "arctan2", "minimum", "maximum")}
    code = compile(text, "<expression>", "eval")

    def f(X, Y):
        return eval(code, {"__builtins__": {}}, dict(env, x=X, y=Y))
    return f


def _make(a) -> int:
    ext = tuple(a.extent)
    if a.curve:
        m = maps.from_implicit(_expr(a.curve), a.band_mm, ext, a.res_mm)
    elif a.area:
        m = maps.from_area(_expr(a.area), ext, a.res_mm)
    elif a.image:
        m = maps.from_image(a.image, a.res_mm, (ext[0], ext[2]))
    elif a.polyline:
        m = maps.from_polyline(np.loadtxt(a.polyline, delimiter=","), a.band_mm, ext, a.res_mm, a.closed)
    else:
        m = maps.from_rom(np.loadtxt(a.rom, delimiter=","), ext, a.res_mm)
    m.save(a.out)
    if a.png:
        maps.to_image(m, a.png)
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
    m = MotionRestrictionMap.load(a.path)
    spring = SpringForceMap(m, a.zone_mm) if a.zone_mm else None
    maps.to_image(m, a.out, spring)
    return 0
