"""One telemetry schema for every device front-end (pygard/device/frontend.py).

A run's telemetry as numpy arrays, one row per sample, in the device's time:
the CANopen client's rows are the TPDO sets (100 Hz, pygard.device), the
emulated device's its firmware ticks (1 kHz, pygard.sim.hil, which adds the
firmware's per-tick internals). Columns a source cannot know are None: the
handle's true position and velocity exist only on the emulator (real hardware
has only its encoders); a TPDO set carries the mode and the status flags, a
tick record does not. evaluate(), the store and the plots read these names.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import ClassVar, Optional

import numpy as np


@dataclass(kw_only=True)
class Telemetry:
    """A run's samples (n rows): positions in mm, velocities in mm/s, forces in N."""

    t_s: np.ndarray                        # the device's time (s)
    pos_mm: np.ndarray                     # the firmware's (homed) position, (n, 2)
    vel_mm_s: np.ndarray                   # drive velocity actual, (n, 2)
    force_n: np.ndarray                    # load cell force, (n, 2) or (n, 3) with z
    desired_mm_s: np.ndarray               # the motion source's output (the virtual dynamics' velocity), (n, 2)
    state: np.ndarray                      # gard_fw_state_t (pygard.names.STATES)
    first_fault: Optional[np.ndarray] = None   # gard_fw_fault_t of the root cause (pygard.names.FAULTS)
    mode: Optional[np.ndarray] = None          # gard_mode_t (pygard.core.MODES); TPDO sets only
    flags: Optional[np.ndarray] = None         # status flags (device_od.STATUS_FLAGS); TPDO sets only
    true_pos_mm: Optional[np.ndarray] = None   # the handle's exact position, (n, 2); emulator only
    true_vel_mm_s: Optional[np.ndarray] = None  # ... and velocity, (n, 2); emulator only
    # rows from a desired velocity to the measured one that answers it: 0 for a
    # TPDO set (the device pairs them), 1 for tick records (the drives answer
    # the next tick); Table 2's velocity error compares them at this distance
    COMMAND_LAG_ROWS: ClassVar[int] = 0

    def __len__(self) -> int:
        return len(self.t_s)

    def as_dict(self) -> dict:
        """The columns this telemetry has (None columns left out)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}

    def save(self, path) -> None:
        """numpy's .npz, one array per column present (``path``: a name or an open binary file)."""
        np.savez_compressed(path, **self.as_dict())

    def tail(self, i: int) -> "Telemetry":
        """The rows from ``i`` on."""
        return type(self)(**{k: v[i:] for k, v in self.as_dict().items()})
