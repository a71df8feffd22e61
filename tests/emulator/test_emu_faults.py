"""Every fault mode switches on (and off) at its virtual time, seen through the contract's interface."""

import pytest

from gard_emulator import contract as C
from gard_emulator.drive import ERR_MOTOR_BLOCKED
from gard_emulator.faults import (AdcDisconnected, AdcDoutLow, AdcSaturated, AdcStuck, AxisJam, CanCorrupt, CanDelay, CanDrop,
                             DriverFault, DriverSilent, HostLinkLoss, LimitStuck, TickOverrun)


def _frames_by_time(rig):
    log = []
    rig.bus.add_monitor(lambda t, cid, data, who: log.append((t, cid, data)))
    return log


def test_can_drop_starts_and_stops_on_time(booted_master):
    rig, m = booted_master
    log = _frames_by_time(rig)
    t0 = rig.now_us() + 10_000
    rig.faults.at(t0, CanDrop(cob_ids=[0x181]), until_us=t0 + 20_000)
    rig.run_for(40_000)
    t181 = [t for t, cid, _ in log if cid == 0x181]
    assert any(t < t0 for t in t181) and any(t > t0 + 20_000 for t in t181)
    assert not [t for t in t181 if t0 + 200 < t < t0 + 20_000]          # one may be on the wire at t0
    assert [e[1] for e in rig.faults.log] == ["start", "stop"] and rig.faults.log[0][0] == t0


def test_can_delay_holds_matching_frames(booted_master):
    rig, m = booted_master
    log = _frames_by_time(rig)
    t0 = rig.now_us()
    rig.faults.at(t0, CanDelay(3000, cob_ids=[0x182]))
    rig.run_for(20_000)
    late = [t for t, cid, _ in log if cid == 0x182]
    assert not [t for t in late if t0 + 200 < t < t0 + 3000]          # nothing gets through for 3 ms
    assert len([t for t in late if t >= t0 + 3000]) >= 16              # then one per SYNC again, 3 ms late


def test_can_payload_corruption_reaches_the_master(booted_master):
    rig, m = booted_master
    m.command_mm_s["x"] = 5.0
    rig.run_for(100_000)
    assert m.velocity_counts["x"] == 10_000
    rig.faults.at(rig.now_us(), CanCorrupt(cob_ids=[0x281]))
    rig.run_for(5_000)
    assert m.velocity_counts["x"] != 10_000
    assert rig.drives[1].velocity_actual() == 10_000


def test_can_crc_errors_drive_a_node_bus_off(booted_master):
    rig, m = booted_master
    t0 = rig.now_us() + 1000
    rig.faults.at(t0, CanCorrupt(cob_ids=[0x182], mode="crc"))
    rig.run_until(t0 - 10)
    assert not rig.drives[2].port.bus_off and rig.bus.error_frames == 0
    seen = []
    rig.clock.call_every(50, lambda: seen.append(rig.drives[2].port.bus_off))
    rig.run_for(20_000)
    assert rig.bus.error_frames >= 32 and any(seen)


def test_driver_silent_then_its_heartbeat_consumer_faults_it(booted_master):
    rig, m = booted_master
    log = _frames_by_time(rig)
    t0 = rig.now_us() + 5000
    rig.faults.at(t0, DriverSilent(1), until_us=t0 + 500_000)
    rig.run_for(400_000)
    from_node1 = {0x081, 0x181, 0x281, 0x581, 0x701}
    assert not [t for t, cid, _ in log if t > t0 + 200 and cid in from_node1]
    assert rig.drives[1].state.name == "FAULT"               # master heartbeat unheard for > 300 ms
    rig.run_for(200_000)
    assert [t for t, cid, _ in log if t > t0 + 500_000 and cid in from_node1]


def test_driver_fault_sends_emcy_at_its_time(booted_master):
    rig, m = booted_master
    t0 = rig.now_us() + 7_000
    rig.faults.at(t0, DriverFault(2, 0x4310))
    rig.run_until(t0 - 1)
    assert not m.emcy
    rig.run_for(2000)
    assert m.emcy and m.emcy[0][1:] == (2, 0x4310) and t0 <= m.emcy[0][0] <= t0 + 1000
    rig.run_for(300_000)
    assert m.statusword[2] & 0x6F == 0x27                  # the test master reset the fault


