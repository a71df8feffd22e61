"""Ball-screw axis: position, hard end stops, encoder, load seen by the motor.

The screw is non-backdrivable: nothing but the motor moves it, so the axis
has no force input at all.  The user's force only shows up as extra torque
the motor must supply (:meth:`Axis.accel_limit`), which is how a heavy push
can make the drive's torque limit bite.

Position is kept as an integer number of micro-counts (1e-6 encoder count,
5e-10 mm at the defaults).  Integer steps make a run independent of how it
was observed: advancing the motor in one batch or in several gives the same
bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import contract

__all__ = ["AxisConfig", "Axis", "UC_PER_COUNT"]

UC_PER_COUNT = 1_000_000


@dataclass
class AxisConfig:
    """Mechanics of one axis.  Defaults: DESIGN.md §2 and the HIL contract.

    ``inertia_kgm2`` is reflected to the motor shaft (rotor + screw +
    carriage); ``friction_nm`` is the Coulomb friction at the motor;
    ``screw_efficiency`` converts the user's force into motor torque when
    the motor drives against it.  The three are our estimates for a small
    BLDC on a 12 mm, 2 mm-lead screw; the paper gives none of them.
    """

    name: str = "x"
    travel_mm: float = contract.TRAVEL_X_MM
    lead_mm_per_rev: float = contract.LEAD_MM_PER_REV
    counts_per_rev: int = contract.COUNTS_PER_REV
    stop_margin_mm: float = 3.0      # hard stops at -margin and travel + margin
    initial_mm: float = 100.0
    inertia_kgm2: float = 2.0e-5
    friction_nm: float = 0.02
    screw_efficiency: float = 0.35

    def __post_init__(self) -> None:
        if self.travel_mm <= 0 or self.lead_mm_per_rev <= 0 or self.counts_per_rev <= 0:
            raise ValueError(f"axis {self.name}: travel, lead and counts per rev must be > 0")
        if self.stop_margin_mm < 0:
            raise ValueError(f"axis {self.name}: stop margin must be >= 0, got {self.stop_margin_mm}")
        if not -self.stop_margin_mm <= self.initial_mm <= self.travel_mm + self.stop_margin_mm:
            raise ValueError(f"axis {self.name}: initial position {self.initial_mm} mm is beyond the hard stops")
        if self.inertia_kgm2 <= 0 or not 0 < self.screw_efficiency <= 1:
            raise ValueError(f"axis {self.name}: inertia must be > 0 and efficiency in (0, 1]")


class Axis:
    """One ball-screw axis; the drive moves it with :meth:`move`."""

    def __init__(self, config: AxisConfig):
        self.config = config
        self.counts_per_mm = config.counts_per_rev / config.lead_mm_per_rev
        self.uc_per_mm = self.counts_per_mm * UC_PER_COUNT
        self.pos_uc = int(round(config.initial_mm * self.uc_per_mm))
        self.stop_min_uc = int(round(-config.stop_margin_mm * self.uc_per_mm))
        self.stop_max_uc = int(round((config.travel_mm + config.stop_margin_mm) * self.uc_per_mm))
        self._enc_origin = self.pos_uc // UC_PER_COUNT    # incremental encoder: 0 at power-on
        self.jammed = False
        self.at_stop = False

    @property
    def position_mm(self) -> float:
        return self.pos_uc / self.uc_per_mm

    def encoder_counts(self) -> int:
        """Quantised encoder reading relative to the power-on position."""
        return self.pos_uc // UC_PER_COUNT - self._enc_origin

    def move(self, d_uc: int) -> bool:
        """Move by ``d_uc`` micro-counts; True if a hard stop or a jam blocked the motion."""
        if self.jammed:
            return d_uc != 0
        p = self.pos_uc + d_uc
        if p < self.stop_min_uc:
            self.pos_uc = self.stop_min_uc
            self.at_stop = True
            return True
        if p > self.stop_max_uc:
            self.pos_uc = self.stop_max_uc
            self.at_stop = True
            return True
        self.pos_uc = p
        self.at_stop = False
        return False

    def counts_per_s2(self, rad_s2: float) -> float:
        return rad_s2 / (2.0 * math.pi) * self.config.counts_per_rev

    def load_torque_nm(self, force_n: float) -> float:
        """Motor torque needed to drive the screw against ``force_n`` along the axis."""
        lead_m = self.config.lead_mm_per_rev * 1e-3
        return abs(force_n) * lead_m / (2.0 * math.pi * self.config.screw_efficiency)

    def accel_limit(self, max_torque_nm: float, force_n: float) -> float:
        """Acceleration (counts/s^2) the torque limit allows under user force ``force_n``."""
        spare = max_torque_nm - self.config.friction_nm - self.load_torque_nm(force_n)
        if spare <= 0.0:
            return 0.0
        return self.counts_per_s2(spare / self.config.inertia_kgm2)
