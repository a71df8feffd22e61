"""Galoce GPB160 3-axis load cell: force (N) to three bridge output voltages.

Each axis is a strain-gauge bridge excited at ``excitation_v``; at the rated
force it outputs ``sensitivity_mv_per_v * excitation_v`` (1.0 mV/V x 5 V =
5 mV at 10 kg = 98.0665 N by default, DESIGN.md §2).  Per axis the cell
also has a zero balance (bridge offset, drawn per cell within
``zero_balance_fs`` of full scale: the firmware's tare removes it), a
sensitivity tolerance and, optionally, cross-talk between axes.

Sign convention: +x / +y are the hand pushing the handle towards +x / +y
axis coordinates; +z is the hand pressing down on the handle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np

__all__ = ["LoadCellConfig", "LoadCell", "RATED_10KG_N"]

RATED_10KG_N = 10.0 * 9.80665


@dataclass
class LoadCellConfig:
    rated_force_n: float = RATED_10KG_N
    sensitivity_mv_per_v: float = 1.0
    excitation_v: float = 5.0
    sensitivity_tolerance: float = 0.0    # relative, uniform +-, per axis
    zero_balance_fs: float = 0.01         # bridge offset, uniform +- fraction of rated output
    crosstalk: float = 0.0                # off-diagonal coupling, uniform +-, per pair

    def __post_init__(self) -> None:
        if self.rated_force_n <= 0 or self.sensitivity_mv_per_v <= 0 or self.excitation_v <= 0:
            raise ValueError("rated force, sensitivity and excitation must be > 0")


class LoadCell:
    """Linear map force -> voltages: v = M @ F + v0, M and v0 drawn once per cell."""

    def __init__(self, config: LoadCellConfig, rng: np.random.Generator):
        self.config = c = config
        self.full_scale_v = c.sensitivity_mv_per_v * 1e-3 * c.excitation_v
        gain = self.full_scale_v / c.rated_force_n                       # V per N
        sens = 1.0 + rng.uniform(-c.sensitivity_tolerance, c.sensitivity_tolerance, 3)
        m = np.diag(sens * gain)
        if c.crosstalk:
            off = rng.uniform(-c.crosstalk, c.crosstalk, (3, 3)) * gain
            np.fill_diagonal(off, 0.0)
            m = m + off
        self.matrix_v_per_n = m
        self.zero_v = rng.uniform(-c.zero_balance_fs, c.zero_balance_fs, 3) * self.full_scale_v
        self._m = m.tolist()
        self._z = self.zero_v.tolist()

    def voltages(self, f: Sequence[float]) -> Tuple[float, float, float]:
        """Bridge outputs (V) for force ``f`` = (fx, fy, fz) in N."""
        m, z = self._m, self._z
        fx, fy, fz = f
        return (m[0][0] * fx + m[0][1] * fy + m[0][2] * fz + z[0],
                m[1][0] * fx + m[1][1] * fy + m[1][2] * fz + z[1],
                m[2][0] * fx + m[2][1] * fy + m[2][2] * fz + z[2])

    def nominal_volts_per_newton(self) -> float:
        return self.full_scale_v / self.config.rated_force_n
