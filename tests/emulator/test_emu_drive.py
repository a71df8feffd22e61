"""CiA 402 drive: NMT, state machine, PDO/SYNC, velocity loop limits, heartbeat, EMCY, homing."""

import struct

import pytest
from emu_helpers import boot, controlword, drain, enable, nmt, sdo_read, sdo_write, statusword, sync
from hypothesis import given, settings
from hypothesis import strategies as st

from gard_emulator import Rig, RigConfig
from gard_emulator import contract as C
from gard_emulator.cia402 import Command, State, decode_controlword, next_state
from gard_emulator.drive import ERR_COMMUNICATION, ERR_HEARTBEAT, ERR_MOTOR_BLOCKED, ERR_UNDERVOLTAGE

N = C.NODE_X
CPM = C.counts_per_mm()


def _rpdo(rig, node, cw, v):
    rig.can_send(C.COB_RPDO1 + node, struct.pack("<Hi", cw, v))


def _tpdo1(frames, node):
    return [struct.unpack("<Hi", d) for cid, d in frames if cid == C.COB_TPDO1 + node]


def _emcy(frames, node):
    return [struct.unpack_from("<HB", d) for cid, d in frames if cid == C.COB_EMCY + node]


def test_boot_up_message_and_heartbeat_states(rig):
    boot_us = rig.config.drive.boot_us
    rig.run_until(boot_us + 54)                                 # a 1-byte frame holds the wire 55 us
    assert drain(rig) == []
    rig.run_until(boot_us + 55)
    assert drain(rig) == [(0x701, b"\x00")]
    rig.run_until(boot_us + 110)
    assert drain(rig) == [(0x702, b"\x00")]
    assert sdo_write(rig, N, 0x1017, 0, 10, 2) is None
    rig.run_for(10_000)
    assert (0x701, b"\x7F") in drain(rig)                       # pre-operational
    nmt(rig, 0x01, N)
    rig.run_for(10_000)
    assert (0x701, b"\x05") in drain(rig)                       # operational
    nmt(rig, 0x02, 0)                                           # broadcast stop
    rig.run_for(10_000)
    assert (0x701, b"\x04") in drain(rig)
    nmt(rig, 0x81, N)                                           # reset node: boot again
    rig.run_for(rig.config.drive.boot_us + 1000)
    assert (0x701, b"\x00") in drain(rig)
    assert sdo_read(rig, N, 0x1017) == 0                        # defaults restored


def test_state_machine_walk_through_sdo(rig):
    boot(rig)
    rig.gpio_write(C.DRIVE_ENABLE, 1)
    assert statusword(rig, N) & 0x4F == 0x40                    # switch on disabled
    steps = [(0x06, 0x6F, 0x21), (0x07, 0x6F, 0x23), (0x0F, 0x6F, 0x27), (0x07, 0x6F, 0x23),
             (0x06, 0x6F, 0x21), (0x0F, 0x6F, 0x27), (0x00, 0x4F, 0x40)]
    for cw, mask, want in steps:
        controlword(rig, N, cw)
        assert statusword(rig, N) & mask == want, hex(cw)
    assert statusword(rig, N) & 0x0210 == 0x0210                # remote + voltage enabled


def test_switch_on_needs_the_power_stage_supply(rig):
    boot(rig)
    controlword(rig, N, 0x06)
    controlword(rig, N, 0x0F)
    assert statusword(rig, N) & 0x6F == 0x21                    # still ready to switch on
    rig.gpio_write(C.DRIVE_ENABLE, 1)
    controlword(rig, N, 0x0F)
    assert statusword(rig, N) & 0x6F == 0x27


@given(st.sampled_from(list(State)), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF), st.booleans(),
       st.sampled_from([0, 1, 2, 5, 6]))
