"""One test per fault of emulator/faults.py, injected through the rig's FaultInjector while the
device is moving (a straight move at 100 mm/s after boot and homing).

For each: the fault is detected and named (dev.faults), the protective stop (state
PROTECTIVE_STOP, targets 0, DRIVE_ENABLE low, controlword quick stop / disable voltage, and the
RPDO1 frames on the wire) comes within 2 ticks of the tick whose telemetry first shows the fault,
the end-effector stays inside the soft limits, nothing moves until an explicit reset, a reset is
refused while the cause persists (where the firmware can observe the cause) and works once it is
removed. Latencies are printed in the terminal summary ("HIL protective-stop latency").

Firmware behaviour checked against docs/firmware.md (fault table, "After a reset") and
firmware/src/gard_fw.c, safety.c, cia402.c.
"""
import numpy as np
import pytest

from gard_emulator import contract
from gard_emulator.faults import (AdcDisconnected, AdcDoutLow, AdcSaturated, AdcStuck, AxisJam, CanCorrupt, CanDelay,
                             CanDrop, DriverFault, DriverSilent, HostLinkLoss, LimitStuck, TickOverrun)
from hil_helpers import (CIA402, GARD_OK, SOFT_MAX, assert_protective_stop,
                         assert_redetected_after_reset, assert_reset_recovers, assert_reset_refused,
                         assert_standstill, assert_stays_stopped, assert_within_soft_limits, boot)
from pygard.errors import GardStateError
from pygard.sim.hil import EmulatedDevice

TPDO1_X = contract.COB_TPDO1 + contract.NODE_X
TPDO1_Y = contract.COB_TPDO1 + contract.NODE_Y
TPDO2_X = contract.COB_TPDO2 + contract.NODE_X
TPDO2_Y = contract.COB_TPDO2 + contract.NODE_Y
RPDO1_X = contract.COB_RPDO1 + contract.NODE_X
RPDO1_Y = contract.COB_RPDO1 + contract.NODE_Y

MOVE_TO = (300.0, 250.0)
MOVE_SPEED = 100.0


@pytest.fixture
def moving(device_factory, request):
    """Booted, homed, and 0.2 s into a 100 mm/s diagonal move from the pull-off point.
    Indirect parameter "mcu": the firmware configured as the STM32 port runs it."""
    config = EmulatedDevice.MCU_CONFIG if getattr(request, "param", None) == "mcu" else None
    dev = boot(device_factory(seed=1, config=config))
    dev.move_to(*MOVE_TO, speed_mm_s=MOVE_SPEED, wait_s=None)
    dev.run_for(0.2)
    assert dev.state == "running" and np.hypot(*dev.rig.velocity_mm_s()) > 0.9 * MOVE_SPEED
    return dev


def inject(dev, fault, window_s, lead_s=0.05, until_s=None):
    """Schedule ``fault`` ``lead_s`` from now (through the rig's FaultInjector), record
    ``lead_s + window_s``; returns (telemetry, injection time)."""
    t = dev.now_us + int(lead_s * 1e6)
    until = None if until_s is None else t + int(until_s * 1e6)
    dev.rig.faults.at(t, fault, until_us=until)
    tel = dev.rec(lead_s + window_s)
    assert any(e[0] == t and e[1] == "start" for e in dev.rig.faults.log)
    return tel, t


def settled(tel, k_after_ms=60):
    """Telemetry from ``k_after_ms`` after the stop (the coast of a non-backdrivable screw is a few ms)."""
    k = tel.any_fault_tick()
    return tel.tail(k + k_after_ms)


# --------------------------------------------------------------------------- CAN: drop
def test_can_drop_tpdo1_drive_comm(moving):
    dev = moving
    f = CanDrop(cob_ids=[TPDO1_X])
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "DRIVE_COMM", t, "can_drop_tpdo1", max_detect_ms=7.0)
    assert dev.first_fault == "drive_comm"
    assert f.hits > 0
    assert_standstill(settled(tel), "TPDO1 lost")
    assert_stays_stopped(dev, 0.5, "TPDO1 still lost")
    dev.rig.faults.clear(f)
    assert_stays_stopped(dev, 0.3, "TPDO1 back, no reset yet")
    # DRIVE_COMM: full reconfiguration, position reference lost -> homing again
    assert_reset_recovers(dev, rehome=True, what="after TPDO1 loss")


