"""The benchmark's 2200 x 1700 maps (0.25 mm cells, 550 x 425 mm): a line, a
circle and a maze, each with the same 0.5 mm trajectory band or corridors."""
from __future__ import annotations

import numpy as np

from .maps import gen as mapgen
from . import maps
from .core import MotionRestrictionMap

W, H, RES = 2200, 1700, 0.25
EXTENT = (0.0, W * RES, 0.0, H * RES)


def line() -> MotionRestrictionMap:
    m = maps.empty(EXTENT, RES)
    m.rect(25.0, 212.25, 525.0, 212.75)
    return m


def circle() -> MotionRestrictionMap:
    return maps.from_implicit(maps.circle(180.0, (275.0, 212.5)), 0.5, EXTENT, RES)


def maze(seed: int = 5, cell_mm: float = 25.0, wall_mm: float = 5.0) -> MotionRestrictionMap:
    """A perfect maze (randomised depth-first search, seeded) with corridors
    cell_mm - wall_mm wide: the complicated map of the paper's Table 1 claim."""
    rng = np.random.default_rng(seed)
    nx, ny = int(EXTENT[1] // cell_mm), int(EXTENT[3] // cell_mm)
    m = maps.empty(EXTENT, RES)
    half = (cell_mm - wall_mm) / 2

    def centre(i, j):
        return ((i + 0.5) * cell_mm, (j + 0.5) * cell_mm)

    mapgen.carve_maze(m, rng, nx, ny, centre, half)
    return m


ALL = {"line": line, "circle": circle, "maze": maze}
