"""The CiA 402 drive profile: the power state machine, the operation modes and homing.

The transition table is pure functions (:func:`decode_controlword`,
:func:`next_state`), so it can be tested on its own.  :class:`StateMachine`
is the profile as a drive runs it: the controlword and statusword, the modes
9 (cyclic synchronous velocity), 3 (profile velocity) and 6 (homing, methods
17/18 on the axis' limit switch), the velocity demand each mode makes
(profile ramps 0x6083/0x6084, homing ramp 0x609A), quick stop with its option
codes and ramps (0x605A: 1 and 5 on the slow-down ramp 0x6084, 2 and 6 on the
quick-stop ramp 0x6085), the fault reaction (quick-stop ramp) and fault reset,
and 0x6007 when the connection is lost.  It knows the motor only by its
velocity; the drive (emulator/drive.py) composes it with the CANopen slave
(emulator/slave.py) and the motor (emulator/motor.py).
"""

from __future__ import annotations

from enum import IntEnum
from typing import TYPE_CHECKING, Callable, Dict, List, Tuple

from .slave import ERR_COMMUNICATION, ERR_RESET

if TYPE_CHECKING:                     # the drive's parts, for the annotations only
    from .axis import Axis
    from .drive import DriveConfig
    from .limit_switch import LimitSwitch
    from .motor import Motor
    from .slave import CanopenSlave

__all__ = ["State", "Command", "decode_controlword", "next_state", "STATE_BITS", "StateMachine",
           "MODE_PV", "MODE_HOMING", "MODE_CSV", "MODE_NONE", "SUPPORTED_MODES", "QUICK_STOP_OPTIONS",
           "HOMING_METHODS"]


class State(IntEnum):
    NOT_READY = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


class Command(IntEnum):
    NONE = 0
    SHUTDOWN = 1
    SWITCH_ON = 2            # also "disable operation"
    ENABLE_OPERATION = 3     # also "switch on + enable operation"
    DISABLE_VOLTAGE = 4
    QUICK_STOP = 5
    FAULT_RESET = 6


# statusword bits 0-3, 5, 6 for each state (CiA 402 table; bit 5 = quick stop *not* active)
STATE_BITS = {
    State.NOT_READY: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}

MODE_NONE = 0
MODE_PV = 3
MODE_HOMING = 6
MODE_CSV = 9
SUPPORTED_MODES = (MODE_NONE, MODE_PV, MODE_HOMING, MODE_CSV)


def decode_controlword(cw: int, previous: int) -> Command:
    """The device-control command in controlword ``cw`` (fault reset needs a 0->1 edge on bit 7)."""
    if cw & 0x80:
        return Command.FAULT_RESET if not previous & 0x80 else Command.NONE
    if not cw & 0x02:
        return Command.DISABLE_VOLTAGE
    if not cw & 0x04:
        return Command.QUICK_STOP
    low = cw & 0x0F
    if low == 0x06 or low == 0x0E:
        return Command.SHUTDOWN
    if low == 0x07:
        return Command.SWITCH_ON
    if low == 0x0F:
        return Command.ENABLE_OPERATION
    return Command.NONE


def next_state(state: State, cmd: Command, voltage: bool, quick_stop_option: int) -> State:
    """State after ``cmd``; transition numbers of CiA 402 in the comments.

    ``voltage`` is the power stage supply: switching on (3) needs it.
    Quick stop active returns to operation enabled (16) only for quick stop
    option codes 5-8, as the profile says.
    """
    S, C = State, Command
    if state == S.SWITCH_ON_DISABLED:
        if cmd == C.SHUTDOWN:
            return S.READY_TO_SWITCH_ON                                      # 2
    elif state == S.READY_TO_SWITCH_ON:
        if cmd in (C.SWITCH_ON, C.ENABLE_OPERATION) and voltage:
            return S.OPERATION_ENABLED if cmd == C.ENABLE_OPERATION else S.SWITCHED_ON  # 3 (+4)
        if cmd in (C.DISABLE_VOLTAGE, C.QUICK_STOP):
            return S.SWITCH_ON_DISABLED                                      # 7
    elif state == S.SWITCHED_ON:
        if cmd == C.ENABLE_OPERATION:
            return S.OPERATION_ENABLED                                       # 4
        if cmd == C.SHUTDOWN:
            return S.READY_TO_SWITCH_ON                                      # 6
        if cmd in (C.DISABLE_VOLTAGE, C.QUICK_STOP):
            return S.SWITCH_ON_DISABLED                                      # 10
    elif state == S.OPERATION_ENABLED:
        if cmd == C.SWITCH_ON:
            return S.SWITCHED_ON                                             # 5
        if cmd == C.SHUTDOWN:
            return S.READY_TO_SWITCH_ON                                      # 8
        if cmd == C.DISABLE_VOLTAGE:
            return S.SWITCH_ON_DISABLED                                      # 9
        if cmd == C.QUICK_STOP:
            return S.QUICK_STOP_ACTIVE                                       # 11
    elif state == S.QUICK_STOP_ACTIVE:
        if cmd == C.DISABLE_VOLTAGE:
            return S.SWITCH_ON_DISABLED                                      # 12
        if cmd == C.ENABLE_OPERATION and 5 <= quick_stop_option <= 8:
            return S.OPERATION_ENABLED                                       # 16
    elif state == S.FAULT:
        if cmd == C.FAULT_RESET:
            return S.SWITCH_ON_DISABLED                                      # 15
    return state