@settings(max_examples=300, deadline=None)
def test_transition_table_invariants(state, cw, prev, voltage, qs):
    cmd = decode_controlword(cw, prev)
    new = next_state(state, cmd, voltage, qs)
    if state in (State.NOT_READY, State.FAULT_REACTION_ACTIVE):
        assert new == state                                      # only automatic transitions leave these
    if new == State.OPERATION_ENABLED and state != State.OPERATION_ENABLED:
        assert cmd == Command.ENABLE_OPERATION
        assert voltage or state != State.READY_TO_SWITCH_ON
    if state == State.FAULT and new != State.FAULT:
        assert cmd == Command.FAULT_RESET and cw & 0x80 and not prev & 0x80
    if cmd == Command.DISABLE_VOLTAGE and state not in (State.FAULT, State.NOT_READY,
                                                       State.FAULT_REACTION_ACTIVE):
        assert new == State.SWITCH_ON_DISABLED


def test_tpdo_on_every_sync_and_rpdo_applied_at_the_next_sync(rig):
    boot(rig)
    enable(rig, N)
    drain(rig)
    got = sync(rig, 3)
    assert len(_tpdo1(got, N)) == 3 and len([1 for cid, _ in got if cid == C.COB_TPDO2 + N]) == 3
    _rpdo(rig, N, 0x0F, 20_000)
    rig.run_for(5_000)
    assert rig.drives[N].velocity_counts_s == 0.0              # synchronous RPDO waits for SYNC
    sync(rig, 1)
    rig.run_for(50_000)
    assert abs(rig.drives[N].velocity_counts_s - 20_000) < 1.0
    assert sdo_write(rig, N, 0x1800, 2, 2, 1) is None           # TPDO1 every 2nd SYNC
    got = sync(rig, 6)
    assert len(_tpdo1(got, N)) == 3


def test_pdos_are_silent_outside_operational(rig):
    boot(rig)
    got = sync(rig, 3)
    assert not [1 for cid, _ in got if cid in (0x181, 0x281)]


def test_velocity_limits_speed_and_acceleration(rig):
    boot(rig)
    enable(rig, N)
    vmax = C.MAX_SPEED_REV_S * C.COUNTS_PER_REV
    _rpdo(rig, N, 0x0F, 10 * int(vmax))                         # way beyond 80 rev/s
    d = rig.drives[N]
    speeds = []
    for _ in range(400):
        rig.can_send(C.COB_SYNC, b"")
        rig.run_for(1000)
        speeds.append(d.velocity_counts_s)
    drain(rig)
    amax = C.MAX_ACCEL_REV_S2 * C.COUNTS_PER_REV
    assert max(speeds) == pytest.approx(vmax, rel=1e-6)
    assert max(b - a for a, b in zip(speeds, speeds[1:])) <= amax * 1e-3 * (1 + 1e-9)
    assert statusword(rig, N) & 0x0800                          # internal limit active


def test_torque_limit_reduces_acceleration_under_a_heavy_push(rig):
    boot(rig)
    enable(rig, N)
    d = rig.drives[N]
    free = d.motor.a_lim
    d.set_load_force(300.0)
    assert d.motor.a_lim < free
    assert d.motor.a_lim == pytest.approx(rig.axes["x"].accel_limit(C.MAX_TORQUE_NM, 300.0))
    d.set_load_force(5000.0)
    assert d.motor.a_lim == 0.0                                       # stalls: torque cannot win


def test_profile_velocity_mode_ramps_with_0x6083(rig):
    boot(rig)
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x6083, 0, 100_000, 4) is None      # 25 rev/s^2
    assert sdo_write(rig, N, 0x60FF, 0, 50_000, 4) is None
    rig.run_for(100_000)
    v = rig.drives[N].velocity_counts_s
    assert 7_000 < v < 10_000                                   # ~ 0.1 s x 100000 counts/s^2, minus lag
    rig.run_for(500_000)
    assert abs(rig.drives[N].velocity_counts_s - 50_000) < 1
    assert statusword(rig, N) & 0x0400                           # target reached


