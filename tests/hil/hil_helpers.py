"""HIL test equipment: the C firmware (host port) on the emulated rig.

Everything here is test equipment layered over the public pieces of
``pygard.sim.hil.EmulatedDevice`` and ``gard_emulator.rig.Rig``:

* :class:`HilDevice` is ``pygard.sim.hil.EmulatedDevice`` with its CAN wire
  monitor on (the RPDO1 frames that completed on the bus: what the drives
  were told, not what the firmware meant to say); its per-tick record
  (controlwords, drive states, the DRIVE_ENABLE pin, the emulator's true
  position...) lets a test line up "fault bit appears" with "targets 0,
  relay open, quick stop" tick by tick;
* fixtures build a booted, homed device (about 6 emulated s, ~0.3 s wall).

The whole directory is budgeted at well under 150 s wall: every test keeps
its emulated time to a few seconds beyond the boot.
"""
from __future__ import annotations

import os
import sys
from typing import Callable, Optional

import numpy as np

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from gard_emulator import contract  # noqa: E402
from gard_emulator.rig import Rig, RigConfig  # noqa: E402
from pygard._gard import ffi, lib  # noqa: E402
from pygard.sim.hil import STATES, EmulatedDevice, Telemetry  # noqa: E402

# -- constants of the firmware / contract the tests check against ----------------
_CFG = ffi.new("gard_fw_config_t *")
lib.gard_fw_config_default(_CFG)
SOFT_MIN = np.array(list(_CFG.safety.soft_min_mm))   # the firmware config's soft limits (2, 2) mm
SOFT_MAX = np.array(list(_CFG.safety.soft_max_mm))   # (648, 548) mm
PIN_DRIVE_ENABLE = contract.DRIVE_ENABLE  # 12
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_ENABLE_OPERATION = 0x000F
STOP_CONTROLWORDS = (CW_QUICK_STOP, CW_DISABLE_VOLTAGE)
GARD_OK = lib.GARD_OK          # gard_status_t, from the C header
GARD_ESTATE = lib.GARD_ESTATE

STATE = {name: i for i, name in enumerate(STATES)}
HOMING_PHASES = ["idle", "seek", "backoff", "latch", "pulloff", "done", "alarm"]
HOMING = {name: i for i, name in enumerate(HOMING_PHASES)}
CIA402_STATES = ["unknown", "not_ready", "switch_on_disabled", "ready_to_switch_on", "switched_on",
                 "operation_enabled", "quick_stop_active", "fault_reaction", "fault"]
CIA402 = {name: i for i, name in enumerate(CIA402_STATES)}

# The per-tick record is pygard.sim.hil.Telemetry (firmware telemetry, relay pin,
# the emulator's true state); the tests call it Tel and add the stop check.
class Tel(Telemetry):
    def stopped(self) -> np.ndarray:
        """Rows that show the protective stop on every channel: state PROTECTIVE_STOP,
        both targets 0, DRIVE_ENABLE low, both controlwords quick stop / disable voltage."""
        cw_ok = np.isin(self.controlword, STOP_CONTROLWORDS).all(axis=1)
        return ((self.state == STATE["protective_stop"]) & (self.target_mm_s == 0.0).all(axis=1)
                & (self.enable_pin == 0) & cw_ok)


class HilDevice(EmulatedDevice):
    """EmulatedDevice with the CAN wire monitor on and the tests' short names."""

    telemetry_class = Tel

    def __init__(self, rig, controller=None, config=None):
        super().__init__(rig, controller, config, monitor_wire=True)

    def rec(self, seconds: float) -> Tel:
        """Run ``seconds`` of emulated time, recording every tick."""
        return self.record(seconds)

    def rec_until(self, predicate: Callable, timeout_s: float, step_s: float = 0.005) -> Tel:
        """Run until ``predicate(self)``, recording every tick (raises on timeout)."""
        return self.record_until(predicate, timeout_s, step_s)

    @property
    def now_us(self) -> int:
        return self.rig.now_us()

    @property
    def fault_names(self) -> list:
        return [n.upper() for n in self.faults]  # the C spelling the fault tables use

    def true_pos(self) -> np.ndarray:
        return np.array(self.rig.position_mm())

    def wire_rpdo_between(self, t0_us: int, t1_us: int) -> list:
        return [w for w in self.wire_rpdo if t0_us <= w[0] < t1_us]