def test_can_drop_tpdo1_reset_refused_while_lost(moving):
    dev = moving
    tel, t = inject(dev, CanDrop(cob_ids=[TPDO1_X]), 0.1)
    assert "DRIVE_COMM" in dev.fault_names
    assert_reset_refused(dev, "TPDO1 still lost", pending_ok=True)


def test_can_drop_tpdo2_detected(moving):
    dev = moving
    tel, t = inject(dev, CanDrop(cob_ids=[TPDO2_Y]), 0.3)
    assert_protective_stop(dev, tel, "DRIVE_COMM", t, "can_drop_tpdo2", max_detect_ms=7.0)


def test_can_drop_rpdo1_following(device_factory):
    """RPDO1 lost on the way to drive 1: the drive keeps its last target. The firmware cannot see
    its own frames vanish (the sender believes they went); the encoder-vs-command check finds it
    when the command changes (the move brakes), and the relay, the channel that works without CAN,
    stops the axis."""
    dev = boot(device_factory(seed=1))
    dev.move_to(80.0, 60.0, speed_mm_s=MOVE_SPEED, wait_s=None)
    dev.run_for(0.2)
    f = CanDrop(cob_ids=[RPDO1_X])
    tel, t = inject(dev, f, 1.0)
    assert_protective_stop(dev, tel, "FOLLOWING", t, "can_drop_rpdo1")
    assert dev.first_fault == "following"
    k = tel.any_fault_tick()
    # the drive kept the old target: the axis overran the commanded ramp when it was caught
    assert abs(tel.true_vel_mm_s[k, 0]) > 10.0
    assert_standstill(settled(tel), "RPDO lost")
    assert_stays_stopped(dev, 0.3, "RPDO still lost")
    dev.rig.faults.clear(f)
    assert_reset_recovers(dev, rehome=False, what="after RPDO loss")


def test_can_drop_rpdo1_near_soft_limit_stays_inside(device_factory):
    dev = boot(device_factory(seed=1))
    dev.move_to(560.0, 300.0, speed_mm_s=160.0)
    dev.move_to(SOFT_MAX[0], 300.0, speed_mm_s=160.0, wait_s=None)
    tel, t = inject(dev, CanDrop(cob_ids=[RPDO1_X]), 1.2, lead_s=0.3)
    assert dev.state == "protective_stop"
    assert_within_soft_limits(tel, "RPDO lost near the +x soft limit")


# --------------------------------------------------------------------------- CAN: delay
def test_can_delay_tpdo1_beyond_timeout(moving):
    dev = moving
    f = CanDelay(10_000, cob_ids=[TPDO1_Y])
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "DRIVE_COMM", t, "can_delay_tpdo1_10ms", max_detect_ms=7.0)
    assert_standstill(settled(tel), "TPDO1 late")
    assert_stays_stopped(dev, 0.3, "TPDO1 still late")
    dev.rig.faults.clear(f)
    dev.run_for(0.05)
    assert_reset_recovers(dev, rehome=True, what="after TPDO1 delay")


def test_can_delay_tpdo_one_tick_is_tolerated(moving):
    """All TPDOs 800 us late: each arrives after the next tick has begun, so the firmware reads
    none in one tick and two in the next. Documented as tolerated (encoder velocity over the
    number of TPDOs received; 5 ms TPDO timeout): no fault, the move goes on at its speed."""
    dev = moving
    f = CanDelay(800, cob_ids=[TPDO1_X, TPDO1_Y, TPDO2_X, TPDO2_Y])
    p0 = dev.true_pos()
    tel, t = inject(dev, f, 0.5)
    assert f.hits > 1500
    assert dev.state == "running" and not dev.fault_names, dev.faults
    travelled = np.hypot(*(dev.true_pos() - p0))
    assert travelled == pytest.approx(MOVE_SPEED * 0.55, rel=0.02)