def test_quick_stop_ramps_down_then_switch_on_disabled(rig):
    boot(rig)
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x60FF, 0, 200_000, 4) is None
    rig.run_for(1_000_000)
    controlword(rig, N, 0x02)                                   # quick stop
    assert statusword(rig, N) & 0x6F == 0x07                    # quick stop active while ramping
    qs = sdo_read(rig, N, 0x6085)
    rig.run_for(int(200_000 / qs * 1e6) + 20_000)
    assert rig.drives[N].velocity_counts_s == 0.0
    assert statusword(rig, N) & 0x4F == 0x40                    # option 2: then switch on disabled


def test_quick_stop_option_6_stays_in_quick_stop_active(rig):
    boot(rig)
    assert sdo_write(rig, N, 0x605A, 0, 6, 2) is None
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x60FF, 0, 40_000, 4) is None
    rig.run_for(300_000)
    controlword(rig, N, 0x02)
    rig.run_for(300_000)
    assert statusword(rig, N) & 0x6F == 0x07
    controlword(rig, N, 0x0F)                                   # transition 16
    assert statusword(rig, N) & 0x6F == 0x27


@pytest.mark.parametrize("option, ramp", [(1, 0x6084), (2, 0x6085), (5, 0x6084), (6, 0x6085)])
def test_quick_stop_decelerates_on_the_ramp_its_option_code_names(rig, option, ramp):
    """CiA 402 0x605A: 1 and 5 slow down on the slow-down ramp (0x6084), 2 and
    6 on the quick-stop ramp (0x6085); 1 and 2 then disable, 5 and 6 stay."""
    boot(rig)
    assert sdo_write(rig, N, 0x605A, 0, option, 2) is None
    assert sdo_write(rig, N, 0x6084, 0, 200_000, 4) is None      # slow-down: 50 rev/s^2
    assert sdo_write(rig, N, 0x6085, 0, 2_000_000, 4) is None    # quick stop: 500 rev/s^2
    enable(rig, N, mode=C.MODE_CSV)
    assert sdo_write(rig, N, 0x60FF, 0, 100_000, 4) is None
    rig.run_for(300_000)
    controlword(rig, N, 0x02)
    rig.run_for(20_000)                                          # 20 ms into the ramp
    v = rig.drives[N].velocity_counts_s
    expect = 100_000 - sdo_read(rig, N, ramp) * 0.02
    assert abs(v - max(expect, 0.0)) < 6_000, (v, expect)       # the ramp's slope, less the loop's lag
    rig.run_for(int(100_000 / sdo_read(rig, N, ramp) * 1e6) + 50_000)
    assert rig.drives[N].velocity_counts_s == 0.0
    assert statusword(rig, N) & 0x6F == (0x07 if option in (5, 6) else 0x40 & 0x6F)


def test_target_reached_is_not_set_at_the_speed_clamp(rig):
    """A target beyond the maximum speed is not reached: bit 10 stays 0, bit 11
    (internal limit) is set; the same speed within the limit is reached."""
    boot(rig)
    enable(rig, N, mode=C.MODE_CSV)
    vmax = int(C.MAX_SPEED_REV_S * C.COUNTS_PER_REV)
    assert sdo_write(rig, N, 0x60FF, 0, vmax + 40_000, 4) is None
    rig.run_for(1_000_000)
    assert rig.drives[N].velocity_counts_s == pytest.approx(vmax)
    sw = statusword(rig, N)
    assert sw & 0x0800 and not sw & 0x0400
    assert sdo_write(rig, N, 0x60FF, 0, vmax, 4) is None
    rig.run_for(200_000)
    assert statusword(rig, N) & 0x0C00 == 0x0400