def make_device(seed: int = 1, controller=None, config: Optional[dict] = None,
                rig_config: Optional[RigConfig] = None, patient=None) -> HilDevice:
    rc = rig_config or RigConfig(seed=seed)
    rig = Rig(rc, patient=patient)
    return HilDevice(rig, controller, config)


def boot(dev: HilDevice) -> HilDevice:
    dev.boot_and_home()
    assert dev.state == "ready" and dev.homed, (dev.state, dev.faults)
    # one more tick so the telemetry shows homed coordinates everywhere
    dev.run_for(0.002)
    return dev


# -- checks shared by the tests ---------------------------------------------------------------
HOMING_ZERO_TOL_MM = 0.005   # homed zero vs the emulator's true zero (switch scatter 2 um, 1 tick at 2 mm/s)
LATENCIES: dict = {}         # fault test name -> (detection delay ms after injection, stop latency ticks)


def assert_within_soft_limits(tel: Tel, what: str = "") -> None:
    """The true end-effector position never beyond the firmware's soft limits."""
    lo = tel.true_pos_mm.min(axis=0)
    hi = tel.true_pos_mm.max(axis=0)
    assert np.all(lo >= SOFT_MIN - HOMING_ZERO_TOL_MM) and np.all(hi <= SOFT_MAX + HOMING_ZERO_TOL_MM), (
        f"{what}: end-effector went beyond the soft limits {SOFT_MIN}..{SOFT_MAX}: min {lo}, max {hi}")


def assert_protective_stop(dev: HilDevice, tel: Tel, fault: str, t_inject_us: int,
                           label: Optional[str] = None, max_detect_ms: Optional[float] = None,
                           check_wire: bool = True, soft_limits: bool = True) -> int:
    """``fault`` latched after ``t_inject_us`` (nothing before), and the protective stop on every
    channel (state, targets 0, DRIVE_ENABLE low, controlword quick stop / disable voltage, also on
    the wire unless the test corrupts RPDOs itself) within 2 ticks of the tick that first shows the fault, latched to the end of ``tel``.
    Returns the stop latency in ticks; records it in LATENCIES under ``label``."""
    assert fault in dev.fault_names, f"{fault} not reported: faults {dev.faults}, state {dev.state}"
    before = tel.t_us < t_inject_us
    assert not np.any(tel.faults[before]), f"a fault before the injection: {dev.faults}"
    k_named = tel.fault_tick(fault)
    assert k_named is not None, f"{fault} latched but not in the recorded window"
    k = tel.any_fault_tick()              # the stop is owed from the first fault of the incident
    assert k > 0 and tel.state[k - 1] in (STATE["running"], STATE["ready"], STATE["homing"]), \
        "the device was not operating when the fault came"
    assert tel.enable_pin[k - 1] == 1, "DRIVE_ENABLE was already low before the fault"
    stopped = tel.stopped()
    ks = tel.first(stopped[k:])
    assert ks is not None, (
        f"no protective stop after {fault}: state {tel.state[k:k+3]}, targets {tel.target_mm_s[k:k+3]}, "
        f"pin {tel.enable_pin[k:k+3]}, controlword {tel.controlword[k:k+3]}")
    latency = ks
    assert latency <= 2, f"protective stop {latency} ticks after detection (limit 2)"
    assert stopped[k + ks:].all(), "the protective stop did not stay latched"
    # a drive still in Operation Enabled is told quick stop (0x0002), one that left it disable
    # voltage (0x0000): docs/firmware.md "Safety supervisor"
    ke = k + ks
    for ax in (0, 1):
        want = CW_QUICK_STOP if tel.drive_state[ke, ax] == CIA402["operation_enabled"] else CW_DISABLE_VOLTAGE
        assert tel.controlword[ke, ax] == want, (
            f"axis {ax}: controlword {tel.controlword[ke, ax]:#06x} in the stop tick, drive state "
            f"{CIA402_STATES[tel.drive_state[ke, ax]]}")
    # what the drives were actually told: every RPDO1 that reached the wire after the stop tick
    t_stop = tel.t_us[k + ks]
    if check_wire:
        late = [w for w in dev.wire_rpdo if w[0] > t_stop and w[0] <= tel.t_us[-1]]
        bad = [w for w in late if w[2] not in STOP_CONTROLWORDS or w[3] != 0]
        assert not bad, f"RPDO1 after the stop carried motion: {bad[:4]}"
    if soft_limits:        # active once homed (READY/RUNNING); homing itself goes to the switch at 0
        assert_within_soft_limits(tel, fault)
    detect_ms = (tel.t_us[k] - t_inject_us) / 1000.0
    if max_detect_ms is not None:
        assert detect_ms <= max_detect_ms, f"{fault} detected {detect_ms} ms after injection (> {max_detect_ms})"
    LATENCIES[label or fault] = (detect_ms, latency, fault, dev.first_fault.upper())
    return latency


