"""The mouse (or a finger) as the patient's hand on the emulated device.

Dragging on the app's view pulls the handle through a virtual spring from
the pointer to the handle: ``F = k (pointer - handle) - c v``, capped at
``max_force_n`` in the plane. It is an ordinary emulator hand model
(:class:`gard_emulator.patient.HandModel`): the force reaches the firmware only
through the emulated load cell and ADCs, like a real hand's, so every mode
and game behaves as it would on the device. Released (no pointer), the hand
applies nothing.

The pointer is set from the server's thread while the rig's thread asks for
the force; the state is one tuple, replaced whole (atomic in CPython).
"""
from __future__ import annotations

import math
from typing import Optional

from gard_emulator.patient import HandModel

from ..errors import GardInvalidArgument


def _finite(*v) -> bool:
    return all(isinstance(a, (int, float)) and math.isfinite(a) for a in v)


class PointerHand(HandModel):
    """A capped virtual spring from the pointer (mm) to the handle."""

    def __init__(self, k_n_per_mm: float = 0.4, max_force_n: float = 30.0, c_n_s_per_mm: float = 0.03):
        self.configure(k_n_per_mm, max_force_n, c_n_s_per_mm)
        self._pointer: Optional[tuple] = None
        self._last = (0.0, 0.0)

    def configure(self, k_n_per_mm: float, max_force_n: float, c_n_s_per_mm: float = 0.03) -> None:
        if not (_finite(k_n_per_mm, max_force_n, c_n_s_per_mm) and 0 < k_n_per_mm <= 5
                and 0 < max_force_n <= 60 and 0 <= c_n_s_per_mm <= 1):
            raise GardInvalidArgument(f"hand spring: k {k_n_per_mm} N/mm must be in (0, 5], cap {max_force_n} N "
                                      f"in (0, 60], damping {c_n_s_per_mm} N.s/mm in [0, 1]")
        self.k = float(k_n_per_mm)
        self.max_force_n = float(max_force_n)
        self.c = float(c_n_s_per_mm)

    def move(self, x_mm: float, y_mm: float) -> None:
        """The pointer is down at (x, y) mm (device coordinates)."""
        if not _finite(x_mm, y_mm) or abs(x_mm) > 1e4 or abs(y_mm) > 1e4:
            raise GardInvalidArgument(f"hand pointer ({x_mm!r}, {y_mm!r}) must be finite mm")
        self._pointer = (float(x_mm), float(y_mm))

    def release(self) -> None:
        self._pointer = None

    @property
    def pointer_mm(self) -> Optional[tuple]:
        return self._pointer

    @property
    def last_force_n(self) -> tuple:
        """The force the hand applied when last asked (for the view)."""
        return self._last

    def force(self, t_us, x, y, vx, vy):
        p = self._pointer
        if p is None:
            self._last = (0.0, 0.0)
            return 0.0, 0.0, 0.0
        fx = self.k * (p[0] - x) - self.c * vx
        fy = self.k * (p[1] - y) - self.c * vy
        mag = math.hypot(fx, fy)
        if mag > self.max_force_n:
            s = self.max_force_n / mag
            fx *= s
            fy *= s
        self._last = (fx, fy)
        return fx, fy, 0.0