# --------------------------------------------------------------------------- CAN: corrupt
def test_can_corrupt_tpdo1_payload(moving):
    """Every TPDO1 of drive 1 arrives with one payload bit flipped (a faulty node: the CRC is
    valid). The firmware cannot know; it must not act on nonsense: a flipped statusword bit
    reads as 'drive left Operation Enabled' -> DRIVE_FAULT."""
    dev = moving
    f = CanCorrupt(cob_ids=[TPDO1_X])
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "DRIVE_FAULT", t, "can_corrupt_tpdo1", max_detect_ms=20.0)
    assert_standstill(settled(tel), "TPDO1 corrupted")
    assert_stays_stopped(dev, 0.3, "TPDO1 still corrupted")
    dev.rig.faults.clear(f)
    dev.run_for(0.05)
    assert_reset_recovers(dev, rehome=False, what="after TPDO1 corruption")


def test_can_corrupt_rpdo1_payload(moving):
    """Every RPDO1 to drive 2 arrives with a bit flipped: the drive leaves Operation Enabled
    (controlword) or is told a wrong target; the statusword shows it -> DRIVE_FAULT."""
    dev = moving
    f = CanCorrupt(cob_ids=[RPDO1_Y])
    tel, t = inject(dev, f, 0.3)
    # the wire carries the corrupted frames themselves: check the firmware's side only
    assert_protective_stop(dev, tel, "DRIVE_FAULT", t, "can_corrupt_rpdo1", max_detect_ms=20.0,
                           check_wire=False)
    assert_standstill(settled(tel), "RPDO1 corrupted")
    dev.rig.faults.clear(f)
    dev.run_for(0.05)
    assert_reset_recovers(dev, rehome=False, what="after RPDO1 corruption")


def test_can_crc_errors_bus_off(moving):
    """Every RPDO1 the controller sends is destroyed by a CRC error and retransmitted: its
    transmit error counter climbs to bus-off -> CAN_BUS_OFF (can_status)."""
    dev = moving
    f = CanCorrupt(cob_ids=[RPDO1_X], mode="crc")
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "CAN_BUS_OFF", t, "can_crc_bus_off", max_detect_ms=10.0)
    assert dev.first_fault == "can_bus_off"
    assert f.hits >= 32
    assert_standstill(settled(tel), "bus-off")
    # the controller recovers from bus-off by itself (128 x 11 recessive bits), so at reset time the
    # cause is not visible: the reset is accepted and the next RPDO drives it bus-off again, before
    # any motion
    assert_redetected_after_reset(dev, "CAN_BUS_OFF", what="CRC errors persist")


def test_can_short_bus_off_recovers(moving):
    """A 50 ms burst of CRC errors (bus-off, recovered): after it, a reset brings the device back
    through the full drive configuration and homing."""
    dev = moving
    tel, t = inject(dev, CanCorrupt(cob_ids=[RPDO1_X], mode="crc"), 0.1, until_s=0.05)
    assert_protective_stop(dev, tel, "CAN_BUS_OFF", t, "can_crc_bus_off_50ms", max_detect_ms=10.0)
    assert_stays_stopped(dev, 0.2, "bus recovered, no reset yet")
    assert_reset_recovers(dev, rehome=True, what="after a short bus-off")


def test_can_long_outage_recovers_with_one_reset(moving):
    dev = moving
    tel, t = inject(dev, CanCorrupt(cob_ids=[RPDO1_X], mode="crc"), 0.5, until_s=0.4)
    assert dev.state == "protective_stop" and "CAN_BUS_OFF" in dev.fault_names
    assert_reset_recovers(dev, rehome=True, what="after a 0.4 s bus-off")


