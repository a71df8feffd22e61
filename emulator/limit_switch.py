"""Mechanical home switch: trip point with repeatability, hysteresis, contact bounce, faults.

The switch is actuated when the axis is at or beyond its trip point
(towards its end) and releases only once the axis has moved back by the
hysteresis.  Each change of the clean mechanical state is followed by a
burst of contact bounce: an even number of extra toggles at seeded random
times within ``bounce_max_us``, so the final level is always the new one.
The trip point itself scatters by ``repeatability_mm`` (1 sigma) from one
actuation to the next, drawn when the switch releases.

Fault modes: ``stuck_open`` (reads 0 forever), ``stuck_closed`` (reads 1).
The pin level is 1 when actuated (HIL contract).
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

__all__ = ["LimitSwitchConfig", "LimitSwitch"]


@dataclass
class LimitSwitchConfig:
    """Defaults are ours (a small snap-action microswitch); the paper gives no figures."""

    trip_mm: float = 0.0
    hysteresis_mm: float = 0.1
    repeatability_mm: float = 0.002
    bounce_max_us: int = 2000
    bounce_pairs_max: int = 3         # up to this many extra off/on pairs per transition
    at_min: bool = True               # True: actuated at the low end (x <= trip)

    def __post_init__(self) -> None:
        if self.hysteresis_mm < 0 or self.repeatability_mm < 0:
            raise ValueError("hysteresis and repeatability must be >= 0 mm")
        if self.bounce_max_us < 0 or self.bounce_pairs_max < 0:
            raise ValueError("bounce duration and pair count must be >= 0")


class LimitSwitch:
    FAULTS = (None, "stuck_open", "stuck_closed")

    def __init__(self, config: LimitSwitchConfig, uc_per_mm: float, rng: np.random.Generator):
        self.config = config
        self._rng = rng
        self._sign = -1 if config.at_min else 1
        self._uc_per_mm = uc_per_mm
        self._hyst_uc = int(round(config.hysteresis_mm * uc_per_mm))
        self.pressed = False
        self._draw_trip()
        self._toggles: List[int] = []
        self._bounce_end = -1
        self.fault: Optional[str] = None
        self.transitions = 0
        self.last_transition_us = -1

    def _draw_trip(self) -> None:
        c = self.config
        jitter = self._rng.normal(0.0, c.repeatability_mm) if c.repeatability_mm > 0 else 0.0
        # thresholds on the signed coordinate s*pos: actuate at >= A, release at <= A - hyst
        self._act = int(round(self._sign * (c.trip_mm + jitter) * self._uc_per_mm))
        self._rel = self._act - self._hyst_uc

    @property
    def trip_point_mm(self) -> float:
        """Current (this actuation's) trip point, in axis mm."""
        return self._sign * self._act / self._uc_per_mm

    def check(self, t_us: int, pos_uc: int) -> None:
        """Update the clean state for the axis at ``pos_uc``; called from the drive's loop."""
        key = self._sign * pos_uc
        if self.pressed:
            if key <= self._rel:
                self._transition(t_us, False)
        elif key >= self._act:
            self._transition(t_us, True)

    def _transition(self, t_us: int, pressed: bool) -> None:
        self.pressed = pressed
        self.transitions += 1
        self.last_transition_us = t_us
        c = self.config
        if not pressed:
            self._draw_trip()
        pairs = int(self._rng.integers(0, c.bounce_pairs_max + 1)) if c.bounce_pairs_max else 0
        if pairs and c.bounce_max_us:
            times = np.sort(self._rng.integers(1, c.bounce_max_us + 1, size=2 * pairs))
            self._toggles = [t_us + int(x) for x in times]
            self._bounce_end = self._toggles[-1]
        else:
            self._toggles = []
            self._bounce_end = -1

    def level(self, t_us: int) -> int:
        """Pin level at ``t_us`` (1 = actuated), bounce and faults included."""
        f = self.fault
        if f is not None:
            return 0 if f == "stuck_open" else 1
        clean = 1 if self.pressed else 0
        if t_us < self._bounce_end:
            flips = bisect_right(self._toggles, t_us)
            return clean ^ (flips & 1)
        return clean

    def set_fault(self, fault: Optional[str]) -> None:
        if fault not in self.FAULTS:
            raise ValueError(f"unknown switch fault {fault!r}; expected one of {self.FAULTS}")
        self.fault = fault