def assert_standstill(tel: Tel, what: str = "", allow_coast_s: float = 0.0) -> None:
    """Nothing moves: the true position is constant (after ``allow_coast_s`` of coasting)."""
    start = int(round(allow_coast_s * 1000))
    p = tel.true_pos_mm[start:]
    assert len(p) > 100, "standstill window too short"
    drift = np.abs(p - p[0]).max()
    assert drift == 0.0, f"{what}: the end-effector moved {drift} mm while it must stand still"
    assert np.all(tel.target_mm_s[start:] == 0.0), f"{what}: non-zero targets while stopped"


def assert_stays_stopped(dev: HilDevice, seconds: float = 0.5, what: str = "") -> Tel:
    """Protective stop held: state, relay, targets, and no motion, for ``seconds``."""
    tel = dev.rec(seconds)
    assert np.all(tel.state == STATE["protective_stop"]), f"{what}: left the protective stop: {sorted(set(tel.state))}"
    assert np.all(tel.enable_pin == 0), f"{what}: DRIVE_ENABLE closed during the protective stop"
    assert_standstill(tel, what)
    return tel


def assert_reset_refused(dev: HilDevice, what: str = "", pending_ok: bool = False) -> Tel:
    """A reset while the cause persists is refused: ESTATE at once (or, for a drive fault, a pending
    reset that the firmware refuses by itself), and the device stays in the protective stop
    without moving and without a drive enabled."""
    names = list(dev.fault_names)
    r = dev.try_reset_fault()
    if not pending_ok:
        assert r == GARD_ESTATE, f"{what}: reset_fault() returned {r} while the cause persists"
    else:
        assert r in (GARD_ESTATE, GARD_OK), r
    tel = dev.rec(0.6)
    assert np.all(tel.state == STATE["protective_stop"]), (
        f"{what}: a reset while the cause persists left the protective stop "
        f"(returned {r}; states {[STATES[s] for s in sorted(set(tel.state))]}, faults now {dev.faults})")
    assert_standstill(tel, what)
    assert not np.any((tel.drive_state == CIA402["operation_enabled"]) & (tel.enable_pin[:, None] == 1)), \
        f"{what}: a drive was enabled with the relay closed while the cause persists"
    assert tel.enable_pin[-1] == 0, f"{what}: relay left closed after the refused reset"
    for n in names:
        assert n in dev.fault_names, f"{what}: fault {n} cleared by a refused reset"
    return tel