def test_can_outage_recovers_after_a_reset_during_it(moving):
    dev = moving
    f = CanCorrupt(cob_ids=[RPDO1_X], mode="crc")
    inject(dev, f, 0.15)
    assert_redetected_after_reset(dev, "CAN_BUS_OFF", what="CRC errors persist")
    dev.rig.faults.clear(f)
    dev.run_for(0.1)
    for _ in range(3):
        assert dev.try_reset_fault() == GARD_OK
        dev.run_for(1.5)
        if dev.state != "protective_stop":
            break
    assert dev.state in ("homing", "ready"), f"stuck after 3 resets: {dev.state} {dev.faults}"


# --------------------------------------------------------------------------- drivers
def test_driver_silent(moving):
    dev = moving
    f = DriverSilent(contract.NODE_X)
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "DRIVE_COMM", t, "driver_silent", max_detect_ms=7.0)
    assert dev.first_fault == "drive_comm"
    assert_standstill(settled(tel), "driver silent")
    # heartbeat missing: the documented persisting cause of DRIVE_COMM
    assert_reset_refused(dev, "driver still silent")
    dev.rig.faults.clear(f)
    assert_stays_stopped(dev, 0.3, "driver back, no reset yet")


def test_driver_silent_recovers_with_one_reset(moving):
    dev = moving
    f = DriverSilent(contract.NODE_X)
    tel, t = inject(dev, f, 0.5)
    dev.rig.faults.clear(f)
    dev.run_for(0.3)
    assert_reset_recovers(dev, rehome=True, what="driver back")


def test_driver_fault(moving):
    dev = moving
    f = DriverFault(contract.NODE_Y)        # overcurrent 0x2310, cleared by a fault reset
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "DRIVE_FAULT", t, "driver_fault", max_detect_ms=2.0)
    assert dev.first_fault == "drive_fault"
    k = tel.any_fault_tick()
    assert tel.drive_state[k, 1] in (CIA402["fault_reaction"], CIA402["fault"])
    assert_standstill(settled(tel), "driver fault")
    assert_stays_stopped(dev, 0.3, "driver fault, no reset yet")
    # the drive's fault is cleared by the firmware's fault-reset edge; homing is kept
    seen = assert_reset_recovers(dev, rehome=False, what="after a drive fault")
    assert "homing" not in seen


def test_driver_fault_persistent_reset_refused(moving):
    dev = moving
    f = DriverFault(contract.NODE_Y, persistent=True)
    tel, t = inject(dev, f, 0.2)
    assert_protective_stop(dev, tel, "DRIVE_FAULT", t, "driver_fault_persistent", max_detect_ms=2.0)
    # the reset goes pending (relay closed with the drives disabled, one fault-reset edge) and
    # is refused by the firmware after reset_timeout_us (500 ms): still stopped, relay open again
    tel2 = assert_reset_refused(dev, "drive fault persists", pending_ok=True)
    assert np.any(tel2.controlword[:, 1] == 0x0080), "no fault-reset edge sent to the faulted drive"
    assert tel2.drive_state[-1, 1] == CIA402["fault"], "the drive's fault should persist"
    dev.rig.faults.clear(f)
    assert_reset_recovers(dev, rehome=False, what="drive fault cleared")


