"""Where a game fits inside the patient's range of motion.

Targets, fields and mazes are placed inside the ROM map so that the patient
never has to reach outside it. The ROM is read at a coarse pitch (2 mm), a
cell counting as inside only if all of its map cells are permitted, so every
placement is conservative.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..core import MotionRestrictionMap

PITCH_MM = 2.0


def inside_mask(m: MotionRestrictionMap, pitch_mm: float = PITCH_MM) -> np.ndarray:
    """(rows, cols) bool: coarse cells whose every map cell is permitted."""
    k = max(1, int(round(pitch_mm / m.res_mm)))
    mask = m.to_mask()
    h, w = (mask.shape[0] // k) * k, (mask.shape[1] // k) * k
    return mask[:h, :w].reshape(h // k, k, w // k, k).all(axis=(1, 3))


class Placement:
    """The permitted area of one map, read once at the coarse pitch."""

    def __init__(self, m: MotionRestrictionMap, pitch_mm: float = PITCH_MM):
        self.inside = inside_mask(m, pitch_mm)
        self.pitch = max(1, int(round(pitch_mm / m.res_mm))) * m.res_mm
        self.origin = m.origin_mm
        self._circle = None
        out = np.zeros((self.inside.shape[0] + 1, self.inside.shape[1] + 1), dtype=np.int64)
        out[1:, 1:] = np.cumsum(np.cumsum(~self.inside, axis=0), axis=1)
        self._sat = out  # summed-area table of the cells outside: a window fits where it sums to 0

    def inscribed_circle(self) -> tuple[tuple, float]:
        """((cx, cy) mm, radius mm): the largest disc the coarse grid finds
        inside the permitted area, centred on a cell centre (a lower bound on
        the map's own: the coarse cells are conservative)."""
        if self._circle is None:
            self._circle = self._largest_disc()
        return self._circle

    def _largest_disc(self):
        """The Euclidean distance transform (scipy) from every inside cell's
        centre to the nearest outside cell's centre (the grid's border counts
        as outside), d cells; every point of an outside cell is within
        sqrt(2)/2 cells of its centre, so the disc of radius d - sqrt(2)/2
        around an inside centre touches no outside cell. (A chessboard
        erosion, before, found the largest square: 1/sqrt(2) of a round
        ROM's radius.)"""
        from scipy.ndimage import distance_transform_edt

        if not self.inside.any():
            return (float("nan"), float("nan")), 0.0
        d = distance_transform_edt(np.pad(self.inside, 1))[1:-1, 1:-1]
        best = d.max()
        rows, cols = np.nonzero(d >= best - 1e-9)
        # of the cells as far from every wall, the one nearest their centroid: a central one
        i = int(np.argmin((rows - rows.mean()) ** 2 + (cols - cols.mean()) ** 2))
        p, (ox, oy) = self.pitch, self.origin
        return (float(ox + (cols[i] + 0.5) * p), float(oy + (rows[i] + 0.5) * p)), \
            float(max(0.0, best - 0.5 * np.sqrt(2.0)) * p)

    def fit_rect(self, w_mm: float, h_mm: float, prefer_mm=None) -> Optional[tuple]:
        """Lower-left corner (x, y) mm of a w x h rectangle wholly inside the
        permitted area, the one nearest ``prefer_mm`` (default the centre of
        the inscribed disc); None if it fits nowhere."""
        p = self.pitch
        kw, kh = int(np.ceil(w_mm / p)), int(np.ceil(h_mm / p))
        rows, cols = self.inside.shape
        if kw > cols or kh > rows or kw < 1 or kh < 1:
            return None
        t = self._sat
        s = t[kh:, kw:] - t[:-kh, kw:] - t[kh:, :-kw] + t[:-kh, :-kw]
        r, c = np.nonzero(s == 0)
        if len(r) == 0:
            return None
        ox, oy = self.origin
        if prefer_mm is None:
            prefer_mm, _ = self.inscribed_circle()
        cx = ox + (c + kw / 2) * p
        cy = oy + (r + kh / 2) * p
        i = int(np.argmin((cx - prefer_mm[0]) ** 2 + (cy - prefer_mm[1]) ** 2))
        return (float(ox + c[i] * p), float(oy + r[i] * p))

    def largest_rect(self, aspect: float, max_w_mm: float):
        """(x, y, w, h) mm of the largest w x (w / aspect) rectangle inside the
        permitted area (w <= max_w_mm), by bisection on w; None if not even 20 mm fits."""
        lo, hi = 20.0, float(max_w_mm)
        corner = self.fit_rect(lo, lo / aspect)
        if corner is None:
            return None
        best = (corner[0], corner[1], lo, lo / aspect)
        while hi - lo > self.pitch:
            mid = 0.5 * (lo + hi)
            corner = self.fit_rect(mid, mid / aspect)
            if corner is None:
                hi = mid
            else:
                lo = mid
                best = (corner[0], corner[1], mid, mid / aspect)
        return best
