"""A commercial BLDC velocity drive as a CANopen CiA 402 node.

What a master sees on the bus: NMT (boot-up, start/stop/pre-op/reset),
an SDO server over the object dictionary below, four RPDOs and four TPDOs
(COB-IDs, transmission types and mappings all configurable, defaults equal
to docs/hil-contract.md), SYNC consumer, heartbeat producer (0x1017) and
consumer (0x1016), EMCY producer, and the CiA 402 state machine with modes
9 (cyclic synchronous velocity), 3 (profile velocity) and 6 (homing,
methods 17/18 on the axis' limit switch).  Velocities are encoder counts/s.

The motor model.  The drive runs its own loop every ``loop_us`` (default
250 us) on a fixed time grid:

* a demand stage: CSV takes the target as is; PV ramps it with 0x6083 /
  0x6084; homing ramps with 0x609A, quick stop with 0x6084 (options 1,
  5) or 0x6085 (2, 6; the fault reaction too);
* the closed velocity loop as a first-order lag of time constant
  ``velocity_tau_us`` (default 2 ms, ~80 Hz bandwidth) whose rate of
  change is clamped to the acceleration limit: min(800 rev/s^2, what the
  0.22 N.m torque limit leaves after friction and the user's force);
  the demand is clamped to +-80 rev/s;
* with the power stage off (not in operation enabled, or DRIVE_ENABLE
  open) the motor coasts to rest at ``coast_decel_rev_s2``.

That lag is the ``ideal`` plant.  ``velocity_loop="pi"`` (the ``hardware``
plant, gard_emulator.plant) replaces it with what a commercial drive does: a PI
velocity loop on the motor's inertia, gains designed for ``bandwidth_hz``,
its torque clamped at the torque limit (conditional-integration anti-windup),
the demand slewed at the acceleration limit, and the disturbance torques it
has to reject: Coulomb and viscous friction and the self-locking screw's drag
under the user's force.  Independently of the loop, ``encoder_velocity``
derives the velocity from encoder count differences through the drive's
velocity filter (the loop's feedback in "pi", and 0x606C in both), and
``ripple_torque_fraction`` adds the BLDC's torque ripple (cogging and
commutation, ``ripple_per_rev`` cycles per revolution).

The loop advances lazily: whenever something needs the drive's state
(a frame arrives, a pin is read) the pending grid steps run first, so the
outcome never depends on who looked when.
"""

from __future__ import annotations

import struct
import math
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

from . import contract
from .axis import UC_PER_COUNT, Axis
from .canbus import CanBus
from .cia402 import (MODE_CSV, MODE_HOMING, MODE_NONE, MODE_PV, STATE_BITS, SUPPORTED_MODES,
                     Command, State, decode_controlword, next_state)
from .clock import Clock
from .limit_switch import LimitSwitch
from .od import (ABORT_NOT_MAPPABLE, ABORT_PDO_LENGTH, ABORT_UNSUPPORTED_ACCESS,
                 ABORT_VALUE_RANGE, INTEGER8, INTEGER16, INTEGER32, UNSIGNED8, UNSIGNED16,
                 UNSIGNED32, VISIBLE_STRING, Entry, ObjectDictionary, SdoAbort)
from .sdo import SdoServer

__all__ = ["DriveConfig", "Drive", "NMT_STATES", "ERR_HEARTBEAT", "ERR_COMMUNICATION", "ERR_MOTOR_BLOCKED",
           "ERR_UNDERVOLTAGE", "ERR_OVERCURRENT", "ERR_PDO_LENGTH"]

NMT_INIT, NMT_PREOP, NMT_OP, NMT_STOPPED = "INITIALISING", "PRE-OPERATIONAL", "OPERATIONAL", "STOPPED"
NMT_STATES = (NMT_INIT, NMT_PREOP, NMT_OP, NMT_STOPPED)
_HB_BYTE = {NMT_INIT: 0x00, NMT_PREOP: 0x7F, NMT_OP: 0x05, NMT_STOPPED: 0x04}
_HB_QUEUE = 1          # the port's transmit queue for heartbeats (see Drive.__init__)

# EMCY error codes (CiA 301 / 402)
ERR_RESET = 0x0000
ERR_OVERCURRENT = 0x2310
ERR_UNDERVOLTAGE = 0x3220
ERR_MOTOR_BLOCKED = 0x7121
ERR_COMMUNICATION = 0x8100
ERR_HEARTBEAT = 0x8130
ERR_PDO_LENGTH = 0x8210

NOT_READY = State.NOT_READY
SWITCH_ON_DISABLED = State.SWITCH_ON_DISABLED
READY = State.READY_TO_SWITCH_ON
SWITCHED_ON = State.SWITCHED_ON
ENABLED = State.OPERATION_ENABLED
QUICK_STOP = State.QUICK_STOP_ACTIVE
FAULT_REACTION = State.FAULT_REACTION_ACTIVE
FAULT = State.FAULT

_EMCY = struct.Struct("<HB5s")
_STANDSTILL = 1.0                 # counts/s
_PDO_INVALID = 0x80000000
_RTR_NOT_ALLOWED = 0x40000000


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


class _Pdo:
    """One PDO channel: communication and mapping parameters, compiled for the fast path."""

    __slots__ = ("n", "tx", "cob", "ttype", "inhibit", "event_ms", "sync_start", "maps", "count",
                 "struct", "entries", "pending", "sync_count", "last", "timer", "nbytes", "sample",
                 "apply")

    def __init__(self, n: int, tx: bool, cob: int, ttype: int, maps: List[int]):
        self.n, self.tx, self.cob, self.ttype = n, tx, cob, ttype
        self.inhibit = 0
        self.event_ms = 0
        self.sync_start = 0
        self.maps = (maps + [0] * 8)[:8]
        self.count = len(maps)
        self.struct: Optional[struct.Struct] = None
        self.entries: List[Entry] = []
        self.pending: Optional[bytes] = None
        self.sync_count = 0
        self.last: Optional[bytes] = None
        self.timer = None
        self.nbytes = 0
        self.sample: Callable[[], bytes] = bytes
        self.apply: Callable[[bytes], None] = lambda data: None

    @property
    def valid(self) -> bool:
        return not self.cob & _PDO_INVALID

    @property
    def cob_id(self) -> int:
        return self.cob & 0x7FF


_FMT = {INTEGER8: "b", INTEGER16: "h", INTEGER32: "i", UNSIGNED8: "B", UNSIGNED16: "H", UNSIGNED32: "I"}