# --------------------------------------------------------------------------- ADCs
@pytest.mark.parametrize("fault, name, detect_ms", [
    (lambda: AdcStuck("x"), "FORCE_SENSOR", 1300.0),          # 100 identical codes at 80 SPS
    (lambda: AdcSaturated("y"), "FORCE_SATURATED", 14.0),     # next conversion
    (lambda: AdcDisconnected("z"), "FORCE_STALE", 31.0),       # no sample for 30 ms
    (lambda: AdcDoutLow("x"), "FORCE_SENSOR", 14.0),          # DOUT still low after the 25th SCLK
], ids=["adc_stuck", "adc_saturated", "adc_disconnected", "adc_dout_low"])
@pytest.mark.parametrize("moving", ["host", "mcu"], indirect=True)  # mcu: one ADC word a tick
def test_adc_fault(moving, fault, name, detect_ms):
    dev = moving
    f = fault()
    tel, t = inject(dev, f, detect_ms / 1000.0 + 0.2)
    mcu = "_mcu" if dev.cfg.adc.words_per_poll == 1 else ""
    assert_protective_stop(dev, tel, name, t, f"adc_{f.channel}_{f.kind}{mcu}", max_detect_ms=detect_ms)
    if f.kind == "disconnected":
        dev.run_for(0.1)
        assert "FORCE_SENSOR" in dev.fault_names     # and the driver's no-DRDY timeout names the chip
    assert_standstill(settled(tel), f.name)
    assert_reset_refused(dev, f"{f.name} persists")
    dev.rig.faults.clear(f)
    assert_stays_stopped(dev, 0.2, f"{f.name} removed, no reset yet")
    # DOUT shorted low: the 25-SCLK reads every tick made the chip start offset calibrations
    # (26+ clocks per conversion); give it a conversion cycle after the calibration (~103 ms)
    dev.run_for(0.3)
    seen = assert_reset_recovers(dev, rehome=False, what=f"{f.name} cleared")
    if name == "FORCE_SENSOR" or f.kind == "disconnected":
        assert "calibrating" in seen, f"an ADC error must restart calibration, went through {seen}"


# --------------------------------------------------------------------------- limit switches
def test_limit_switch_stuck_closed_while_homed(moving):
    dev = moving
    f = LimitStuck("x", closed=True)
    tel, t = inject(dev, f, 0.2)
    assert_protective_stop(dev, tel, "LIMIT_SWITCH", t, "limit_stuck_closed_homed", max_detect_ms=7.0)
    assert dev.first_fault == "limit_switch"
    assert_standstill(settled(tel), "switch stuck closed")
    assert_stays_stopped(dev, 0.3, "switch stuck, no reset")
    dev.rig.faults.clear(f)
    dev.run_for(0.05)
    # the position reference is not trusted: homing again, and no mode before it
    assert_reset_recovers(dev, rehome=True, what="switch released")


def test_limit_switch_stuck_closed_reset_refused(moving):
    dev = moving
    inject(dev, LimitStuck("x", closed=True), 0.1)
    assert "LIMIT_SWITCH" in dev.fault_names
    assert_reset_refused(dev, "switch still engaged", pending_ok=True)


def test_limit_switch_stuck_open_while_homed_is_harmless(moving):
    """Stuck open while homed: the switch is only consulted when engaged (LIMIT_SWITCH) or while
    homing, so the move must go on undisturbed (no false stop); homing with it is in
    test_hil_homing.py."""
    dev = moving
    p0 = dev.true_pos()
    tel, t = inject(dev, LimitStuck("y", closed=False), 0.3)
    assert dev.state == "running" and not dev.fault_names
    assert np.hypot(*(dev.true_pos() - p0)) == pytest.approx(MOVE_SPEED * 0.35, rel=0.02)


# --------------------------------------------------------------------------- tick timing
def test_tick_overrun_tick_missed(moving):
    """Each tick called 2 ms late: the ticks due meanwhile are lost (the timer's single pending
    flag), the first gap is 3 ms > max_tick_gap_us 2.5 ms -> TICK_MISSED, stop in that tick."""
    dev = moving
    f = TickOverrun(2000)
    tel, t = inject(dev, f, 0.2, until_s=0.05)
    assert_protective_stop(dev, tel, "TICK_MISSED", t, "tick_overrun_2ms", max_detect_ms=4.0)
    assert dev.first_fault == "tick_missed"
    assert dev.rig.ticks_missed > 0
    k = tel.any_fault_tick()
    assert tel.tick_gap_us[k] > 2500
    assert_standstill(settled(tel), "ticks late")
    assert_stays_stopped(dev, 0.3, "no reset")
    assert_reset_recovers(dev, rehome=False, what="ticks on time again")


def test_tick_rate_halved_is_a_timing_fault(moving):
    dev = moving
    tel, t = inject(dev, TickOverrun(1500), 0.3)
    if dev.fault_names:
        assert dev.first_fault in ("tick_missed", "tick_overrun"), dev.faults
    else:
        pytest.fail("500 Hz control rate (half the configured 1 kHz) ran on with no fault")


