"""Fault injection, each fault switchable on (and off) at a given virtual time.

Usage::

    rig.faults.at(2_000_000, CanDrop(cob_ids=[0x181]), until_us=2_500_000)
    rig.faults.at(3_000_000, AdcDisconnected("y"))

Every fault is an object with ``start(rig)`` / ``stop(rig)``; the injector
schedules both on the rig's clock and logs ``(t_us, "start"|"stop", name)``
in ``rig.faults.log``, so a test can relate what the firmware did to when the
fault began.
"""

from __future__ import annotations

import abc
import inspect

from typing import Callable, Iterable, List, Optional, Tuple

from .canbus import FrameRule
from .drive import ERR_OVERCURRENT
from .seeding import UniformBlock

__all__ = [
    "Fault", "FaultInjector", "CanDrop", "CanDelay", "CanCorrupt", "DriverSilent", "DriverFault",
    "AdcStuck", "AdcSaturated", "AdcDisconnected", "AdcDoutLow", "LimitStuck", "TickOverrun", "HostLinkLoss",
    "AxisJam", "KINDS", "cob_filter",
]


def cob_filter(cob_ids: Optional[Iterable[int]] = None,
               match: Optional[Callable[[int], bool]] = None) -> Callable[[int], bool]:
    """A COB-ID predicate from an explicit set, a function, or (neither) every frame."""
    if cob_ids is not None and match is not None:
        raise ValueError("give either cob_ids or match, not both")
    if match is not None:
        return match
    if cob_ids is None:
        return lambda cid: True
    ids = frozenset(int(c) for c in cob_ids)
    for c in ids:
        if not 0 <= c <= 0x7FF:
            raise ValueError(f"COB-ID must be 0..0x7FF, got {c:#x}")
    return ids.__contains__


class Fault(abc.ABC):
    name = "fault"

    @abc.abstractmethod
    def start(self, rig) -> None:
        """Switch the fault on in ``rig``."""

    @abc.abstractmethod
    def stop(self, rig) -> None:
        """Switch it off again."""


class _FrameFault(Fault):
    action = ""

    def __init__(self, cob_ids: Optional[Iterable[int]] = None, match: Optional[Callable[[int], bool]] = None,
                 probability: float = 1.0, delay_us: int = 0):
        self._match = cob_filter(cob_ids, match)
        self.probability = probability
        self.delay_us = delay_us
        self.rule: Optional[FrameRule] = None
        self.name = f"can_{self.action}"

    def start(self, rig) -> None:
        need_rng = self.probability < 1.0 or self.action == "corrupt"
        rng = UniformBlock(rig.rng(f"fault.{self.name}.{rig.faults.started}")) if need_rng else None
        self.rule = FrameRule(self.action, self._match, self.probability, self.delay_us, rng, self.name)
        rig.bus.rules.append(self.rule)

    def stop(self, rig) -> None:
        if self.rule in rig.bus.rules:
            rig.bus.rules.remove(self.rule)

    @property
    def hits(self) -> int:
        return self.rule.hits if self.rule else 0


class CanDrop(_FrameFault):
    """Matching frames never reach the wire (the sender believes they went)."""
    action = "drop"


class CanDelay(_FrameFault):
    """Matching frames enter arbitration ``delay_us`` late."""
    action = "delay"

    def __init__(self, delay_us: int, cob_ids=None, match=None, probability: float = 1.0):
        super().__init__(cob_ids, match, probability, delay_us)


class CanCorrupt(_FrameFault):
    """Matching frames arrive with a payload bit flipped (``mode="payload"``),
    or are destroyed by a CRC error and retransmitted (``mode="crc"``: the
    sender's error counter climbs and a persistent fault drives it bus-off)."""

    def __init__(self, cob_ids=None, match=None, probability: float = 1.0, mode: str = "payload"):
        if mode not in ("payload", "crc"):
            raise ValueError(f"mode must be 'payload' or 'crc', got {mode!r}")
        self.action = "corrupt" if mode == "payload" else "crc"
        super().__init__(cob_ids, match, probability)


class DriverSilent(Fault):
    """Drive ``node_id`` stops transmitting and receiving (transceiver dead, logic alive)."""

    def __init__(self, node_id: int):
        self.node_id = node_id
        self.name = f"driver{node_id}_silent"

    def start(self, rig) -> None:
        port = rig.drives[self.node_id].port
        port.enabled = False
        for q in port.queues:
            q.clear()

    def stop(self, rig) -> None:
        rig.drives[self.node_id].port.enabled = True
        rig.bus.kick()


class DriverFault(Fault):
    """Drive ``node_id`` detects internal error ``code`` (EMCY, fault reaction, FAULT state).

    ``persistent=True`` keeps the cause present until the fault is stopped,
    so a fault reset does not clear it before then.
    """

    def __init__(self, node_id: int, code: int = ERR_OVERCURRENT, persistent: bool = False):
        self.node_id = node_id
        self.code = code
        self.persistent = persistent
        self.name = f"driver{node_id}_fault_{code:04X}"

    def start(self, rig) -> None:
        rig.drives[self.node_id].inject_fault(self.code, self.persistent)

    def stop(self, rig) -> None:
        rig.drives[self.node_id].clear_injected_fault(self.code)