def _pdo_codec(st: struct.Struct, entries: List[Entry]) -> Tuple[Callable[[], bytes], Callable[[bytes], None]]:
    """Closures packing a TPDO from its entries and applying an RPDO to them (the per-SYNC fast path)."""
    getters = [e.getter if e.getter is not None else (lambda e=e: e.value) for e in entries]
    pack = st.pack
    if len(getters) == 1:
        g0 = getters[0]

        def sample() -> bytes:
            return pack(g0())
    elif len(getters) == 2:
        g0, g1 = getters

        def sample() -> bytes:
            return pack(g0(), g1())
    else:
        def sample() -> bytes:
            return pack(*[g() for g in getters])

    unpack = st.unpack_from
    pairs = list(zip(entries, [e.setter for e in entries]))

    def apply(data: bytes) -> None:
        for (e, setter), v in zip(pairs, unpack(data)):
            if setter is not None:
                try:
                    setter(v)
                except SdoAbort:
                    continue             # e.g. an unsupported mode: ignored, as over SDO
            e.value = v
    return sample, apply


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
        # Two transmit queues, their heads competing by identifier (a CAN controller with
        # mailbox priority, as drives have): the heartbeat (0x700 + n, the highest ids on the
        # bus) waiting out a flood of higher-priority frames must not hold back the TPDOs.
        self.port = bus.port(f"drive{node_id}", more_depths=(4,))

        cpr = axis.config.counts_per_rev
        self.vmax = c.max_speed_rev_s * cpr
        self._a_hw = c.max_accel_rev_s2 * cpr
        self._a_lim = self._a_hw
        self._coast = c.coast_decel_rev_s2 * cpr
        self._decay = math.exp(-c.loop_us / c.velocity_tau_us)
        self._alpha = 1.0 - self._decay
        self._tau_gain = c.velocity_tau_us * self._alpha      # integral of the decaying error, in us
        self._coast_step = self._coast * c.loop_us * 1e-6
        self._L = c.loop_us
        self._dts = c.loop_us * 1e-6
        self._load_force_n = 0.0
        self._tmax = c.max_torque_nm
        # the motor in SI units (the PI loop, the torque disturbances)
        ac = axis.config
        self._rad_per_count = 2.0 * math.pi / cpr
        self._j = ac.inertia_kgm2
        self._pi = c.velocity_loop == "pi"
        # PI on J*s: crossover wc, zero at wc/4 -> closed loop wc (s + wc/4) / (s + wc/2)^2,
        # whose -3 dB point is 1.2406 wc (|T|^2 = 1/2: u^4 - 1.5 u^2 - 1/16 = 0, u = w / wc)
        wc = 2.0 * math.pi * c.bandwidth_hz / 1.2406
        self._kp = self._j * wc                     # N.m per rad/s
        self._ki = self._kp * wc / 4.0              # N.m per rad
        self._integ = 0.0
        self._torque = 0.0
        self._stuck = True          # PI: friction holds the rotor (the loop may go quiet)
        self._enc = c.encoder_velocity
        self._alpha_f = 1.0 - math.exp(-2.0 * math.pi * c.velocity_filter_hz * self._dts)
        self._v_meas = 0.0
        self._n_prev = axis.pos_uc // UC_PER_COUNT
        self._ripple = c.ripple_torque_fraction * c.max_torque_nm
        self._ripple_n = float(c.ripple_per_rev)
        self._rad_per_uc = self._rad_per_count / UC_PER_COUNT
        lead_m = ac.lead_mm_per_rev * 1e-3
        # the self-locking screw (efficiency eta < 1/2) against the user's force F: driving
        # against F takes |F| lead / (2 pi eta); moving with F still takes |F| lead (1/eta - 2) / (2 pi)
        self._drag_against = lead_m / (2.0 * math.pi * ac.screw_efficiency)
        self._drag_with = max(0.0, lead_m * (1.0 / ac.screw_efficiency - 2.0) / (2.0 * math.pi))
        self._friction = ac.friction_nm
        self._viscous = ac.viscous_nm_per_rad_s
        self._play = ac.backlash_mm > 0.0
        self._switch_ideal = ac.transmission_ideal
        # beyond this the carriage and the motor side are both far past the switch's release
        # point (their difference is < 0.2 mm for any lead-error class up to C10 and 1 kN)
        self._switch_far_uc = int(5.0 * axis.uc_per_mm)

        # live state
        self.nmt = NMT_INIT
        self.state = State.NOT_READY
        self.power = False
        self._v = 0.0
        self._v_dem = 0.0           # ramped demand (PV, homing, quick stop)
        self._last_dv = 0.0
        self._t_grid = 0
        self._quiet = True          # stepping changes nothing until an input changes
        self._limited = False
        self._blocked_us = 0
        self._cw = 0
        self._target = 0
        self._target_c = 0.0
        self._cw_key = None
        self._sync_tpdos: List[_Pdo] = []
        self._sync_rpdos: List[_Pdo] = []
        self._mode = MODE_NONE
        self._pos_offset = 0
        self._errors: List[int] = []
        self._err_history: List[int] = []
        self._persistent_faults: List[int] = []
        self._homing = "idle"       # idle, seek, backoff, stopping, done, error, halted
        self._hm_origin = 0
        self._di_raw = 0
        self._di = 0
        self._di_count = 0
        self._hb_timer = None
        self._hb_seen: Dict[int, int] = {}
        self._hb_check = None
        self.emcy_sent: List[Tuple[int, int]] = []    # (time, code)
        self.sync_count = 0
        self.rx_pdo_count = 0

        self._p: Dict[int, int] = {}
        self.od = self._build_od()
        self.sdo = SdoServer(self.od, self._sdo_send)
        self._rpdos = [self._default_pdo(i, False) for i in range(4)]
        self._tpdos = [self._default_pdo(i, True) for i in range(4)]
        for p in self._rpdos + self._tpdos:
            self._compile(p)
        self._add_pdo_od()
        self._sync_cob = contract.COB_SYNC
        self._wire()
        clock.call_at(c.boot_us, self._boot)

    # ---------------------------------------------------------------- helpers
    @property
    def velocity_counts_s(self) -> float:
        """Motor velocity now (counts/s)."""
        self._advance(self.clock._now)
        return self._v

    def catch_up(self) -> None:
        """Run the loop up to now, so that attributes read from outside are current."""
        self._advance(self.clock._now)

    def state_at(self, t_us: int) -> Tuple[float, float]:
        """True axis position (mm) and velocity (mm/s) at ``t_us`` (now or later), between grid steps linearly."""
        self._advance(t_us)
        ax = self.axis
        p = ax.pos_uc
        if not ax.jammed:
            p += self._v * (t_us - self._t_grid)          # counts/s x us = micro-counts
            p = min(max(p, ax.stop_min_uc), ax.stop_max_uc)
        return p / ax.uc_per_mm, self._v / ax.counts_per_mm

    def position_actual(self) -> int:
        p = self.axis.encoder_counts() + self._pos_offset
        return ((p + 0x80000000) & 0xFFFFFFFF) - 0x80000000

    def velocity_actual(self) -> int:
        """0x606C: the loop's velocity, or with encoder_velocity the drive's own estimate."""
        return int(round(self._v_meas if self._enc else self._v))

    def statusword(self) -> int:
        st = self.state
        sw = STATE_BITS[st] | 0x0200
        if self.power:
            sw |= 0x0010
        if self._limited:
            sw |= 0x0800
        if st == ENABLED:
            m = self._mode
            if m == MODE_HOMING:
                h = self._homing
                if h == "done":
                    sw |= 0x1400
                elif h == "error":
                    sw |= 0x2000 | (0x0400 if self._v == 0.0 else 0)
                elif h in ("halted", "idle"):          # interrupted or not started
                    sw |= 0x0400 if self._v == 0.0 else 0
            else:
                # target reached against the target itself: a target beyond
                # the maximum speed is not reached at the clamp (bit 11 says why)
                tgt = 0 if (self._cw & 0x100 and m == MODE_PV) else self._target
                if abs(self._v - tgt) <= self._p[0x606D]:
                    sw |= 0x0400
                if m == MODE_PV and abs(self._v) <= self._p[0x606F]:
                    sw |= 0x1000
                elif m == MODE_CSV:
                    sw |= 0x1000
        return sw

    def od_value(self, index: int, sub: int = 0):
        return self.od.entry(index, sub).value

    def torque_actual(self) -> int:
        """Torque in per mille of the rated torque (0x6076)."""
        ax = self.axis
        if self._pi:
            rated = self.od_value(0x6076) / 1000.0
            return max(-32768, min(32767, int(round(1000.0 * self._torque / rated))))
        alpha = self._last_dv / self._dts / ax.config.counts_per_rev * 6.283185307179586
        t = ax.config.inertia_kgm2 * alpha
        if self._v:
            t += ax.config.friction_nm if self._v > 0 else -ax.config.friction_nm
        rated = self.od_value(0x6076) / 1000.0
        return max(-32768, min(32767, int(round(1000.0 * t / rated))))

    def digital_inputs(self) -> int:
        lvl = self.switch.level(self.clock.now_us)
        if not lvl:
            return 0
        return 0x5 if self.switch.config.at_min else 0x6    # neg/pos limit + home switch

    # ----------------------------------------------------------------- the OD
    def _build_od(self) -> ObjectDictionary:
        c = self.config
        nid = self.node_id
        od = ObjectDictionary(c.device_name)
        od.var(0x1000, "Device type", UNSIGNED32, "ro", 0x00020192)
        od.var(0x1001, "Error register", UNSIGNED8, "ro", getter=self._error_register, pdo=True)
        r = od.record(0x1003, "Pre-defined error field", "ARRAY")
        r.sub(0, "Number of errors", UNSIGNED8, "rw", getter=lambda: len(self._err_history),
              setter=self._clear_history)
        for i in range(1, 9):
            r.sub(i, f"Standard error field {i}", UNSIGNED32, "ro",
                  getter=(lambda i=i: self._err_history[i - 1] if i <= len(self._err_history) else 0))
        od.var(0x1005, "COB-ID SYNC", UNSIGNED32, "rw", contract.COB_SYNC, setter=self._set_sync_cob)
        od.var(0x1008, "Manufacturer device name", VISIBLE_STRING, "const", c.device_name)
        od.var(0x1009, "Manufacturer hardware version", VISIBLE_STRING, "const", "emulated-1")
        od.var(0x100A, "Manufacturer software version", VISIBLE_STRING, "const", "emulator 1.0")
        od.var(0x1014, "COB-ID EMCY", UNSIGNED32, "rw", contract.COB_EMCY + nid)
        r = od.record(0x1016, "Consumer heartbeat time", "ARRAY")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 4)
        for i in range(1, 5):
            r.sub(i, f"Consumer heartbeat time {i}", UNSIGNED32, "rw", 0, setter=self._hb_consumer_changed)
        od.var(0x1017, "Producer heartbeat time", UNSIGNED16, "rw", 0, setter=self._set_hb_producer)
        r = od.record(0x1018, "Identity object")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 4)
        r.sub(1, "Vendor-ID", UNSIGNED32, "ro", 0x00000000)
        r.sub(2, "Product code", UNSIGNED32, "ro", 0x0402B1DC)
        r.sub(3, "Revision number", UNSIGNED32, "ro", 0x00010000)
        r.sub(4, "Serial number", UNSIGNED32, "ro", 0x00A10000 + nid)
        r = od.record(0x1029, "Error behaviour", "ARRAY")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 1)
        r.sub(1, "Communication error", UNSIGNED8, "rw", 0, high=2)

        od.var(0x603F, "Error code", UNSIGNED16, "ro", getter=lambda: self._errors[-1] if self._errors else 0,
               pdo=True)
        od.var(0x6040, "Controlword", UNSIGNED16, "rw", 0, pdo=True, setter=self._set_controlword)
        od.var(0x6041, "Statusword", UNSIGNED16, "ro", getter=self.statusword, pdo=True)
        od.var(0x6007, "Abort connection option code", INTEGER16, "rw", 1, low=0, high=3)
        od.var(0x605A, "Quick stop option code", INTEGER16, "rw", 2, low=0, high=8,
               setter=self._param(0x605A, self._check_qs_option))
        od.var(0x6060, "Modes of operation", INTEGER8, "rw", MODE_NONE, pdo=True, setter=self._set_mode)
        od.var(0x6061, "Modes of operation display", INTEGER8, "ro", getter=lambda: self._mode, pdo=True)
        od.var(0x6064, "Position actual value", INTEGER32, "ro", getter=self.position_actual, pdo=True)
        od.var(0x606B, "Velocity demand value", INTEGER32, "ro", getter=lambda: int(round(self._v_dem)), pdo=True)
        od.var(0x606C, "Velocity actual value", INTEGER32, "ro", getter=self.velocity_actual, pdo=True)
        od.var(0x606D, "Velocity window", UNSIGNED16, "rw", 400, setter=self._param(0x606D))
        od.var(0x606F, "Velocity threshold", UNSIGNED16, "rw", 200, setter=self._param(0x606F))
        od.var(0x6072, "Max torque", UNSIGNED16, "rw", 1000, setter=self._param(0x6072, self._torque_changed))
        od.var(0x6076, "Motor rated torque", UNSIGNED32, "ro", int(round(c.max_torque_nm * 1000)))
        od.var(0x6077, "Torque actual value", INTEGER16, "ro", getter=self.torque_actual, pdo=True)
        od.var(0x607C, "Home offset", INTEGER32, "rw", 0)
        od.var(0x6080, "Max motor speed", UNSIGNED32, "ro", int(round(c.max_speed_rev_s * 60)))
        a_def = int(round(c.max_accel_rev_s2 * self.axis.config.counts_per_rev / 2))
        od.var(0x6083, "Profile acceleration", UNSIGNED32, "rw", a_def, low=1, pdo=True,
               setter=self._param(0x6083))
        od.var(0x6084, "Profile deceleration", UNSIGNED32, "rw", a_def, low=1, pdo=True,
               setter=self._param(0x6084))
        od.var(0x6085, "Quick stop deceleration", UNSIGNED32, "rw", int(round(self._a_hw)), low=1,
               setter=self._param(0x6085))
        od.var(0x6098, "Homing method", INTEGER8, "rw", 17, setter=self._param(0x6098, self._check_homing_method))
        r = od.record(0x6099, "Homing speeds", "ARRAY")
        r.sub(0, "Number of entries", UNSIGNED8, "ro", 2)
        cpmm = self.axis.counts_per_mm
        r.sub(1, "Speed during search for switch", UNSIGNED32, "rw", int(round(20 * cpmm)), low=1)
        r.sub(2, "Speed during search for zero", UNSIGNED32, "rw", int(round(2 * cpmm)), low=1)
        od.var(0x609A, "Homing acceleration", UNSIGNED32, "rw", int(round(self._a_hw / 4)), low=1,
               setter=self._param(0x609A))
        od.var(0x60FD, "Digital inputs", UNSIGNED32, "ro", getter=self.digital_inputs, pdo=True)
        od.var(0x60FF, "Target velocity", INTEGER32, "rw", 0, pdo=True, setter=self._set_target)
        od.var(0x6502, "Supported drive modes", UNSIGNED32, "ro", (1 << 2) | (1 << 5) | (1 << 8))
        for e in od.entries():
            if e.index in self._p and e.sub == 0:
                self._p[e.index] = e.value
        return od

    def _param(self, index: int, check: Optional[Callable[[int], None]] = None) -> Callable[[int], None]:
        """Setter hook that keeps a hot-path copy of a parameter in ``self._p``."""
        self._p[index] = 0

        def setter(v: int) -> None:
            old = self._p[index]
            self._p[index] = v
            if check is not None:
                try:
                    check(v)
                except Exception:
                    self._p[index] = old
                    raise
        return setter

    def _default_pdo(self, i: int, tx: bool) -> _Pdo:
        nid = self.node_id
        base = (contract.COB_TPDO1 if tx else contract.COB_RPDO1) + 0x100 * i + nid
        if tx:
            maps = {0: [0x60410010, 0x60640020], 1: [0x606C0020]}.get(i, [])
            cob = base | _RTR_NOT_ALLOWED | (0 if maps else _PDO_INVALID)
        else:
            maps = {0: [0x60400010, 0x60FF0020]}.get(i, [])
            cob = base | (0 if maps else _PDO_INVALID)
        return _Pdo(i + 1, tx, cob, 1 if maps else 255, maps)

    def _add_pdo_od(self) -> None:
        od = self.od
        for p in self._rpdos + self._tpdos:
            com = (0x1800 if p.tx else 0x1400) + p.n - 1
            mp = (0x1A00 if p.tx else 0x1600) + p.n - 1
            kind = "TPDO" if p.tx else "RPDO"
            r = od.record(com, f"{kind}{p.n} communication parameter")
            r.sub(0, "Highest sub-index supported", UNSIGNED8, "ro", 6 if p.tx else 2)
            r.sub(1, "COB-ID", UNSIGNED32, "rw", getter=lambda p=p: p.cob,
                  setter=lambda v, p=p: self._set_pdo_cob(p, v), default=p.cob)
            r.sub(2, "Transmission type", UNSIGNED8, "rw", getter=lambda p=p: p.ttype,
                  setter=lambda v, p=p: self._set_pdo_ttype(p, v), default=p.ttype)
            if p.tx:
                r.sub(3, "Inhibit time", UNSIGNED16, "rw", getter=lambda p=p: p.inhibit,
                      setter=lambda v, p=p: setattr(p, "inhibit", v), default=0)
                r.sub(5, "Event timer", UNSIGNED16, "rw", getter=lambda p=p: p.event_ms,
                      setter=lambda v, p=p: self._set_event_timer(p, v), default=0)
                r.sub(6, "SYNC start value", UNSIGNED8, "rw", getter=lambda p=p: p.sync_start,
                      setter=lambda v, p=p: setattr(p, "sync_start", v), default=0)
            r = od.record(mp, f"{kind}{p.n} mapping parameter")
            r.sub(0, "Number of mapped objects", UNSIGNED8, "rw", getter=lambda p=p: p.count,
                  setter=lambda v, p=p: self._set_map_count(p, v), default=p.count)
            for k in range(1, 9):
                r.sub(k, f"Mapped object {k}", UNSIGNED32, "rw", getter=lambda p=p, k=k: p.maps[k - 1],
                      setter=lambda v, p=p, k=k: self._set_map_entry(p, k, v), default=p.maps[k - 1])

    # -------------------------------------------------------------- PDO config
    def _pdo_guard(self, p: _Pdo) -> None:
        if p.valid:
            raise SdoAbort(ABORT_UNSUPPORTED_ACCESS, f"PDO {p.n} must be invalid (COB-ID bit 31) to change it")

    def _set_pdo_cob(self, p: _Pdo, v: int) -> None:
        new_valid = not v & _PDO_INVALID
        if p.valid and new_valid and (v & 0x7FF) != p.cob_id:
            raise SdoAbort(ABORT_VALUE_RANGE, "COB-ID of a valid PDO cannot change; invalidate it first")
        if v & 0x20000000:
            raise SdoAbort(ABORT_VALUE_RANGE, "29-bit COB-IDs are not supported")
        self._advance(self.clock.now_us)
        p.cob = v
        p.pending = None
        self._wire()
        self._reschedule_event_timer(p)

    def _set_pdo_ttype(self, p: _Pdo, v: int) -> None:
        if 241 <= v <= 253:
            raise SdoAbort(ABORT_VALUE_RANGE, f"transmission type {v} not supported")
        p.ttype = v
        p.sync_count = 0
        p.pending = None
        self._wire()
        self._reschedule_event_timer(p)

    def _set_event_timer(self, p: _Pdo, v: int) -> None:
        p.event_ms = v
        self._reschedule_event_timer(p)

    def _set_map_count(self, p: _Pdo, v: int) -> None:
        if v > 8:
            raise SdoAbort(ABORT_VALUE_RANGE, f"at most 8 mapped objects, got {v}")
        self._pdo_guard(p)
        old = p.count
        p.count = v
        try:
            self._compile(p)
        except SdoAbort:
            p.count = old
            self._compile(p)
            raise

    def _set_map_entry(self, p: _Pdo, k: int, v: int) -> None:
        self._pdo_guard(p)
        if p.count != 0:
            raise SdoAbort(ABORT_UNSUPPORTED_ACCESS, "set the number of mapped objects to 0 first")
        if v:
            self._mapped_entry(v, p.tx)
        p.maps[k - 1] = v

    def _mapped_entry(self, m: int, tx: bool) -> Entry:
        index, sub, bits = m >> 16, (m >> 8) & 0xFF, m & 0xFF
        try:
            e = self.od.entry(index, sub)
        except SdoAbort:
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} does not exist") from None
        if not e.pdo or e.dtype not in _FMT:
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} cannot be mapped")
        if not tx and e.access in ("ro", "const"):
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} is read-only, not RPDO-mappable")
        if bits != e.size_bits:
            raise SdoAbort(ABORT_NOT_MAPPABLE, f"0x{index:04X}:{sub} is {e.size_bits} bits, mapping says {bits}")
        return e

    def _compile(self, p: _Pdo) -> None:
        entries = [self._mapped_entry(m, p.tx) for m in p.maps[:p.count]]
        fmt = "<" + "".join(_FMT[e.dtype] for e in entries)
        st = struct.Struct(fmt)
        if st.size > 8:
            raise SdoAbort(ABORT_PDO_LENGTH, f"mapping is {st.size * 8} bits, more than 64")
        p.entries = entries
        p.struct = st
        p.nbytes = st.size
        p.sample, p.apply = _pdo_codec(st, entries)

    def _wire(self) -> None:
        """Rebuild the receive handler table from the current COB-IDs and NMT state."""
        h: Dict[int, Callable[[bytes], None]] = {}
        nid = self.node_id
        h[contract.COB_NMT] = self._on_nmt
        self._sync_tpdos = [p for p in self._tpdos if p.valid and p.count and p.ttype <= 240]
        self._sync_rpdos = [p for p in self._rpdos if p.valid and p.count and p.ttype <= 240]
        if self.nmt in (NMT_PREOP, NMT_OP):
            h[contract.COB_SDO_RX + nid] = self._on_sdo
        if self.nmt == NMT_OP:
            h[self._sync_cob & 0x7FF] = self._on_sync
            for p in self._rpdos:
                if p.valid and p.count:
                    h[p.cob_id] = (lambda data, p=p: self._on_rpdo(p, data))
        for i in range(1, 5):
            v = self.od.entry(0x1016, i).value
            node = (v >> 16) & 0x7F
            if node and v & 0xFFFF:
                h[contract.COB_HEARTBEAT + node] = (lambda data, node=node: self._on_heartbeat(node, data))
        self.port.set_handlers(h)

    # ------------------------------------------------------------------ NMT
    def _boot(self) -> None:
        self.nmt = NMT_PREOP
        if self.state == State.NOT_READY:
            self.state = State.SWITCH_ON_DISABLED            # transition 1 after self-test
        self._wire()
        self._send(contract.COB_HEARTBEAT + self.node_id, b"\x00", _HB_QUEUE)   # boot-up

    def _on_nmt(self, data: bytes) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id) or self.nmt == NMT_INIT:
            return
        cs = data[0]
        self._advance(self.clock.now_us)
        was_op = self.nmt == NMT_OP
        if cs == 0x01:
            self.nmt = NMT_OP
        elif cs == 0x02:
            self.nmt = NMT_STOPPED
        elif cs == 0x80:
            self.nmt = NMT_PREOP
        elif cs in (0x81, 0x82):
            # Reset communication leaves OPERATIONAL like any NMT change (0x6007 applies: the
            # last target must not stay in force with no RPDOs); reset node restarts the
            # application, which switches the power stage off anyway.
            if was_op and cs == 0x82:
                self._connection_lost()
            self._reset(application=cs == 0x81)
            return
        else:
            return
        if was_op and self.nmt != NMT_OP:
            self._connection_lost()
        self._wire()

    def _reset(self, application: bool) -> None:
        self.od.reset(0x1000, 0x1FFF)
        for p in self._rpdos + self._tpdos:
            fresh = self._default_pdo(p.n - 1, p.tx)
            p.cob, p.ttype, p.maps, p.count = fresh.cob, fresh.ttype, fresh.maps, fresh.count
            p.inhibit = p.event_ms = p.sync_start = 0
            p.pending = None
            self._compile(p)
            self._reschedule_event_timer(p)
        self._sync_cob = contract.COB_SYNC
        self._hb_seen.clear()
        if application:
            self.od.reset(0x6000, 0x9FFF)
            self._to_state_off(State.NOT_READY)
            self._mode = MODE_NONE
            self._errors.clear()
            self._persistent_faults.clear()
        self.nmt = NMT_INIT
        self._wire()
        self.clock.call_later(self.config.boot_us if application else 1000, self._boot)

    def _set_hb_producer(self, ms: int) -> None:
        if self._hb_timer is not None:
            self._hb_timer.cancel()
            self._hb_timer = None
        if ms:
            self._hb_timer = self.clock.call_every(ms * 1000, self._heartbeat)

    def _heartbeat(self) -> None:
        self._send(contract.COB_HEARTBEAT + self.node_id, bytes([_HB_BYTE[self.nmt]]), _HB_QUEUE)

    def _hb_consumer_changed(self, _v: int) -> None:
        self._hb_seen.clear()
        self._wire()

    def _on_heartbeat(self, node: int, data: bytes) -> None:
        first = node not in self._hb_seen
        self._hb_seen[node] = self.clock.now_us
        if first and self._hb_check is None:
            self._schedule_hb_check()

    def _hb_timeouts(self) -> Dict[int, int]:
        out = {}
        for i in range(1, 5):
            v = self.od.entry(0x1016, i).value
            node, ms = (v >> 16) & 0x7F, v & 0xFFFF
            if node and ms:
                out[node] = ms * 1000
        return out

    def _schedule_hb_check(self) -> None:
        timeouts = self._hb_timeouts()
        due = [self._hb_seen[n] + t for n, t in timeouts.items() if n in self._hb_seen]
        self._hb_check = self.clock.call_at(max(min(due), self.clock.now_us), self._hb_expire) if due else None

    def _hb_expire(self) -> None:
        self._hb_check = None
        now = self.clock.now_us
        for node, t in self._hb_timeouts().items():
            seen = self._hb_seen.get(node)
            if seen is not None and now - seen >= t:
                del self._hb_seen[node]                 # monitoring restarts with the next heartbeat
                self._comm_error(ERR_HEARTBEAT)
        self._schedule_hb_check()

    def _comm_error(self, code: int) -> None:
        self._advance(self.clock.now_us)
        self._raise_fault(code)
        if self.nmt == NMT_OP:
            behaviour = self.od.entry(0x1029, 1).value
            if behaviour == 0:
                self.nmt = NMT_PREOP
            elif behaviour == 2:
                self.nmt = NMT_STOPPED
            self._wire()

    def _connection_lost(self) -> None:
        """CiA 402 0x6007 when NMT leaves OPERATIONAL with the drive enabled."""
        if self.state != State.OPERATION_ENABLED:
            return
        opt = self.od.entry(0x6007, 0).value
        if opt == 1:
            self._raise_fault(ERR_COMMUNICATION)
        elif opt == 2:
            self._to_state_off(State.SWITCH_ON_DISABLED)
        elif opt == 3:
            self._enter_quick_stop()

    # ----------------------------------------------------------------- frames
    def _send(self, can_id: int, data: bytes, queue: int = 0) -> None:
        self.port.send(can_id, data, queue)

    def _on_sdo(self, data: bytes) -> None:
        self._advance(self.clock.now_us)        # reads see the state of this instant
        self.sdo.on_request(data)

    def _sdo_send(self, data: bytes) -> None:
        self.port.send(contract.COB_SDO_TX + self.node_id, data)

    def _set_sync_cob(self, v: int) -> None:
        self._sync_cob = v & 0x7FF
        self._wire()

    def _on_sync(self, data: bytes) -> None:
        self._advance(self.clock._now)
        self.sync_count += 1
        send = self.port.send
        for p in self._sync_tpdos:
            if p.ttype == 0:
                payload = p.sample()
                if payload != p.last:
                    p.last = payload
                    send(p.cob & 0x7FF, payload)
            else:
                p.sync_count += 1
                if p.sync_count >= p.ttype:
                    p.sync_count = 0
                    send(p.cob & 0x7FF, p.sample())
        for p in self._sync_rpdos:
            if p.pending is not None:
                data, p.pending = p.pending, None
                self._apply_rpdo(p, data)

    def _on_rpdo(self, p: _Pdo, data: bytes) -> None:
        if len(data) < p.nbytes:
            self._emcy(ERR_PDO_LENGTH)
            return
        self.rx_pdo_count += 1
        if p.ttype <= 240:
            p.pending = data
        else:
            self._advance(self.clock.now_us)
            self._apply_rpdo(p, data)

    @staticmethod
    def _apply_rpdo(p: _Pdo, data: bytes) -> None:
        p.apply(data)

    def _reschedule_event_timer(self, p: _Pdo) -> None:
        if p.timer is not None:
            p.timer.cancel()
            p.timer = None
        if p.tx and p.valid and p.count and p.ttype >= 254 and p.event_ms:
            p.timer = self.clock.call_every(p.event_ms * 1000, self._event_tpdo, p)

    def _event_tpdo(self, p: _Pdo) -> None:
        if self.nmt == NMT_OP:
            self._advance(self.clock.now_us)
            self.port.send(p.cob_id, p.sample())

    def _statusword_changed(self) -> None:
        """Event-driven TPDOs (type 254/255) carrying the statusword go out on change."""
        if self.nmt != NMT_OP:
            return
        for p in self._tpdos:
            if p.valid and p.count and p.ttype >= 254 and any(e.index == 0x6041 for e in p.entries):
                self.port.send(p.cob_id, p.sample())

    # ------------------------------------------------------------------ EMCY
    def _error_register(self) -> int:
        if not self._errors:
            return 0
        reg = 0x01
        for code in self._errors:
            reg |= {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10}.get(code >> 12, 0x20)
            if code >> 8 == 0x86:
                reg |= 0x20
        return reg

    def _emcy(self, code: int) -> None:
        if code:
            self._err_history.insert(0, code)
            del self._err_history[8:]
        self.emcy_sent.append((self.clock.now_us, code))
        cob = self.od.entry(0x1014, 0).value
        if not cob & _PDO_INVALID and self.nmt in (NMT_PREOP, NMT_OP):
            self.port.send(cob & 0x7FF, _EMCY.pack(code, self._error_register(), b"\x00" * 5))

    def _clear_history(self, v: int) -> None:
        if v != 0:
            raise SdoAbort(ABORT_VALUE_RANGE, "only 0 may be written to 0x1003:0")
        self._err_history.clear()

    # ---------------------------------------------------------- state machine
    def _set_controlword(self, cw: int) -> None:
        key = (cw, self.state, self.power, self._mode)
        if key == self._cw_key:
            return                           # same command in the same situation: nothing to do
        self._advance(self.clock._now)
        prev = self._cw
        self._cw = cw
        cmd = decode_controlword(cw, prev)
        old = self.state
        if cmd == Command.FAULT_RESET:
            if old == FAULT:
                self._fault_reset()
        elif old not in (FAULT, FAULT_REACTION, NOT_READY):
            new = next_state(old, cmd, self.power, self._p[0x605A])
            if new == QUICK_STOP and old == ENABLED:
                self._enter_quick_stop()
            elif new != old:
                if new == ENABLED:
                    self._enter_enabled()
                else:
                    self._to_state_off(new)
            if self.state == ENABLED and self._mode == MODE_HOMING:
                if cw & 0x10 and not prev & 0x10:
                    self._homing_start()
                elif cw & 0x100 and self._homing in ("seek", "backoff"):
                    self._homing = "halted"
        self._quiet = False
        self._cw_key = (cw, self.state, self.power, self._mode)

    def _enter_enabled(self) -> None:
        self.state = State.OPERATION_ENABLED
        self._v_dem = self._v
        self._integ = 0.0
        self._blocked_us = 0
        if self._mode == MODE_HOMING:
            self._homing = "idle"
        self._quiet = False
        self._statusword_changed()

    def _abort_homing(self) -> None:
        if self._homing in ("seek", "backoff", "stopping", "halted"):
            self._homing = "idle"

    def _to_state_off(self, new: State) -> None:
        if new != ENABLED:
            self._abort_homing()
        self.state = new
        self._quiet = False
        self._statusword_changed()

    def _enter_quick_stop(self) -> None:
        opt = self._p[0x605A]
        if opt == 0:
            self._to_state_off(State.SWITCH_ON_DISABLED)
            return
        self._abort_homing()
        self.state = State.QUICK_STOP_ACTIVE
        self._v_dem = self._v
        self._quiet = False
        self._statusword_changed()

    def _raise_fault(self, code: int) -> None:
        """Latch ``code``, send EMCY, run the fault reaction (quick-stop ramp) if the motor is powered."""
        if code not in self._errors:
            self._errors.append(code)
        self._emcy(code)
        if self.state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            return
        self._abort_homing()
        if self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE) and self.power:
            self.state = State.FAULT_REACTION_ACTIVE
            self._v_dem = self._v
        else:
            self.state = State.FAULT
        self._quiet = False
        self._statusword_changed()

    def _fault_reset(self) -> None:
        self._errors = [c for c in self._errors if c in self._persistent_faults]
        if self._errors:
            self._emcy(self._errors[-1])
            return
        self.state = State.SWITCH_ON_DISABLED
        self._emcy(ERR_RESET)
        self._quiet = False
        self._statusword_changed()

    def inject_fault(self, code: int = ERR_OVERCURRENT, persistent: bool = False) -> None:
        """Fault injection: the drive detects internal error ``code`` now."""
        self._advance(self.clock.now_us)
        if persistent and code not in self._persistent_faults:
            self._persistent_faults.append(code)
        self._raise_fault(code)

    def clear_injected_fault(self, code: int) -> None:
        if code in self._persistent_faults:
            self._persistent_faults.remove(code)

    def set_power(self, on: bool) -> None:
        """DRIVE_ENABLE relay: power stage supply present or not."""
        on = bool(on)
        if on == self.power:
            return
        self._advance(self.clock.now_us)
        self.power = on
        self._quiet = False
        if not on and self.state in (State.SWITCHED_ON, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                                     State.FAULT_REACTION_ACTIVE):
            self._raise_fault(ERR_UNDERVOLTAGE)
            if self.state == State.FAULT_REACTION_ACTIVE:
                self.state = State.FAULT
        self._statusword_changed()

    def _set_target(self, v: int) -> None:
        if v == self._target:
            return
        self._advance(self.clock._now)
        self._target = v
        vmax = self.vmax
        self._target_c = vmax if v > vmax else (-vmax if v < -vmax else float(v))
        self._quiet = False

    def _set_mode(self, m: int) -> None:
        if m not in SUPPORTED_MODES:
            raise SdoAbort(ABORT_VALUE_RANGE, f"mode of operation {m} not supported (0, 3, 6, 9)")
        self._advance(self.clock.now_us)
        if m != self._mode:
            self._mode = m
            self._v_dem = self._v
            self._homing = "idle"
        self._quiet = False

    @staticmethod
    def _check_qs_option(v: int) -> None:
        if v not in (0, 1, 2, 5, 6):
            raise SdoAbort(ABORT_VALUE_RANGE, f"quick stop option {v} not supported (0, 1, 2, 5, 6)")

    @staticmethod
    def _check_homing_method(v: int) -> None:
        if v not in (17, 18):
            raise SdoAbort(ABORT_VALUE_RANGE, f"homing method {v} not supported (17, 18)")

    def _torque_changed(self, _v: int) -> None:
        self._advance(self.clock.now_us)
        self._update_accel_limit()

    def set_load_force(self, force_n: float) -> None:
        """User force along this axis (N), from the latest load-cell sample; limits acceleration."""
        if force_n != self._load_force_n:
            self._advance(self.clock.now_us)
            self._load_force_n = force_n
            self._update_accel_limit()

    def _update_accel_limit(self) -> None:
        tmax = self.config.max_torque_nm * self._p[0x6072] / 1000.0
        self._tmax = tmax
        a = self.axis.accel_limit(tmax, self._load_force_n)
        self._a_lim = min(self._a_hw, a)

    # ---------------------------------------------------------------- homing
    def _homing_start(self) -> None:
        self._di = self._di_raw = self.switch.level(self.clock.now_us)
        self._di_count = 0
        self._homing = "backoff" if self._di else "seek"
        self._hm_origin = self.axis.pos_uc

    def _homing_demand(self) -> float:
        h = self._homing
        method = self._p[0x6098]
        toward = -1.0 if method == 17 else 1.0
        if h == "seek":
            if self._di:
                self._homing = "backoff"
                return self._homing_demand()
            span = self.axis.stop_max_uc - self.axis.stop_min_uc
            if (abs(self.axis.pos_uc - self._hm_origin) > self.config.homing_travel_factor * span
                    or self.axis.at_stop or self.axis.jammed and self._blocked_us > 0):
                self._homing = "error"
                return 0.0
            return toward * self.od.entry(0x6099, 1).value
        if h == "backoff":
            if not self._di:
                # home edge: position actual becomes the home offset here
                self._pos_offset = self.od_value(0x607C) - self.axis.encoder_counts()
                self._homing = "stopping"
                return 0.0
            if self.axis.at_stop or self.axis.jammed and self._blocked_us > 0:
                self._homing = "error"
                return 0.0
            return -toward * self.od.entry(0x6099, 2).value
        if h == "stopping":
            if self._v == 0.0:
                self._homing = "done"
                self._statusword_changed()
            return 0.0
        return 0.0

    # ------------------------------------------------------------- the loop
    def _advance(self, t_us: int) -> None:
        """Run the internal loop's grid steps up to ``t_us``."""
        L = self._L
        end = t_us - t_us % L
        tg = self._t_grid
        if end <= tg:
            return
        if self._quiet:
            self._t_grid = end
            return
        step = self._step
        while tg < end:
            tg += L
            step(tg)
            if self._quiet:
                tg = end
        self._t_grid = tg

    def _step(self, t: int) -> None:
        """One loop period ending at ``t``: demand, velocity loop, motion, switch."""
        st = self.state
        v = self._v
        L = self._L
        torque_on = self.power and (st == ENABLED or st == QUICK_STOP or st == FAULT_REACTION)
        limited = False
        if torque_on:
            if st == ENABLED:
                m = self._mode
                if m == MODE_CSV:
                    dem = self._target_c
                    limited = dem != self._target
                elif m == MODE_PV:
                    tgt = 0.0 if self._cw & 0x100 else self._target_c
                    limited = tgt != self._target and not self._cw & 0x100
                    dem = self._ramp(tgt, self._p[0x6083], self._p[0x6084])
                elif m == MODE_HOMING:
                    if self._homing != "idle":
                        self._filter_input(t)
                    h = self._homing_demand()
                    if self._homing in ("halted", "error"):
                        h = 0.0
                    a = self._p[0x609A]
                    dem = self._ramp(h, a, a)
                else:
                    dem = self._ramp(0.0, self._a_hw, self._a_hw)
            else:
                # CiA 402 0x605A: options 1 and 5 stop on the slow-down ramp
                # (0x6084), 2 and 6 and the fault reaction on the quick-stop ramp
                qs = self._p[0x6084] if st == QUICK_STOP and self._p[0x605A] in (1, 5) else self._p[0x6085]
                dem = self._ramp(0.0, qs, qs)
            if self._pi:
                if st == ENABLED and self._mode == MODE_CSV:
                    # a real drive's acceleration limit acts on its reference (800 rev/s^2)
                    dem = self._ramp(dem, self._a_hw, self._a_hw)
                    limited = limited or dem != self._target_c
                v_new, d_uc, sat = self._pi_step(v, dem)
                limited = limited or sat
            else:
                # first-order velocity loop, exact over the step unless the acceleration limit
                # binds; a torque ripple shifts the lag's equilibrium by tau * ripple / J
                e = v - dem
                if self._ripple and (v != 0.0 or dem != 0.0):   # (at rest friction holds the rotor)
                    dem_eff = dem + self.config.velocity_tau_us * 1e-6 * self._ripple_accel(v)
                    e = v - dem_eff
                else:
                    dem_eff = dem
                dv = -e * self._alpha
                amax = self._a_lim * self._dts
                if dv > amax or dv < -amax:
                    v_new = v + (amax if dv > 0 else -amax)
                    d_uc = (v + v_new) * (0.5 * L)
                    limited = limited or self._a_lim < self._a_hw
                else:
                    v_new = dem_eff + e * self._decay
                    d_uc = dem_eff * L + e * self._tau_gain
                    if -1e-6 < v_new - dem < 1e-6:
                        v_new = dem           # converged: lets the loop go quiet at rest
        else:
            dem = 0.0
            self._v_dem = 0.0
            self._integ = 0.0
            self._torque = 0.0
            if v == 0.0:
                v_new = 0.0
                d_uc = 0.0
            else:
                c = self._coast_step
                v_new = 0.0 if -c <= v <= c else (v - c if v > 0 else v + c)
                d_uc = (v + v_new) * (0.5 * L)
        if dem == 0.0 and -_STANDSTILL < v_new < _STANDSTILL:
            v_new = 0.0                   # below the standstill window the drive calls it stopped
        ax = self.axis
        if d_uc != 0.0 and ax.move(int(round(d_uc))):
            v_new = 0.0
            if torque_on and dem != 0.0:
                self._blocked_us += L
                if self._blocked_us >= self.config.stall_timeout_us:
                    self._blocked_us = 0
                    self._raise_fault(ERR_MOTOR_BLOCKED)
        elif self._blocked_us:
            self._blocked_us = 0
        self._last_dv = v_new - v
        self._v = v_new
        self._limited = limited
        if self._enc:
            # the drive's velocity estimate: count difference over the loop period, filtered
            n = ax.pos_uc // UC_PER_COUNT
            raw = (n - self._n_prev) / self._dts
            self._n_prev = n
            vm = self._v_meas + self._alpha_f * (raw - self._v_meas)
            if raw == 0.0 and v_new == 0.0 and -0.5 < vm < 0.5:
                vm = 0.0                  # at rest the estimate settles (lets the loop go quiet)
            self._v_meas = vm
        if self._play:
            ax.update_play(self._load_force_n)
        if self._switch_ideal or ax.pos_uc > self._switch_far_uc:
            self.switch.check(t, ax.pos_uc)
        else:                               # near home the carriage's own position trips the switch
            self.switch.check(t, ax.carriage_uc(self._load_force_n))
        if v_new == 0.0 and (not self._enc or self._v_meas == 0.0) and (not self._pi or self._stuck
                                                                        or not torque_on):
            st = self.state
            if st == QUICK_STOP or st == FAULT_REACTION:
                if self._v_dem == 0.0:
                    if st == FAULT_REACTION:
                        self._to_state_off(FAULT)
                    elif self._p[0x605A] in (1, 2):
                        self._to_state_off(SWITCH_ON_DISABLED)
                    else:
                        self._quiet = True
            elif dem == 0.0 and not self._blocked_us and self._homing in ("idle", "done", "error", "halted"):
                self._quiet = True

    def _ripple_accel(self, v: float) -> float:
        """Motor acceleration (counts/s^2) from the torque ripple, averaged over the rotor
        angle this step sweeps at velocity ``v`` (no aliasing at any speed)."""
        n = self._ripple_n
        a0 = n * self.axis.pos_uc * self._rad_per_uc + self.config.ripple_phase_rad
        da = n * v * self._rad_per_count * self._dts
        if -1e-6 < da < 1e-6:
            avg = math.sin(a0)
        else:
            avg = (math.cos(a0) - math.cos(a0 + da)) / da
        return self._ripple * avg / self._j / self._rad_per_count

    def _pi_step(self, v: float, dem: float) -> Tuple[float, float, bool]:
        """One period of the PI velocity loop: (new velocity counts/s, motion in micro-counts,
        torque saturated).  The torque is held over the period (a digital drive's current
        command); the motor integrates it exactly, friction stops it at zero velocity."""
        k = self._rad_per_count
        dts = self._dts
        self._stuck = False
        e = (dem - (self._v_meas if self._enc else v)) * k      # rad/s
        tmax = self._tmax
        integ = self._integ
        u = self._kp * e + integ
        sat = u > tmax or u < -tmax
        if not sat or (u > 0.0) != (e > 0.0):           # conditional integration (anti-windup)
            integ += self._ki * e * dts
            integ = tmax if integ > tmax else (-tmax if integ < -tmax else integ)
            self._integ = integ
            u = self._kp * e + integ
        tau = tmax if u > tmax else (-tmax if u < -tmax else u)
        self._torque = tau
        drive = tau + self._ripple_accel(v) * self._j * k if self._ripple else tau
        f = self._load_force_n
        w = v * k
        j = self._j
        fric = self._friction
        if w != 0.0:
            sgn = 1.0 if w > 0.0 else -1.0
            drag = (f if f > 0.0 else -f) * (self._drag_with if f * sgn > 0.0 else self._drag_against)
            a = (drive - sgn * (fric + drag) - self._viscous * w) / j
            w_new = w + a * dts
            if w_new * sgn < 0.0:                       # friction stops it within the period
                dist = -w * w / (2.0 * a)
                w_new = 0.0
            else:
                dist = (w + w_new) * 0.5 * dts
        else:
            sgn = 1.0 if drive > 0.0 else -1.0
            drag = (f if f > 0.0 else -f) * (self._drag_with if f * sgn > 0.0 else self._drag_against)
            static = fric + drag
            if -static <= drive <= static:              # sticks
                self._stuck = True
                return 0.0, 0.0, sat
            a = (drive - sgn * static) / j
            w_new = a * dts
            dist = 0.5 * a * dts * dts
        return w_new / k, dist / k * UC_PER_COUNT, sat

    def _ramp(self, target: float, acc: float, dec: float) -> float:
        vd = self._v_dem
        if vd == target:
            return vd
        speeding_up = (vd >= 0.0 and target > vd) or (vd <= 0.0 and target < vd)
        step = (acc if speeding_up else dec) * self._dts
        if target > vd:
            vd = target if vd + step >= target else vd + step
        else:
            vd = target if vd - step <= target else vd - step
        self._v_dem = vd
        return vd

    def _filter_input(self, t: int) -> None:
        raw = self.switch.level(t)
        if raw == self._di_raw:
            if raw != self._di:
                self._di_count += self._L
                if self._di_count >= self.config.input_filter_us:
                    self._di = raw
        else:
            self._di_raw = raw
            self._di_count = self._L if raw != self._di else 0
            if raw != self._di and self._di_count >= self.config.input_filter_us:
                self._di = raw