def test_tick_overrun_reset_refused_while_late(moving):
    dev = moving
    inject(dev, TickOverrun(2000), 0.1)
    assert "TICK_MISSED" in dev.fault_names
    assert_reset_refused(dev, "ticks still late", pending_ok=True)


# --------------------------------------------------------------------------- host link
def test_host_link_loss_jog_dead_man(ready_device):
    """The PC reaches the firmware over CAN only (the HAL has no other host link): the link-loss
    detection it has is the jog dead man (HOST_LINK: jog not refreshed within jog_timeout_us
    250 ms). Here the PC refreshes the jog every 50 ms only while rig.pc_link_connected, and the
    link is cut by HostLinkLoss."""
    dev = ready_device
    rig = dev.rig
    refreshes = []

    def host():                                # the PC side, behind the emulated link
        if rig.pc_link_connected and dev.state in ("ready", "running"):
            dev.jog(30.0, 20.0)
            refreshes.append(rig.now_us())
    timer = rig.clock.call_every(50_000, host)
    t = dev.now_us + 300_000
    f = rig.faults.at(t, HostLinkLoss())
    tel = dev.rec(0.8)
    timer.cancel()
    assert refreshes and max(refreshes) < t and max(refreshes) > t - 60_000
    assert_protective_stop(dev, tel, "HOST_LINK", t, "host_link_loss_dead_man", max_detect_ms=252.0)
    assert dev.first_fault == "host_link"
    k = tel.any_fault_tick()
    assert (tel.t_us[k] - max(refreshes)) / 1000 == pytest.approx(250.0, abs=1.5)
    assert_standstill(settled(tel), "link lost")
    rig.faults.clear(f)
    assert_reset_recovers(dev, rehome=False, what="link back")


# --------------------------------------------------------------------------- axis jam
def test_axis_jam(moving):
    dev = moving
    f = AxisJam("x")
    tel, t = inject(dev, f, 0.3)
    assert_protective_stop(dev, tel, "FOLLOWING", t, "axis_jam", max_detect_ms=52.0)
    assert dev.first_fault == "following"
    assert_standstill(settled(tel), "jammed")
    assert_stays_stopped(dev, 0.3, "jammed, no reset")
    # a jam at rest is invisible (FOLLOWING persists only while an axis moves): the reset is
    # accepted, and the next motion finds it again before the axis can go anywhere
    assert dev.try_reset_fault() == GARD_OK
    dev.run_until(lambda d: d.state == "ready", 2.0)
    p0 = dev.true_pos()
    x, y = dev.telemetry.pos_mm[0], dev.telemetry.pos_mm[1]
    dev.move_to(x + 20.0, y, speed_mm_s=50.0, wait_s=None)
    tel2 = dev.rec(0.3)
    assert dev.state == "protective_stop" and "FOLLOWING" in dev.fault_names
    assert abs(dev.true_pos()[0] - p0[0]) == 0.0
    assert_within_soft_limits(tel2)
    dev.rig.faults.clear(f)
    assert_reset_recovers(dev, rehome=False, what="jam cleared")


# --------------------------------------------------------------------------- commands in the stop
def test_motion_commands_refused_in_protective_stop(moving):
    """Nothing moves until an explicit reset: every motion command is refused while stopped;
    halt, accepted in every state (the device can always be halted), changes nothing."""
    dev = moving
    inject(dev, DriverFault(contract.NODE_X), 0.1)
    assert dev.state == "protective_stop"
    for cmd in (lambda: dev.jog(10.0, 0.0), lambda: dev.move_to(100.0, 100.0), lambda: dev.home()):
        with pytest.raises(GardStateError):
            cmd()
    dev.halt()
    assert dev.state == "protective_stop" and "DRIVE_FAULT" in dev.fault_names
    assert_stays_stopped(dev, 0.3, "commands refused")
