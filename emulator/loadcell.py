"""Galoce GPB160 3-axis load cell: force (N) to three bridge output voltages.

Each axis is a strain-gauge bridge excited at ``excitation_v``; at the rated
force it outputs ``sensitivity_mv_per_v * excitation_v`` (1.0 mV/V x 5 V =
5 mV at 10 kg = 98.0665 N by default, docs/hardware.md).  Per axis the cell
also has a zero balance (bridge offset, drawn per cell within
``zero_balance_fs`` of full scale: the firmware's tare removes it), a
sensitivity tolerance and, optionally, cross-talk between axes.

The ``hardware`` plant (gard_emulator.plant) adds what a low-cost cell read next to
two motor drives shows: white noise on each bridge (``noise_fs_rms`` of the
rated output, a new value every ``noise_hold_us``) and a zero drift (creep and
warm-up, a rate drawn per axis within ``drift_fs_per_30min``), besides the
cross-talk.  Both are functions of time only, so observing never changes them.

Sign convention: +x / +y are the hand pushing the handle towards +x / +y
axis coordinates; +z is the hand pressing down on the handle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from .seeding import NormalBlock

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
    noise_fs_rms: float = 0.0             # bridge noise, RMS fraction of rated output
    noise_hold_us: int = 1000             # a new noise value this often (the ADC samples every 12.5 ms)
    drift_fs_per_30min: float = 0.0       # zero drift rate limit, uniform +- per axis

    def __post_init__(self) -> None:
        if self.rated_force_n <= 0 or self.sensitivity_mv_per_v <= 0 or self.excitation_v <= 0:
            raise ValueError("rated force, sensitivity and excitation must be > 0")
        if self.noise_fs_rms < 0 or self.drift_fs_per_30min < 0 or self.crosstalk < 0 or self.noise_hold_us <= 0:
            raise ValueError("noise, drift and cross-talk must be >= 0, the noise hold > 0 us")


class LoadCell:
    """Linear map force -> voltages: v = M @ F + v0, M and v0 drawn once per cell."""

    def __init__(self, config: LoadCellConfig, rng: np.random.Generator,
                 noise_rng: Optional[np.random.Generator] = None):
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
        # time-dependent parts, from their own stream (the cell's static draws stay as they were)
        g = noise_rng if noise_rng is not None else np.random.default_rng(0)
        self.drift_v_per_s = (g.uniform(-c.drift_fs_per_30min, c.drift_fs_per_30min, 3)
                              * self.full_scale_v / 1800.0).tolist()
        self._noisy = c.noise_fs_rms > 0.0
        self._drifting = c.drift_fs_per_30min > 0.0
        self._noise = NormalBlock(g)
        self._noise_v = c.noise_fs_rms * self.full_scale_v
        self._k = -1
        self._n = (0.0, 0.0, 0.0)

    def voltages(self, f: Sequence[float], t_us: int = 0) -> Tuple[float, float, float]:
        """Bridge outputs (V) for force ``f`` = (fx, fy, fz) in N at time ``t_us``."""
        m, z = self._m, self._z
        fx, fy, fz = f
        v = (m[0][0] * fx + m[0][1] * fy + m[0][2] * fz + z[0],
             m[1][0] * fx + m[1][1] * fy + m[1][2] * fz + z[1],
             m[2][0] * fx + m[2][1] * fy + m[2][2] * fz + z[2])
        if not (self._noisy or self._drifting):
            return v
        d = self.drift_v_per_s
        ts = t_us * 1e-6
        n = self.noise_at(t_us)
        return v[0] + d[0] * ts + n[0], v[1] + d[1] * ts + n[1], v[2] + d[2] * ts + n[2]

    def noise_at(self, t_us: int) -> Tuple[float, float, float]:
        """The bridge noise (V) at ``t_us``: fixed within each ``noise_hold_us`` bucket,
        drawn bucket after bucket, so it depends on time only (asked for in time order)."""
        if not self._noisy:
            return 0.0, 0.0, 0.0
        k = t_us // self.config.noise_hold_us
        if k > self._k:
            nxt = self._noise.next
            for _ in range(k - self._k - 1):           # the buckets nobody sampled
                nxt(), nxt(), nxt()
            s = self._noise_v
            self._n = (nxt() * s, nxt() * s, nxt() * s)
            self._k = k
        return self._n

    def nominal_volts_per_newton(self) -> float:
        return self.full_scale_v / self.config.rated_force_n