def test_heartbeat_loss_faults_with_emcy_and_quick_stop(rig):
    boot(rig)
    assert sdo_write(rig, N, 0x1016, 1, (C.NODE_CONTROLLER << 16) | 100, 4) is None
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x60FF, 0, 100_000, 4) is None
    for _ in range(10):                                          # master heartbeats for 0.5 s
        rig.can_send(C.COB_HEARTBEAT + C.NODE_CONTROLLER, b"\x05")
        rig.run_for(50_000)
    assert rig.drives[N].state == State.OPERATION_ENABLED
    drain(rig)
    t_last = rig.now_us() - 50_000
    rig.run_for(60_000)                                          # > 100 ms since the last heartbeat
    frames = drain(rig)
    em = _emcy(frames, N)
    assert em and em[0][0] == ERR_HEARTBEAT and em[0][1] & 0x11 == 0x11
    t_fault = rig.drives[N].emcy_sent[-1][0]
    assert 100_000 <= t_fault - t_last <= 101_000
    assert rig.drives[N].state in (State.FAULT_REACTION_ACTIVE, State.FAULT)
    rig.run_for(200_000)
    assert rig.drives[N].velocity_counts_s == 0.0               # fault reaction = quick-stop ramp
    assert rig.drives[N].state == State.FAULT
    assert rig.drives[N].nmt == "PRE-OPERATIONAL"               # 0x1029:1 = 0
    assert sdo_read(rig, N, 0x603F) == ERR_HEARTBEAT
    controlword(rig, N, 0x80)                                   # fault reset
    assert statusword(rig, N) & 0x4F == 0x40
    assert _emcy(drain(rig), N)[-1][0] == 0x0000                # error reset EMCY
    assert sdo_read(rig, N, 0x1003, 1) == ERR_HEARTBEAT         # kept in the error history


def test_power_loss_while_enabled_is_an_undervoltage_fault(rig):
    boot(rig)
    enable(rig, N)
    rig.gpio_write(C.DRIVE_ENABLE, 0)
    rig.run_for(1000)
    assert statusword(rig, N) & 0x4F == 0x08
    assert _emcy(drain(rig), N)[0][0] == ERR_UNDERVOLTAGE


def test_driving_into_the_hard_stop_stalls_and_faults():
    cfg = RigConfig(seed=3)
    cfg.axis_x.initial_mm = 640.0
    rig = Rig(cfg)
    boot(rig)
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x60FF, 0, int(20 * CPM), 4) is None   # 20 mm/s towards the far end
    rig.run_for(2_000_000)
    ax = rig.axes["x"]
    assert ax.position_mm == pytest.approx(ax.config.travel_mm + ax.config.stop_margin_mm)
    assert rig.drives[N].state == State.FAULT
    assert ERR_MOTOR_BLOCKED in [c for _t, c in rig.drives[N].emcy_sent]


def _home(rig, method, seek_mm_s=20.0):
    boot(rig)
    assert sdo_write(rig, N, 0x6099, 1, int(seek_mm_s * CPM), 4) is None
    assert sdo_write(rig, N, 0x6098, 0, method, 1) is None
    assert sdo_write(rig, N, 0x607C, 0, 1000, 4) is None          # home offset
    enable(rig, N, mode=C.MODE_HOMING)
    controlword(rig, N, 0x1F)                                   # start homing
    for _ in range(200):
        rig.run_for(100_000)
        sw = statusword(rig, N)
        if sw & 0x3400 in (0x1400, 0x2000, 0x2400):
            break
    return sw


def test_homing_method_17_on_the_limit_switch():
    rig = Rig(RigConfig(seed=4))
    sw = _home(rig, 17)
    assert sw & 0x3400 == 0x1400                                 # attained + target reached
    sws = rig.switches["x"]
    rel = sws.trip_point_mm + sws.config.hysteresis_mm
    # position actual = home offset where the switch released (plus the input filter's lag)
    pos = sdo_read(rig, N, 0x6064, signed=True)
    x = rig.axes["x"].position_mm
    assert pos - 1000 == pytest.approx((x - rel) * CPM, abs=0.02 * CPM)
    assert not rig.gpio_read(C.LIMIT_X)