class _AdcFault(Fault):
    kind = ""

    def __init__(self, channel: str):
        if channel not in ("x", "y", "z"):
            raise ValueError(f"ADC channel must be 'x', 'y' or 'z', got {channel!r}")
        self.channel = channel
        self.name = f"adc_{channel}_{self.kind}"

    def start(self, rig) -> None:
        rig.adcs[self.channel].set_fault(self.kind)

    def stop(self, rig) -> None:
        rig.adcs[self.channel].set_fault(None)


class AdcStuck(_AdcFault):
    """Conversions keep coming (DRDY toggles) but the word never changes."""
    kind = "stuck"


class AdcSaturated(_AdcFault):
    """Input beyond full scale: every word is 0x7FFFFF."""
    kind = "saturated"


class AdcDisconnected(_AdcFault):
    """DOUT line open with pull-up: reads 1 forever, DRDY never goes low."""
    kind = "disconnected"


class AdcDoutLow(_AdcFault):
    """DOUT line shorted to ground: reads 0 forever, even after the 25th SCLK."""
    kind = "dout_low"


class LimitStuck(Fault):
    """Home switch of ``axis`` reads actuated (``closed=True``) or released forever."""

    def __init__(self, axis: str, closed: bool):
        if axis not in ("x", "y"):
            raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
        self.axis = axis
        self.closed = closed
        self.name = f"limit_{axis}_stuck_{'closed' if closed else 'open'}"

    def start(self, rig) -> None:
        rig.switches[self.axis].set_fault("stuck_closed" if self.closed else "stuck_open")

    def stop(self, rig) -> None:
        rig.switches[self.axis].set_fault(None)


class TickOverrun(Fault):
    """Each tick while active is called ``delay_us`` late; ticks due while one is
    still pending are lost (counted in ``rig.ticks_missed``), as a timer
    interrupt's single pending flag would lose them."""

    def __init__(self, delay_us: int):
        if delay_us <= 0:
            raise ValueError(f"delay must be > 0 us, got {delay_us}")
        self.delay_us = int(delay_us)
        self.name = f"tick_overrun_{delay_us}us"

    def start(self, rig) -> None:
        rig.set_tick_delay(self.delay_us)

    def stop(self, rig) -> None:
        rig.set_tick_delay(0)


class HostLinkLoss(Fault):
    """The PC's link to the device is cut: nothing passes the python-can bridge (if any), either way."""

    name = "host_link_loss"

    def start(self, rig) -> None:
        rig.set_pc_link(False)

    def stop(self, rig) -> None:
        rig.set_pc_link(True)


class AxisJam(Fault):
    """The carriage of ``axis`` is mechanically blocked: the motor stalls (drive faults 0x7121)."""

    def __init__(self, axis: str):
        if axis not in ("x", "y"):
            raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
        self.axis = axis
        self.name = f"axis_{axis}_jam"

    def start(self, rig) -> None:
        d = rig.drive_for(self.axis)
        d.catch_up()
        rig.axes[self.axis].jammed = True
        d.wake()

    def stop(self, rig) -> None:
        d = rig.drive_for(self.axis)
        d.catch_up()
        rig.axes[self.axis].jammed = False
        d.wake()


# The fault kinds a scenario may name (``[[faults]] kind``), by class name:
# every concrete Fault of this module. The one list both scenario checks use.
KINDS = {n: c for n, c in globals().items()
         if isinstance(c, type) and issubclass(c, Fault) and not n.startswith("_") and not inspect.isabstract(c)}


class FaultInjector:
    def __init__(self, rig):
        self._rig = rig
        self.log: List[Tuple[int, str, str]] = []
        self.active: List[Fault] = []
        self.started = 0          # faults started so far; names their random streams

    def at(self, t_us: int, fault: Fault, until_us: Optional[int] = None) -> Fault:
        """Start ``fault`` at virtual time ``t_us``; stop it at ``until_us`` (None: never)."""
        clock = self._rig.clock
        if until_us is not None and until_us <= t_us:
            raise ValueError(f"until_us ({until_us}) must be after t_us ({t_us})")
        clock.call_at(t_us, self._start, fault)
        if until_us is not None:
            clock.call_at(until_us, self._stop, fault)
        return fault

    def now(self, fault: Fault) -> Fault:
        self._start(fault)
        return fault

    def clear(self, fault: Fault) -> None:
        self._stop(fault)

    def _start(self, fault: Fault) -> None:
        self.started += 1
        fault.start(self._rig)
        self.active.append(fault)
        self.log.append((self._rig.clock.now_us, "start", fault.name))

    def _stop(self, fault: Fault) -> None:
        if fault in self.active:
            fault.stop(self._rig)
            self.active.remove(fault)
            self.log.append((self._rig.clock.now_us, "stop", fault.name))
