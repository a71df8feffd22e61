"""One device front-end: the verbs a GARD device answers, wherever it is.

Two classes implement it: ``pygard.device.GardDevice`` (a controller on a CAN
bus, real or emulated, over CANopen) and ``pygard.sim.hil.EmulatedDevice`` (the
firmware's host port ticked by the emulator, no bus between). Code written
against :class:`Device` — a scenario runner, a test, a game — runs on either;
the names, arguments, return types and errors are the same:

- states and faults by their names from C (``pygard.names.STATES``, ``FAULTS``);
- a refused command raises a ``GardError`` (GardStateError: not in this state;
  GardDeviceError over CANopen: the device's abort code), a wait that runs out
  GardTimeout;
- ``record`` returns the one telemetry schema, ``pygard.device.telemetry.Telemetry``
  (columns the source cannot know are None: the handle's true position on
  hardware).
"""
from __future__ import annotations

from typing import Optional, Protocol, runtime_checkable

from .telemetry import Telemetry


@runtime_checkable
class Device(Protocol):
    """A GARD device as a program drives it (docs/architecture.md)."""

    @property
    def state(self) -> str:
        """The supervisor's state ("boot", ..., "ready", "running", "protective_stop")."""

    @property
    def homed(self) -> bool:
        """Both axes have their position reference."""

    @property
    def arrived(self) -> bool:
        """The last move_to reached its target."""

    @property
    def faults(self) -> list[str]:
        """The latched faults' names ([] when none)."""

    @property
    def first_fault(self) -> str:
        """The root cause's name ("none" when no fault is latched)."""

    def home(self) -> None:
        """Start homing (HOMING or READY)."""

    def halt(self) -> None:
        """A running mode ramps down to READY; a homing run is aborted."""

    def tare(self) -> None:
        """Zero the load cell (no hand on the handle)."""

    def estop(self) -> None:
        """Protective stop from the host."""

    def reset_fault(self) -> None:
        """Clear the latched faults; refused while a cause persists."""

    def load(self, controller) -> None:
        """Take a ``pygard.Controller``'s map, spring field and mode parameters (from READY)."""

    def run(self, mode: str) -> None:
        """Run a mode ("powered", "transparent", "aan_hard", "aan_soft", "guided") from READY."""

    def move_to(self, x_mm: float, y_mm: float, speed_mm_s: float = 50.0,
                wait_s: Optional[float] = 30.0) -> None:
        """Straight move to a point; with wait_s, until arrival (GardTimeout after wait_s)."""

    def wait_state(self, *states: str, timeout_s: float = 30.0) -> str:
        """Wait until the state is one of ``states``; returns it (GardTimeout after timeout_s)."""

    def record(self, seconds: float) -> Telemetry:
        """Record ``seconds`` of the device's time."""

    def close(self) -> None:
        """Let the device go (idempotent)."""