def test_homing_method_18_finds_no_switch_at_the_far_end():
    rig = Rig(RigConfig(seed=4))
    sw = _home(rig, 18, seek_mm_s=100.0)
    assert sw & 0x2000                                           # homing error
    assert rig.axes["x"].position_mm > 600.0


@pytest.mark.parametrize("option,sw_mask,sw_want", [(1, 0x4F, 0x0F), (3, 0x6F, 0x07), (2, 0x4F, 0x40)])
def test_nmt_leaving_operational_while_enabled_applies_0x6007(rig, option, sw_mask, sw_want):
    boot(rig)
    assert sdo_write(rig, N, 0x6007, 0, option, 2) is None
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x60FF, 0, 100_000, 4) is None
    rig.run_for(200_000)
    nmt(rig, 0x80, N)                                           # to pre-operational
    rig.run_for(1000)
    assert statusword(rig, N) & sw_mask == sw_want
    codes = [c for _t, c in rig.drives[N].emcy_sent]
    assert (ERR_COMMUNICATION in codes) == (option == 1)
    rig.run_for(100_000)                                        # ramps done
    assert rig.drives[N].velocity_counts_s == 0.0
    assert statusword(rig, N) & 0x4F == (0x08 if option == 1 else 0x40)


@pytest.mark.parametrize("cs", [0x81, 0x82])
def test_nmt_reset_restores_the_communication_defaults(rig, cs):
    """A drive reset by NMT (reset node 0x81 / communication 0x82, broadcast) is back as
    a CiA 402 drive boots: heartbeat producer 0, its own PDO mapping and COB-IDs, no
    heartbeat consumer, pre-operational, a boot-up message; a running axis stops
    (reset node: the application restarts; reset communication: 0x6007)."""
    boot(rig)
    assert sdo_write(rig, N, 0x1017, 0, 100, 2) is None
    assert sdo_write(rig, N, 0x1016, 1, (0x10 << 16) | 300, 4) is None
    cob = sdo_read(rig, N, 0x1801, 1)
    defaults = {(k, s): sdo_read(rig, N, k, s) for k in (0x1A00, 0x1A01, 0x1600) for s in (0, 1)}
    assert sdo_write(rig, N, 0x1801, 1, cob | 0x80000000, 4) is None   # CiA 301 order
    assert sdo_write(rig, N, 0x1A01, 0, 0, 1) is None           # TPDO2: only velocity actual
    assert sdo_write(rig, N, 0x1A01, 1, 0x606C0020, 4) is None
    assert sdo_write(rig, N, 0x1A01, 0, 1, 1) is None
    assert sdo_write(rig, N, 0x1801, 1, 0x2A0 + N, 4) is None   # and another COB-ID
    enable(rig, N, mode=C.MODE_PV)
    assert sdo_write(rig, N, 0x60FF, 0, 100_000, 4) is None
    rig.run_for(200_000)
    assert rig.drives[N].velocity_counts_s > 0
    drain(rig)
    nmt(rig, cs, 0)                                             # 000#8100 / 000#8200
    rig.run_for(rig.config.drive.boot_us + 2000)
    got = drain(rig)
    assert (0x701, b"\x00") in got                              # boot-up
    assert sdo_read(rig, N, 0x1017) == 0                        # heartbeat producer off
    assert sdo_read(rig, N, 0x1016, 1) == 0                     # consumer off
    assert {(k, s): sdo_read(rig, N, k, s) for k in (0x1A00, 0x1A01, 0x1600) for s in (0, 1)} == defaults
    assert sdo_read(rig, N, 0x1801, 1) == cob
    rig.run_for(300_000)
    assert not [1 for cid, d in drain(rig) if cid == 0x701 and d != b"\x00"]  # no heartbeat
    assert not [1 for cid, _ in sync(rig, 3) if cid in (0x181, 0x281)]        # pre-operational
    assert rig.drives[N].velocity_counts_s == 0.0
    assert statusword(rig, N) & 0x6F != 0x27                    # not operation enabled
