"""Ball-screw axis: position, hard end stops, encoder, load seen by the motor.

The screw is non-backdrivable: nothing but the motor moves it, so the axis
has no force input at all.  The user's force only shows up as extra torque
the motor must supply (:meth:`Axis.accel_limit`), which is how a heavy push
can make the drive's torque limit bite.

Position is kept as an integer number of micro-counts (1e-6 encoder count,
5e-10 mm at the defaults).  Integer steps make a run independent of how it
was observed: advancing the motor in one batch or in several gives the same
bits.

Between the motor (whose angle the encoder measures) and the handle sit the
screw's transmission errors (all zero by default, the ``ideal`` plant; the
``hardware`` plant of :mod:`gard_emulator.plant` sets them from datasheets):

* lead error: the carriage travels ``motor_mm + e(motor_mm)``, a straight
  representative travel error (``lead_error_um_per_300mm``) plus a
  once-per-revolution variation (``lead_wobble_um`` peak to peak);
* backlash: the nut's axial play ``backlash_mm``; the carriage sits anywhere
  in that dead band (a play operator: it moves only when a face of the nut
  pushes it), unless the user's force exceeds the carriage's guide friction,
  which presses it against the face the force points to;
* axial compliance of screw, nut and bearings: the force shifts the carriage
  by F / ``axial_stiffness_n_per_mm``.

The encoder sees none of them; the home switch and the handle see them all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Tuple

from . import contract

__all__ = ["AxisConfig", "Axis", "GantryConfig", "UC_PER_COUNT"]

UC_PER_COUNT = 1_000_000


@dataclass
class AxisConfig:
    """Mechanics of one axis.  Defaults: docs/hardware.md and the HIL contract.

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
    viscous_nm_per_rad_s: float = 0.0     # viscous friction at the motor (drive's PI loop model)
    # transmission errors between motor and carriage (0: the ideal plant)
    lead_error_um_per_300mm: float = 0.0  # representative travel error of this screw (signed)
    lead_wobble_um: float = 0.0           # variation within one revolution, peak to peak
    lead_wobble_phase_rad: float = 0.0
    backlash_mm: float = 0.0              # nut axial play (dead band width)
    guide_friction_n: float = 0.0         # carriage guide friction: a larger force takes up the play
    axial_stiffness_n_per_mm: float = math.inf   # screw + nut + support bearing, in series

    def __post_init__(self) -> None:
        if self.travel_mm <= 0 or self.lead_mm_per_rev <= 0 or self.counts_per_rev <= 0:
            raise ValueError(f"axis {self.name}: travel, lead and counts per rev must be > 0")
        if self.stop_margin_mm < 0:
            raise ValueError(f"axis {self.name}: stop margin must be >= 0, got {self.stop_margin_mm}")
        if not -self.stop_margin_mm <= self.initial_mm <= self.travel_mm + self.stop_margin_mm:
            raise ValueError(f"axis {self.name}: initial position {self.initial_mm} mm is beyond the hard stops")
        if self.inertia_kgm2 <= 0 or not 0 < self.screw_efficiency <= 1:
            raise ValueError(f"axis {self.name}: inertia must be > 0 and efficiency in (0, 1]")
        if self.backlash_mm < 0 or self.guide_friction_n < 0 or self.lead_wobble_um < 0:
            raise ValueError(f"axis {self.name}: backlash, guide friction and lead wobble must be >= 0")
        if not self.axial_stiffness_n_per_mm > 0 or self.viscous_nm_per_rad_s < 0 or self.friction_nm < 0:
            raise ValueError(f"axis {self.name}: stiffness must be > 0, friction >= 0")
        for k in ("lead_error_um_per_300mm", "lead_wobble_phase_rad"):
            if not math.isfinite(getattr(self, k)):
                raise ValueError(f"axis {self.name}: {k} must be finite")

    @property
    def transmission_ideal(self) -> bool:
        """True when the carriage follows the motor exactly (no lead error, play or compliance)."""
        return (self.lead_error_um_per_300mm == 0.0 and self.lead_wobble_um == 0.0
                and self.backlash_mm == 0.0 and math.isinf(self.axial_stiffness_n_per_mm))