def assert_reset_recovers(dev: HilDevice, rehome: bool, what: str = "", timeout_s: float = 3.0) -> list:
    """The cause removed: reset_fault() is accepted and the device comes back (homing again when
    the position reference was lost), then moves on command. Returns the states it went through."""
    r = dev.try_reset_fault()
    assert r == GARD_OK, f"{what}: reset refused after the cause was removed (faults {dev.faults})"
    dev.start_recording()
    try:
        dev.run_until(lambda d: d.state in ("ready", "homing"), timeout_s, 0.005)
        dev.run_for(0.05)
    finally:
        tel = dev.stop_recording()
    seen = [STATES[s] for s in dict.fromkeys(tel.state.tolist())]
    if rehome:
        assert dev.state == "homing" and not dev.homed, f"{what}: expected homing again, got {dev.state} {dev.faults}"
        dev.home()
        dev.run_until(lambda d: d.state in ("ready", "protective_stop"), 15.0)
    assert dev.state == "ready" and dev.homed and not dev.fault_names, (
        f"{what}: not back in READY after the reset: {dev.state}, {dev.faults} (went through {seen})")
    # and it moves again on command
    x, y = dev.telemetry.pos_mm[0], dev.telemetry.pos_mm[1]
    gx = x + 10.0 if x < 300 else x - 10.0
    dev.move_to(gx, y, speed_mm_s=50.0, wait_s=2.0)
    assert abs(dev.rig.position_mm()[0] - gx) < 0.05, "no motion after the reset"
    dev.halt()
    return seen


def assert_redetected_after_reset(dev: HilDevice, fault: str, seconds: float = 1.5, what: str = "") -> Tel:
    """For a cause the firmware cannot see at rest: the reset is accepted, but the fault is found
    again before anything moves, and the device ends in the protective stop."""
    r = dev.try_reset_fault()
    assert r == GARD_OK, r
    tel = dev.rec(seconds)
    assert dev.state == "protective_stop" and fault in dev.fault_names, (
        f"{what}: {fault} not found again after the reset: {dev.state} {dev.faults}")
    assert_standstill(tel, what)
    assert not np.any((tel.drive_state == CIA402["operation_enabled"]) & (tel.enable_pin[:, None] == 1)
                      & (np.abs(tel.target_mm_s) > 0)), f"{what}: motion commanded while the cause persists"
    return tel


def assert_clean_stop(dev: HilDevice, what: str = "", settle_s: float = 0.02) -> Tel:
    """halt(): RUNNING -> READY, drives stay enabled, the velocity ramps down to 0, no fault.
    ``settle_s``: the drives' settling after the ramp (0.02 s: the ideal plant's lag; a PI
    drive against friction creeps to rest for longer, gard_emulator.plant)."""
    v0 = float(np.hypot(*dev.rig.velocity_mm_s()))
    dev.halt()
    tel = dev.rec(max(0.3, v0 / 1600.0 + settle_s + 0.15))
    assert np.all(tel.state == STATE["ready"]), f"{what}: not READY after halt: {sorted(set(tel.state))}"
    assert not np.any(tel.faults), f"{what}: fault after halt: {dev.faults}"
    assert np.all(tel.enable_pin == 1), f"{what}: DRIVE_ENABLE dropped on a normal stop"
    assert np.all(tel.drive_state == CIA402["operation_enabled"]), f"{what}: drives left Operation Enabled"
    assert np.all(tel.controlword == CW_ENABLE_OPERATION), f"{what}: controlword {np.unique(tel.controlword)}"
    speed = np.hypot(*tel.true_vel_mm_s.T)
    # ramp at the firmware's 1600 mm/s^2, plus the drive's settling
    t_stop = v0 / 1600.0 + settle_s
    n = int(np.ceil(t_stop * 1000))
    assert np.all(speed[n:] < 1e-3), f"{what}: still moving {speed[n:].max()} mm/s {t_stop:.3f} s after halt"
    assert np.all(tel.target_mm_s[n:] == 0.0)
    assert np.all(np.diff(np.abs(tel.target_mm_s), axis=0) <= 1.6 + 1e-3), "targets did not ramp down"
    return tel
