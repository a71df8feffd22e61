"""The GARD hardware in Python, in deterministic virtual time (see docs/emulator.md).

The firmware talks to :class:`Rig` through the pin-level HAL of
docs/hil-contract.md; tests and experiments script the patient and inject
faults.  Every model takes the rig's one :class:`Clock`.
"""

from .clock import Clock
from .rig import Rig, RigConfig

__all__ = ["Clock", "Rig", "RigConfig"]