@dataclass
class GantryConfig:
    """Compliance between the carriages and the handle (infinite: rigid, the ideal plant).

    ``post_stiffness_n_per_mm``: the handle post bending, same in x and y.
    ``beam_ei_n_mm2``: bending stiffness E*I of the x-axis actuator, carried at its x = 0
    end by the y carriage: a y force at the handle bends it as a cantilever of length x,
    stiffness 3 E I / x^3 (GARD's Fig. 2: the y actuator moves the x actuator).
    """

    post_stiffness_n_per_mm: float = math.inf
    beam_ei_n_mm2: float = math.inf
    beam_min_mm: float = 50.0     # the beam's clamped length: below it the y carriage itself holds

    def __post_init__(self) -> None:
        if not (self.post_stiffness_n_per_mm > 0 and self.beam_ei_n_mm2 > 0 and self.beam_min_mm > 0):
            raise ValueError("gantry stiffnesses and the beam's clamped length must be > 0")

    @property
    def rigid(self) -> bool:
        return math.isinf(self.post_stiffness_n_per_mm) and math.isinf(self.beam_ei_n_mm2)

    def compliance_mm_per_n(self, x_mm: float) -> Tuple[float, float]:
        """(x, y) deflection of the handle per newton at the handle, the carriage at ``x_mm``."""
        post = 1.0 / self.post_stiffness_n_per_mm
        L = max(x_mm, self.beam_min_mm)
        return post, post + L ** 3 / (3.0 * self.beam_ei_n_mm2)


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
        c = config
        self.ideal = c.transmission_ideal
        self._half_play_mm = c.backlash_mm / 2.0
        self.play_mm = -self._half_play_mm     # carriage - nut: at power-on pushed by the nut's -x face
        self._play_nut = self.pos_uc / self.uc_per_mm
        self._lead_slope = c.lead_error_um_per_300mm * 1e-3 / 300.0
        self._wobble_mm = c.lead_wobble_um * 1e-3 / 2.0
        self._wobble_k = 2.0 * math.pi / c.lead_mm_per_rev
        self._axial_mm_per_n = 1.0 / c.axial_stiffness_n_per_mm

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

    # ---------------------------------------------------- the transmission
    def lead_error_mm(self, motor_mm: float) -> float:
        """Carriage travel beyond the nominal lead at motor position ``motor_mm`` (0 at home)."""
        return self._lead_slope * motor_mm + self._wobble_mm * math.sin(
            self._wobble_k * motor_mm + self.config.lead_wobble_phase_rad)

    def _play_at(self, nut_mm: float, force_n: float) -> float:
        """Carriage - nut when the nut is at ``nut_mm`` (a play operator).

        A user force larger than the guide friction presses the carriage against the
        face it points to; otherwise the carriage stays where it was unless a face of
        the nut has come up to it (then it is pushed along)."""
        h = self._half_play_mm
        g = self.config.guide_friction_n
        if force_n > g:
            return h
        if force_n < -g:
            return -h
        off = self._play_nut + self.play_mm - nut_mm   # the carriage has not moved by itself
        return h if off > h else (-h if off < -h else off)

    def update_play(self, force_n: float) -> None:
        """Commit the play after a move of the nut (the drive's loop, every grid step)."""
        if self._half_play_mm == 0.0:
            return
        nut = self.pos_uc / self.uc_per_mm
        self.play_mm = self._play_at(nut, force_n)
        self._play_nut = nut

    def carriage_mm(self, motor_mm: float, force_n: float) -> float:
        """Where the carriage is when the motor side is at ``motor_mm`` and the user pushes ``force_n``."""
        if self.ideal:
            return motor_mm
        play = self._play_at(motor_mm, force_n) if self._half_play_mm else 0.0
        return motor_mm + self.lead_error_mm(motor_mm) + play + force_n * self._axial_mm_per_n

    def carriage_uc(self, force_n: float) -> int:
        """:meth:`carriage_mm` at the current grid position, in micro-counts (the home switch)."""
        if self.ideal:
            return self.pos_uc
        return int(round(self.carriage_mm(self.pos_uc / self.uc_per_mm, force_n) * self.uc_per_mm))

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