QUICK_STOP_OPTIONS = (0, 1, 2, 5, 6)   # 0x605A codes the drive supports
HOMING_METHODS = (17, 18)              # 0x6098: on the negative / positive limit switch
_HOMING_STOPPED = ("idle", "done", "error", "halted")


class StateMachine:
    """The CiA 402 profile of one drive: device control, operation modes, homing, faults.

    ``p`` holds the hot-path copies of the profile parameters (0x605A, 0x606D, 0x606F, 0x6072,
    0x6083-0x6085, 0x6098, 0x609A), kept by the drive's object dictionary setters.  ``quiet``
    says the drive's loop can skip its steps until an input changes; every change of state
    here clears it.  ``catch_up`` runs the drive's loop up to now before a command changes
    anything (commands act at the instant they arrive).
    """

    def __init__(self, slave: "CanopenSlave", motor: "Motor", axis: "Axis", switch: "LimitSwitch",
                 config: "DriveConfig", catch_up: Callable[[], None]):
        self.slave = slave
        self.motor = motor
        self.axis = axis
        self.switch = switch
        self.config = config
        self.catch_up = catch_up
        self.vmax = config.max_speed_rev_s * axis.config.counts_per_rev   # target clamp, counts/s
        self.p: Dict[int, int] = {}
        self.state = State.NOT_READY
        self.power = False          # the power stage supply (DRIVE_ENABLE)
        self.mode = MODE_NONE
        self.cw = 0
        self._cw_key = None
        self.target = 0             # 0x60FF as written
        self.target_c = 0.0         # ... clamped to the maximum speed
        self.v_dem = 0.0            # ramped demand (PV, homing, quick stop)
        self.limited = False        # statusword bit 11 (internal limit active)
        self.quiet = True           # stepping changes nothing until an input changes
        self.blocked_us = 0         # how long the demand has pushed into a blocked axis
        self.pos_offset = 0         # 0x6064 = encoder + this (set at the home edge)
        self.persistent_faults: List[int] = []
        self.homing = "idle"        # idle, seek, backoff, stopping, done, error, halted
        self._hm_origin = 0
        self._di_raw = 0
        self._di = 0
        self._di_count = 0

    # ------------------------------------------------------------ statusword
    def statusword(self) -> int:
        st = self.state
        sw = STATE_BITS[st] | 0x0200
        if self.power:
            sw |= 0x0010
        if self.limited:
            sw |= 0x0800
        if st == State.OPERATION_ENABLED:
            m = self.mode
            v = self.motor.v
            if m == MODE_HOMING:
                h = self.homing
                if h == "done":
                    sw |= 0x1400
                elif h == "error":
                    sw |= 0x2000 | (0x0400 if v == 0.0 else 0)
                elif h in ("halted", "idle"):          # interrupted or not started
                    sw |= 0x0400 if v == 0.0 else 0
            else:
                # target reached against the target itself: a target beyond
                # the maximum speed is not reached at the clamp (bit 11 says why)
                tgt = 0 if (self.cw & 0x100 and m == MODE_PV) else self.target
                if abs(v - tgt) <= self.p[0x606D]:
                    sw |= 0x0400
                if m == MODE_PV and abs(v) <= self.p[0x606F]:
                    sw |= 0x1000
                elif m == MODE_CSV:
                    sw |= 0x1000
        return sw

    def _statusword_changed(self) -> None:
        self.slave.object_changed(0x6041)

    # ---------------------------------------------------------- device control
    def set_controlword(self, cw: int) -> None:
        key = (cw, self.state, self.power, self.mode)
        if key == self._cw_key:
            return                           # same command in the same situation: nothing to do
        self.catch_up()
        prev = self.cw
        self.cw = cw
        cmd = decode_controlword(cw, prev)
        old = self.state
        S = State
        if cmd == Command.FAULT_RESET:
            if old == S.FAULT:
                self._fault_reset()
        elif old not in (S.FAULT, S.FAULT_REACTION_ACTIVE, S.NOT_READY):
            new = next_state(old, cmd, self.power, self.p[0x605A])
            if new == S.QUICK_STOP_ACTIVE and old == S.OPERATION_ENABLED:
                self.enter_quick_stop()
            elif new != old:
                if new == S.OPERATION_ENABLED:
                    self._enter_enabled()
                else:
                    self.to_state_off(new)
            if self.state == S.OPERATION_ENABLED and self.mode == MODE_HOMING:
                if cw & 0x10 and not prev & 0x10:
                    self._homing_start()
                elif cw & 0x100 and self.homing in ("seek", "backoff"):
                    self.homing = "halted"
        self.quiet = False
        self._cw_key = (cw, self.state, self.power, self.mode)

    def _enter_enabled(self) -> None:
        self.state = State.OPERATION_ENABLED
        self.v_dem = self.motor.v
        self.motor.reset_integrator()
        self.blocked_us = 0
        if self.mode == MODE_HOMING:
            self.homing = "idle"
        self.quiet = False
        self._statusword_changed()

    def _abort_homing(self) -> None:
        if self.homing in ("seek", "backoff", "stopping", "halted"):
            self.homing = "idle"

    def to_state_off(self, new: State) -> None:
        """Enter ``new``, a state with no motion of its own (the power stage is off or the drive is idle)."""
        if new != State.OPERATION_ENABLED:
            self._abort_homing()
        self.state = new
        self.quiet = False
        self._statusword_changed()

    def enter_quick_stop(self) -> None:
        opt = self.p[0x605A]
        if opt == 0:
            self.to_state_off(State.SWITCH_ON_DISABLED)
            return
        self._abort_homing()
        self.state = State.QUICK_STOP_ACTIVE
        self.v_dem = self.motor.v
        self.quiet = False
        self._statusword_changed()

    def raise_fault(self, code: int) -> None:
        """Latch ``code``, send EMCY, run the fault reaction (quick-stop ramp) if the motor is powered."""
        slave = self.slave
        if code not in slave.errors:
            slave.errors.append(code)
        slave.emcy(code)
        if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            return
        self._abort_homing()
        if self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE) and self.power:
            self.state = State.FAULT_REACTION_ACTIVE
            self.v_dem = self.motor.v
        else:
            self.state = State.FAULT
        self.quiet = False
        self._statusword_changed()

    def _fault_reset(self) -> None:
        slave = self.slave
        slave.errors[:] = [c for c in slave.errors if c in self.persistent_faults]
        if slave.errors:
            slave.emcy(slave.errors[-1])
            return
        self.state = State.SWITCH_ON_DISABLED
        slave.emcy(ERR_RESET)
        self.quiet = False
        self._statusword_changed()

    def set_power(self, on: bool, fault_code: int) -> None:
        """The power stage supply appears or goes; lost while it drives: fault ``fault_code``."""
        self.power = on
        self.quiet = False
        if not on and self.state in (State.SWITCHED_ON, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                                     State.FAULT_REACTION_ACTIVE):
            self.raise_fault(fault_code)
            if self.state == State.FAULT_REACTION_ACTIVE:
                self.state = State.FAULT
        self._statusword_changed()

    def connection_lost(self) -> None:
        """CiA 402 0x6007 when NMT leaves OPERATIONAL with the drive enabled."""
        if self.state != State.OPERATION_ENABLED:
            return
        opt = self.slave.od.entry(0x6007, 0).value
        if opt == 1:
            self.raise_fault(ERR_COMMUNICATION)
        elif opt == 2:
            self.to_state_off(State.SWITCH_ON_DISABLED)
        elif opt == 3:
            self.enter_quick_stop()

    def booted(self) -> None:
        """Self-test done (transition 1)."""
        if self.state == State.NOT_READY:
            self.state = State.SWITCH_ON_DISABLED

    def reset_application(self) -> None:
        """NMT reset node: back to NOT READY with no mode; injected persistent faults are gone
        (the slave clears the active errors)."""
        self.to_state_off(State.NOT_READY)
        self.mode = MODE_NONE
        self.persistent_faults.clear()

    # -------------------------------------------------------------- set-points
    def set_target(self, v: int) -> None:
        if v == self.target:
            return
        self.catch_up()
        self.target = v
        vmax = self.vmax
        self.target_c = vmax if v > vmax else (-vmax if v < -vmax else float(v))
        self.quiet = False

    def set_mode(self, m: int) -> None:
        """0x6060 (the caller has checked ``m`` is supported)."""
        self.catch_up()
        if m != self.mode:
            self.mode = m
            self.v_dem = self.motor.v
            self.homing = "idle"
        self.quiet = False

    # ------------------------------------------------------------ the demand
    def demand(self, t: int) -> Tuple[float, bool]:
        """(velocity demand in counts/s, internal limit active) for the loop period ending at
        ``t``, with the power stage driving (operation enabled, quick stop, fault reaction)."""
        st = self.state
        p = self.p
        limited = False
        if st == State.OPERATION_ENABLED:
            m = self.mode
            if m == MODE_CSV:
                dem = self.target_c
                limited = dem != self.target
            elif m == MODE_PV:
                tgt = 0.0 if self.cw & 0x100 else self.target_c
                limited = tgt != self.target and not self.cw & 0x100
                dem = self.ramp(tgt, p[0x6083], p[0x6084])
            elif m == MODE_HOMING:
                if self.homing != "idle":
                    self._filter_input(t)
                h = self._homing_demand()
                if self.homing in ("halted", "error"):
                    h = 0.0
                a = p[0x609A]
                dem = self.ramp(h, a, a)
            else:
                a_hw = self.motor.a_hw
                dem = self.ramp(0.0, a_hw, a_hw)
        else:
            # CiA 402 0x605A: options 1 and 5 stop on the slow-down ramp
            # (0x6084), 2 and 6 and the fault reaction on the quick-stop ramp
            qs = p[0x6084] if st == State.QUICK_STOP_ACTIVE and p[0x605A] in (1, 5) else p[0x6085]
            dem = self.ramp(0.0, qs, qs)
        return dem, limited

    def ramp(self, target: float, acc: float, dec: float) -> float:
        """Move the demand toward ``target`` by one loop period at ``acc`` speeding up, ``dec``
        slowing down (counts/s^2)."""
        vd = self.v_dem
        if vd == target:
            return vd
        speeding_up = (vd >= 0.0 and target > vd) or (vd <= 0.0 and target < vd)
        step = (acc if speeding_up else dec) * self.motor.dt_s
        if target > vd:
            vd = target if vd + step >= target else vd + step
        else:
            vd = target if vd - step <= target else vd - step
        self.v_dem = vd
        return vd

    def at_standstill(self, dem: float) -> None:
        """The motor stands still after a loop period that demanded ``dem``: a quick stop or the
        fault reaction completes (transitions 12 / 14), or the loop may go quiet."""
        st = self.state
        if st == State.QUICK_STOP_ACTIVE or st == State.FAULT_REACTION_ACTIVE:
            if self.v_dem == 0.0:
                if st == State.FAULT_REACTION_ACTIVE:
                    self.to_state_off(State.FAULT)
                elif self.p[0x605A] in (1, 2):
                    self.to_state_off(State.SWITCH_ON_DISABLED)
                else:
                    self.quiet = True
        elif dem == 0.0 and not self.blocked_us and self.homing in _HOMING_STOPPED:
            self.quiet = True

    # ---------------------------------------------------------------- homing
    def _homing_start(self) -> None:
        self._di = self._di_raw = self.switch.level(self.slave.clock.now_us)
        self._di_count = 0
        self.homing = "backoff" if self._di else "seek"
        self._hm_origin = self.axis.pos_uc

    def _homing_demand(self) -> float:
        h = self.homing
        method = self.p[0x6098]
        toward = -1.0 if method == 17 else 1.0
        ax = self.axis
        od = self.slave.od
        if h == "seek":
            if self._di:
                self.homing = "backoff"
                return self._homing_demand()
            span = ax.stop_max_uc - ax.stop_min_uc
            if (abs(ax.pos_uc - self._hm_origin) > self.config.homing_travel_factor * span
                    or ax.at_stop or ax.jammed and self.blocked_us > 0):
                self.homing = "error"
                return 0.0
            return toward * od.entry(0x6099, 1).value
        if h == "backoff":
            if not self._di:
                # home edge: position actual becomes the home offset here
                self.pos_offset = od.entry(0x607C, 0).value - ax.encoder_counts()
                self.homing = "stopping"
                return 0.0
            if ax.at_stop or ax.jammed and self.blocked_us > 0:
                self.homing = "error"
                return 0.0
            return -toward * od.entry(0x6099, 2).value
        if h == "stopping":
            if self.motor.v == 0.0:
                self.homing = "done"
                self._statusword_changed()
            return 0.0
        return 0.0

    def _filter_input(self, t: int) -> None:
        """The drive's digital input filter on the home switch (``input_filter_us``)."""
        L = self.config.loop_us
        raw = self.switch.level(t)
        if raw == self._di_raw:
            if raw != self._di:
                self._di_count += L
                if self._di_count >= self.config.input_filter_us:
                    self._di = raw
        else:
            self._di_raw = raw
            self._di_count = L if raw != self._di else 0
            if raw != self._di and self._di_count >= self.config.input_filter_us:
                self._di = raw