def test_persistent_driver_fault_survives_reset_until_cleared(booted_master):
    rig, m = booted_master
    t0 = rig.now_us()
    rig.faults.at(t0, DriverFault(1, 0x2310, persistent=True), until_us=t0 + 200_000)
    rig.run_for(150_000)
    assert m.statusword[1] & 0x4F == 0x08
    rig.run_for(150_000)
    assert m.statusword[1] & 0x6F == 0x27


def test_adc_stuck_saturated_and_disconnected(booted_master):
    rig, m = booted_master
    rig.run_for(300_000)                                       # calibration done, data flowing
    t0 = rig.now_us()
    rig.faults.at(t0, AdcStuck("x"))
    rig.faults.at(t0, AdcSaturated("y"))
    rig.faults.at(t0, AdcDisconnected("z"))
    nz = len(m.adc_codes["z"])
    ny = len(m.adc_codes["y"])
    nx = len(m.adc_codes["x"])
    rig.run_for(200_000)
    xs = m.adc_codes["x"][nx + 1:]
    assert len(xs) > 10 and len(set(xs)) == 1
    assert m.adc_codes["y"][ny + 1:] and set(m.adc_codes["y"][ny + 1:]) == {0x7FFFFF}
    assert len(m.adc_codes["z"]) == nz                          # DRDY never low
    assert all(rig.gpio_read(C.ADC_Z_DOUT) == 1 for _ in range(3))


def test_adc_dout_shorted_low(booted_master):
    rig, m = booted_master
    rig.run_for(300_000)
    t0 = rig.now_us() + 3000
    rig.faults.at(t0, AdcDoutLow("x"))
    rig.run_until(t0 - 1)
    m.read_word("x")
    assert rig.gpio_read(C.ADC_X_DOUT) == 1                             # 25th clock: high
    rig.run_until(t0)
    assert m.read_word("x") == 0 and rig.gpio_read(C.ADC_X_DOUT) == 0   # still low after the 25th


def test_limit_switch_stuck(rig):
    assert rig.gpio_read(C.LIMIT_X) == 0
    rig.faults.at(1000, LimitStuck("x", closed=True), until_us=2000)
    rig.faults.at(3000, LimitStuck("y", closed=False))
    rig.run_until(999)
    assert rig.gpio_read(C.LIMIT_X) == 0
    rig.run_until(1000)
    assert rig.gpio_read(C.LIMIT_X) == 1
    rig.run_until(2000)
    assert rig.gpio_read(C.LIMIT_X) == 0
    assert rig.switches["y"].fault is None
    rig.run_until(3000)
    assert rig.switches["y"].fault == "stuck_open" and rig.gpio_read(C.LIMIT_Y) == 0


def test_tick_overrun_delays_and_loses_ticks(rig):
    times = []
    rig.set_tick(lambda: times.append(rig.now_us()))
    rig.faults.at(10_500, TickOverrun(1500), until_us=20_500)
    rig.run_until(30_000)
    before = [t for t in times if t <= 10_000]
    during = [t for t in times if 10_500 < t <= 20_500]
    after = [t for t in times if t > 21_500]
    assert before == list(range(1000, 10_001, 1000))
    assert during and all(t % 1000 == 500 for t in during)   # every tick 1.5 ms late
    assert rig.ticks_missed > 0                               # a tick due while one waits is lost
    assert after == list(range(22_000, 30_001, 1000))


def test_host_link_loss(rig):
    rig.faults.at(1000, HostLinkLoss(), until_us=2000)
    rig.host_write(b"before")
    rig.run_until(1500)
    rig.host_write(b"lost")
    rig.hostlink.host_write(b"lost too")
    rig.run_until(2500)
    rig.host_write(b"after")
    rig.run_until(3000)
    assert rig.hostlink.host_read() == b"beforeafter"
    assert rig.host_read() == b""
    assert rig.hostlink.lost_bytes == len(b"lost") + len(b"lost too")


def test_axis_jam_makes_the_drive_fault_motor_blocked(booted_master):
    rig, m = booted_master
    m.command_mm_s["y"] = 10.0
    t0 = rig.now_us() + 50_000
    rig.faults.at(t0, AxisJam("y"))
    rig.run_until(t0)
    y_jam = rig.position_mm()[1]
    rig.run_for(500_000)
    assert rig.position_mm()[1] == pytest.approx(y_jam, abs=1e-9)
    assert any(code == ERR_MOTOR_BLOCKED for _t, node, code in m.emcy if node == 2)
