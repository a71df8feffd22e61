"""A commercial BLDC velocity drive as a CANopen CiA 402 node: the three parts composed.

A :class:`Drive` is

* a CANopen slave (:class:`~gard_emulator.slave.CanopenSlave`, emulator/slave.py):
  NMT, SDO, PDOs, SYNC, heartbeat, EMCY;
* the CiA 402 profile (:class:`~gard_emulator.cia402.StateMachine`,
  emulator/cia402.py): controlword/statusword, modes 9 (cyclic synchronous
  velocity), 3 (profile velocity) and 6 (homing, methods 17/18 on the axis'
  limit switch), quick stop and fault reaction with their ramps;
* the motor on its axis (:class:`~gard_emulator.motor.Motor`,
  emulator/motor.py): the velocity loop (``lag`` on the ideal plant, ``pi``
  on the hardware plant), ripple, friction, the user's force.

This file holds what binds them: the drive's parameters (:class:`DriveConfig`),
its device-profile objects (0x6000 and up, each bound to the part that owns the
value), the loop period that runs demand -> velocity loop -> motion -> stall
monitor, and the inputs from the rig (DRIVE_ENABLE, the user's force, faults).
Velocities are encoder counts/s; defaults equal docs/hil-contract.md.

The loop runs every ``loop_us`` (default 500 us) on a fixed time grid and
advances lazily: whenever something needs the drive's state (a frame
arrives, a pin is read) the pending grid steps run first, so the outcome
never depends on who looked when.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Tuple

from . import contract
from .axis import Axis
from .canbus import CanBus
from .cia402 import (HOMING_METHODS, MODE_CSV, MODE_NONE, QUICK_STOP_OPTIONS, SUPPORTED_MODES, State,
                     StateMachine)
from .clock import Clock
from .limit_switch import LimitSwitch
from .motor import Motor
from .od import ABORT_VALUE_RANGE, INTEGER8, INTEGER16, INTEGER32, UNSIGNED8, UNSIGNED16, UNSIGNED32, SdoAbort
from .slave import (ERR_COMMUNICATION, ERR_HEARTBEAT, ERR_PDO_LENGTH, NMT_STATES,  # noqa: F401  (re-exported)
                    CanopenSlave)

__all__ = ["DriveConfig", "Drive", "NMT_STATES", "ERR_HEARTBEAT", "ERR_COMMUNICATION", "ERR_MOTOR_BLOCKED",
           "ERR_UNDERVOLTAGE", "ERR_OVERCURRENT", "ERR_PDO_LENGTH"]

# EMCY error codes of faults the drive itself detects (CiA 402); the communication ones are the slave's
ERR_OVERCURRENT = 0x2310
ERR_UNDERVOLTAGE = 0x3220
ERR_MOTOR_BLOCKED = 0x7121

ENABLED = State.OPERATION_ENABLED
QUICK_STOP = State.QUICK_STOP_ACTIVE
FAULT_REACTION = State.FAULT_REACTION_ACTIVE

_STANDSTILL = 1.0                 # counts/s: below this with no demand the drive calls it stopped
# the default PDO mappings of docs/hil-contract.md (channel -> 0xIIIISSLL words)
_DEFAULT_RPDOS = {0: [0x60400010, 0x60FF0020]}                     # controlword, target velocity
_DEFAULT_TPDOS = {0: [0x60410010, 0x60640020], 1: [0x606C0020]}    # statusword, position; velocity


@dataclass
class DriveConfig:
    """Drive parameters.  Limits from docs/hardware.md; loop figures are our choice."""

    max_speed_rev_s: float = contract.MAX_SPEED_REV_S
    max_accel_rev_s2: float = contract.MAX_ACCEL_REV_S2
    max_torque_nm: float = contract.MAX_TORQUE_NM
    velocity_tau_us: int = 2000
    loop_us: int = 500
    coast_decel_rev_s2: float = 2000.0
    boot_us: int = 50_000
    stall_timeout_us: int = 300_000        # demand into a blocked axis this long -> fault 0x7121
    input_filter_us: int = 1000            # digital input filter on the limit switch
    homing_travel_factor: float = 1.5      # switch not found within this x axis span -> homing error
    device_name: str = "GARD-EMU BLDC velocity drive"
    # The velocity loop: "lag" (the ideal plant: first-order, velocity_tau_us) or "pi"
    # (the hardware plant: a PI loop on the motor inertia, closed-loop -3 dB at bandwidth_hz).
    velocity_loop: str = "lag"
    bandwidth_hz: float = 50.0
    encoder_velocity: bool = False         # velocity from encoder count differences (else exact)
    velocity_filter_hz: float = 400.0      # first-order filter on that estimate
    ripple_torque_fraction: float = 0.0    # torque ripple amplitude, fraction of the rated torque
    ripple_per_rev: int = 24               # ripple cycles per motor revolution
    ripple_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.loop_us <= 0 or self.velocity_tau_us <= 0:
            raise ValueError("loop_us and velocity_tau_us must be > 0")
        if self.max_speed_rev_s <= 0 or self.max_accel_rev_s2 <= 0 or self.max_torque_nm <= 0:
            raise ValueError("speed, acceleration and torque limits must be > 0")
        if self.velocity_loop not in ("lag", "pi"):
            raise ValueError(f"velocity_loop must be 'lag' or 'pi', got {self.velocity_loop!r}")
        # the PI loop must be well inside the loop rate's Nyquist band to be a PI loop at all
        if not 0 < self.bandwidth_hz <= 0.1e6 / self.loop_us:
            raise ValueError(f"bandwidth_hz must be in (0, {0.1e6 / self.loop_us:g}] Hz at loop_us "
                             f"{self.loop_us}, got {self.bandwidth_hz}")
        if not 0 < self.velocity_filter_hz or not 0 <= self.ripple_torque_fraction < 1 or self.ripple_per_rev < 1:
            raise ValueError("velocity filter must be > 0 Hz, ripple fraction in [0, 1), cycles per rev >= 1")


class Drive:
    """CiA 402 velocity drive on ``bus`` moving ``axis``, homing on ``switch``."""

    def __init__(self, clock: Clock, bus: CanBus, node_id: int, axis: Axis, switch: LimitSwitch,
                 config: Optional[DriveConfig] = None):
        if not 1 <= node_id <= 127:
            raise ValueError(f"node id must be 1..127, got {node_id}")
        self.clock = clock
        self.node_id = node_id
        self.axis = axis
        self.switch = switch
        self.config = c = config or DriveConfig()
        self._L = c.loop_us
        self._t_grid = 0
        self.slave = CanopenSlave(clock, bus, node_id, self, port_name=f"drive{node_id}",
                                  device_name=c.device_name, device_type=0x00020192, product_code=0x0402B1DC,
                                  revision=0x00010000, serial=0x00A10000 + node_id,
                                  hardware_version="emulated-1", software_version="emulator 1.0",
                                  boot_us=c.boot_us, default_rpdos=_DEFAULT_RPDOS, default_tpdos=_DEFAULT_TPDOS)
        self.motor = Motor(axis, switch, c)
        self.sm = StateMachine(self.slave, self.motor, axis, switch, c, self.catch_up)
        # the slave's parts a master talks to, under the names the rig and the tests use
        self.port = self.slave.port
        self.od = self.slave.od
        self.sdo = self.slave.sdo
        self.emcy_sent = self.slave.emcy_sent
        self._build_profile_od()
        self.slave.start()

    # ---------------------------------------------------------------- observed
    @property
    def state(self) -> State:
        return self.sm.state

    @property
    def power(self) -> bool:
        return self.sm.power

    @property
    def nmt(self) -> str:
        return self.slave.nmt

    @property
    def sync_count(self) -> int:
        return self.slave.sync_count

    @property
    def rx_pdo_count(self) -> int:
        return self.slave.rx_pdo_count

    @property
    def load_force_n(self) -> float:
        """The user's force along this axis (N) as the drive last had it."""
        return self.motor.load_force_n

    @property
    def velocity_counts_s(self) -> float:
        """Motor velocity now (counts/s)."""
        self._advance(self.clock.now_us)
        return self.motor.v

    def velocity_reference(self) -> float:
        """What the velocity loop tracks (counts/s): the PI's slewed reference, or the lag's
        clamped target (the identification in gard_emulator.plant reads it)."""
        return self.sm.v_dem if self.motor.pi else self.sm.target_c

    def catch_up(self) -> None:
        """Run the loop up to now, so that attributes read from outside are current."""
        self._advance(self.clock.now_us)

    def wake(self) -> None:
        """An input of the loop changed outside the drive (e.g. the axis jammed): step again."""
        self.sm.quiet = False

    def state_at(self, t_us: int) -> Tuple[float, float]:
        """True axis position (mm) and velocity (mm/s) at ``t_us`` (now or later), between grid steps linearly."""
        self._advance(t_us)
        ax = self.axis
        v = self.motor.v
        p = ax.pos_uc
        if not ax.jammed:
            p += v * (t_us - self._t_grid)          # counts/s x us = micro-counts
            p = min(max(p, ax.stop_min_uc), ax.stop_max_uc)
        return p / ax.uc_per_mm, v / ax.counts_per_mm

    def position_actual(self) -> int:
        p = self.axis.encoder_counts() + self.sm.pos_offset
        return ((p + 0x80000000) & 0xFFFFFFFF) - 0x80000000

    def velocity_actual(self) -> int:
        """0x606C: the loop's velocity, or with encoder_velocity the drive's own estimate."""
        return self.motor.velocity_actual()

    def statusword(self) -> int:
        return self.sm.statusword()

    def od_value(self, index: int, sub: int = 0):
        return self.od.entry(index, sub).value

    def torque_actual(self) -> int:
        """Torque in per mille of the rated torque (0x6076)."""
        return self.motor.torque_actual(self.od_value(0x6076))

    def digital_inputs(self) -> int:
        lvl = self.switch.level(self.clock.now_us)
        if not lvl:
            return 0
        return 0x5 if self.switch.config.at_min else 0x6    # neg/pos limit + home switch

    # ------------------------------------------------- the slave's application
    def on_boot(self) -> None:
        self.sm.booted()

    def on_connection_lost(self) -> None:
        self.sm.connection_lost()

    def on_comm_error(self, code: int) -> None:
        self.sm.raise_fault(code)

    def on_reset_application(self) -> None:
        self.sm.reset_application()

    # ----------------------------------------------------- the profile objects
    def _build_profile_od(self) -> None:
        c = self.config
        od = self.od
        sm = self.sm
        slave = self.slave
        od.var(0x603F, "Error code", UNSIGNED16, "ro", getter=lambda: slave.errors[-1] if slave.errors else 0,
               pdo=True)
        od.var(0x6040, "Controlword", UNSIGNED16, "rw", 0, pdo=True, setter=sm.set_controlword)
        od.var(0x6041, "Statusword", UNSIGNED16, "ro", getter=sm.statusword, pdo=True)
        od.var(0x6007, "Abort connection option code", INTEGER16, "rw", 1, low=0, high=3)
        od.var(0x605A, "Quick stop option code", INTEGER16, "rw", 2, low=0, high=8,
               setter=self._param(0x605A, _check_qs_option))
        od.var(0x6060, "Modes of operation", INTEGER8, "rw", MODE_NONE, pdo=True, setter=self._set_mode)
        od.var(0x6061, "Modes of operation display", INTEGER8, "ro", getter=lambda: sm.mode, pdo=True)
        od.var(0x6064, "Position actual value", INTEGER32, "ro", getter=self.position_actual, pdo=True)
        od.var(0x606B, "Velocity demand value", INTEGER32, "ro", getter=lambda: int(round(sm.v_dem)), pdo=True)
        od.var(0x606C, "Velocity actual value", INTEGER32, "ro", getter=self.velocity_actual, pdo=True)
        od.var(0x606D, "Velocity window", UNSIGNED16, "rw", 400, setter=self._param(0x606D))
        od.var(0x606F, "Velocity threshold", UNSIGNED16, "rw", 200, setter=self._param(0x606F))
        od.var(0x6072, "Max torque", UNSIGNED16, "rw", 1000, setter=self._param(0x6072, self._torque_changed))
        od.var(0x6076, "Motor rated torque", UNSIGNED32, "ro", int(round(c.max_torque_nm * 1000)))
        od.var(0x6077, "Torque actual value", INTEGER16, "ro", getter=self.torque_actual, pdo=True)
        od.var(0x607C, "Home offset", INTEGER32, "rw", 0)
        od.var(0x6080, "Max motor speed", UNSIGNED32, "ro", int(round(c.max_speed_rev_s * 60)))
        a_hw = self.motor.a_hw
        a_def = int(round(c.max_accel_rev_s2 * self.axis.config.counts_per_rev / 2))
        od.var(0x6083, "Profile acceleration", UNSIGNED32, "rw", a_def, low=1, pdo=True,
               setter=self._param(0x6083))
        od.var(0x6084, "Profile deceleration", UNSIGNED32, "rw", a_def, low=1, pdo=True,
               setter=self._param(0x6084))
        od.var(0x6085, "Quick stop deceleration", UNSIGNED32, "rw", int(round(a_hw)), low=1,
               setter=self._param(0x6085))
        od.var(0x6098, "Homing method", INTEGER8, "rw", 17, setter=self._param(0x6098, _check_homing_method))
        r = od.record(0x6099, "Homing speeds", "ARRAY")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 2)
        cpmm = self.axis.counts_per_mm
        r.sub(1, "Speed during search for switch", UNSIGNED32, "rw", int(round(20 * cpmm)), low=1)
        r.sub(2, "Speed during search for zero", UNSIGNED32, "rw", int(round(2 * cpmm)), low=1)
        od.var(0x609A, "Homing acceleration", UNSIGNED32, "rw", int(round(a_hw / 4)), low=1,
               setter=self._param(0x609A))
        od.var(0x60FD, "Digital inputs", UNSIGNED32, "ro", getter=self.digital_inputs, pdo=True)
        od.var(0x60FF, "Target velocity", INTEGER32, "rw", 0, pdo=True, setter=sm.set_target)
        od.var(0x6502, "Supported drive modes", UNSIGNED32, "ro", (1 << 2) | (1 << 5) | (1 << 8))
        for e in od.entries():
            if e.index in sm.p and e.sub == 0:
                sm.p[e.index] = e.value

    def _param(self, index: int, check: Optional[Callable[[int], None]] = None) -> Callable[[int], None]:
        """Setter hook that keeps a hot-path copy of a parameter in the state machine's ``p``."""
        p = self.sm.p
        p[index] = 0

        def setter(v: int) -> None:
            old = p[index]
            p[index] = v
            if check is not None:
                try:
                    check(v)
                except Exception:
                    p[index] = old
                    raise
        return setter

    def _set_mode(self, m: int) -> None:
        if m not in SUPPORTED_MODES:
            raise SdoAbort(ABORT_VALUE_RANGE, f"mode of operation {m} not supported (0, 3, 6, 9)")
        self.sm.set_mode(m)

    def _torque_changed(self, _v: int) -> None:
        self._advance(self.clock.now_us)
        self.motor.update_accel_limit(self.sm.p[0x6072])

    # ------------------------------------------------------------- the rig's inputs
    def inject_fault(self, code: int = ERR_OVERCURRENT, persistent: bool = False) -> None:
        """Fault injection: the drive detects internal error ``code`` now."""
        self._advance(self.clock.now_us)
        pf = self.sm.persistent_faults
        if persistent and code not in pf:
            pf.append(code)
        self.sm.raise_fault(code)

    def clear_injected_fault(self, code: int) -> None:
        pf = self.sm.persistent_faults
        if code in pf:
            pf.remove(code)

    def set_power(self, on: bool) -> None:
        """DRIVE_ENABLE relay: power stage supply present or not."""
        on = bool(on)
        if on == self.sm.power:
            return
        self._advance(self.clock.now_us)
        self.sm.set_power(on, ERR_UNDERVOLTAGE)

    def set_load_force(self, force_n: float) -> None:
        """User force along this axis (N), from the latest load-cell sample; limits acceleration."""
        if force_n != self.motor.load_force_n:
            self._advance(self.clock.now_us)
            self.motor.load_force_n = force_n
            self.motor.update_accel_limit(self.sm.p[0x6072])

    # ------------------------------------------------------------- the loop
    def _advance(self, t_us: int) -> None:
        """Run the internal loop's grid steps up to ``t_us``."""
        L = self._L
        end = t_us - t_us % L
        tg = self._t_grid
        if end <= tg:
            return
        sm = self.sm
        if sm.quiet:
            self._t_grid = end
            return
        step = self._step
        while tg < end:
            tg += L
            step(tg)
            if sm.quiet:
                tg = end
        self._t_grid = tg

    def _step(self, t: int) -> None:
        """One loop period ending at ``t``: demand, velocity loop, motion, stall monitor, switch."""
        sm = self.sm
        mo = self.motor
        st = sm.state
        v = mo.v
        torque_on = sm.power and (st == ENABLED or st == QUICK_STOP or st == FAULT_REACTION)
        limited = False
        if torque_on:
            dem, limited = sm.demand(t)
            if mo.pi:
                if st == ENABLED and sm.mode == MODE_CSV:
                    # a real drive's acceleration limit acts on its reference (800 rev/s^2)
                    dem = sm.ramp(dem, mo.a_hw, mo.a_hw)
                    limited = limited or dem != sm.target_c
                v_new, d_uc, sat = mo.pi_step(v, dem)
            else:
                v_new, d_uc, sat = mo.lag_step(v, dem)
            limited = limited or sat
        else:
            dem = 0.0
            sm.v_dem = 0.0
            v_new, d_uc = mo.coast_step(v)
        if dem == 0.0 and -_STANDSTILL < v_new < _STANDSTILL:
            v_new = 0.0                   # below the standstill window the drive calls it stopped
        if d_uc != 0.0 and self.axis.move(int(round(d_uc))):
            v_new = 0.0
            if torque_on and dem != 0.0:
                sm.blocked_us += self._L
                if sm.blocked_us >= self.config.stall_timeout_us:
                    sm.blocked_us = 0
                    sm.raise_fault(ERR_MOTOR_BLOCKED)
        elif sm.blocked_us:
            sm.blocked_us = 0
        mo.settle(v, v_new, t)
        sm.limited = limited
        if mo.at_rest(torque_on):
            sm.at_standstill(dem)


def _check_qs_option(v: int) -> None:
    if v not in QUICK_STOP_OPTIONS:
        raise SdoAbort(ABORT_VALUE_RANGE, f"quick stop option {v} not supported (0, 1, 2, 5, 6)")


def _check_homing_method(v: int) -> None:
    if v not in HOMING_METHODS:
        raise SdoAbort(ABORT_VALUE_RANGE, f"homing method {v} not supported (17, 18)")
