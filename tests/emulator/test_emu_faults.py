"""Every fault mode switches on (and off) at its virtual time, seen through the contract's interface.

The bus faults are watched on the wire while the real master, the firmware (``booted_firmware``),
runs the drives; the ADC faults at the pins, read as the ADS1232 datasheet says
(emu_helpers.read_adc_word).  What the firmware makes of each fault is tests/hil/test_hil_faults.py.
"""

import struct

import pytest
from emu_helpers import adc_power_up, adc_words, boot, enable, read_adc_word, sdo_write, sync

from gard_emulator import contract as C
from gard_emulator.cia402 import State
from gard_emulator.drive import ERR_MOTOR_BLOCKED
from gard_emulator.faults import (AdcDisconnected, AdcDoutLow, AdcSaturated, AdcStuck, AxisJam, CanCorrupt,
                                  CanDelay, CanDrop, DriverFault, DriverSilent, HostLinkLoss, LimitStuck,
                                  TickOverrun)


def _frames_by_time(rig):
    log = []
    rig.bus.add_monitor(lambda t, cid, data, who: log.append((t, cid, data)))
    return log


def _emcys(log, node):
    """(time, error code) of every EMCY ``node`` put on the wire."""
    return [(t, struct.unpack_from("<H", d)[0]) for t, cid, d in log if cid == C.COB_EMCY + node]


def test_can_drop_starts_and_stops_on_time(booted_firmware):
    rig, _dev = booted_firmware
    log = _frames_by_time(rig)
    t0 = rig.now_us() + 10_000
    rig.faults.at(t0, CanDrop(cob_ids=[0x181]), until_us=t0 + 20_000)
    rig.run_for(40_000)
    t181 = [t for t, cid, _ in log if cid == 0x181]
    assert any(t < t0 for t in t181) and any(t > t0 + 20_000 for t in t181)
    assert not [t for t in t181 if t0 + 200 < t < t0 + 20_000]          # one may be on the wire at t0
    assert [e[1] for e in rig.faults.log] == ["start", "stop"] and rig.faults.log[0][0] == t0


def test_can_delay_holds_matching_frames(booted_firmware):
    rig, _dev = booted_firmware
    log = _frames_by_time(rig)
    t0 = rig.now_us()
    rig.faults.at(t0, CanDelay(3000, cob_ids=[0x182]))
    rig.run_for(20_000)
    late = [t for t, cid, _ in log if cid == 0x182]
    assert not [t for t in late if t0 + 200 < t < t0 + 3000]          # nothing gets through for 3 ms
    assert len([t for t in late if t >= t0 + 3000]) >= 16              # then one per SYNC again, 3 ms late


def test_can_payload_corruption_reaches_the_controller(booted_firmware):
    rig, _dev = booted_firmware
    log = _frames_by_time(rig)
    d = rig.drives[1]
    rig.run_for(20_000)
    at_rest = struct.pack("<Hi", d.statusword(), d.position_actual())
    assert [data for _t, cid, data in log if cid == 0x181][-5:] == [at_rest] * 5   # TPDO1: what the drive has
    t0 = rig.now_us()
    rig.faults.at(t0, CanCorrupt(cob_ids=[0x181]))
    rig.run_for(900)                                          # the first TPDO1 after t0, before any reaction
    first = [data for t, cid, data in log if cid == 0x181 and t > t0]
    assert len(first) == 1
    flipped = int.from_bytes(first[0], "little") ^ int.from_bytes(at_rest, "little")
    assert bin(flipped).count("1") == 1                      # one payload bit flipped on the wire
    assert struct.pack("<Hi", d.statusword(), d.position_actual()) == at_rest   # the drive itself is intact


def test_can_crc_errors_drive_a_node_bus_off(booted_firmware):
    rig, _dev = booted_firmware
    t0 = rig.now_us() + 1000
    rig.faults.at(t0, CanCorrupt(cob_ids=[0x182], mode="crc"))
    rig.run_until(t0 - 10)
    assert not rig.drives[2].port.bus_off and rig.bus.error_frames == 0
    seen = []
    rig.clock.call_every(50, lambda: seen.append(rig.drives[2].port.bus_off))
    rig.run_for(20_000)
    assert rig.bus.error_frames >= 32 and any(seen)


def test_driver_silent_then_its_heartbeat_consumer_faults_it(booted_firmware):
    rig, _dev = booted_firmware
    log = _frames_by_time(rig)
    t0 = rig.now_us() + 5000
    rig.faults.at(t0, DriverSilent(1), until_us=t0 + 500_000)
    rig.run_for(400_000)
    from_node1 = {0x081, 0x181, 0x281, 0x581, 0x701}
    assert not [t for t, cid, _ in log if t > t0 + 200 and cid in from_node1]
    assert rig.drives[1].state.name == "FAULT"               # the firmware's heartbeat unheard for > 300 ms
    rig.run_for(200_000)
    assert [t for t, cid, _ in log if t > t0 + 500_000 and cid in from_node1]


def test_driver_fault_sends_emcy_at_its_time(booted_firmware):
    rig, dev = booted_firmware
    log = _frames_by_time(rig)
    t0 = rig.now_us() + 7_000
    rig.faults.at(t0, DriverFault(2, 0x4310))
    rig.run_until(t0 - 1)
    assert not _emcys(log, 2)
    rig.run_for(2000)
    emcy = _emcys(log, 2)
    assert emcy and emcy[0][1] == 0x4310 and t0 <= emcy[0][0] <= t0 + 1000
    assert rig.drives[2].state == State.FAULT
    rig.run_for(100_000)
    dev.reset_fault()                                        # the firmware resets the drive's fault
    dev.wait_state("ready", timeout_s=2.0)
    assert rig.drives[2].state == State.OPERATION_ENABLED
    assert _emcys(log, 2)[-1][1] == 0x0000                  # error reset


def test_persistent_driver_fault_survives_reset_until_cleared(booted_firmware):
    rig, dev = booted_firmware
    log = _frames_by_time(rig)
    t0 = rig.now_us()
    rig.faults.at(t0, DriverFault(1, 0x2310, persistent=True), until_us=t0 + 1_000_000)
    rig.run_for(100_000)
    assert rig.drives[1].state == State.FAULT
    dev.try_reset_fault()            # one fault-reset edge to the drive; the firmware gives up after 500 ms
    rig.run_for(600_000)
    assert rig.drives[1].state == State.FAULT                # the cause is still there
    assert [code for _t, code in _emcys(log, 1)].count(0x2310) >= 2 and 0x0000 not in [
        code for _t, code in _emcys(log, 1)]                 # the edge was answered by the fault's EMCY again
    rig.run_until(t0 + 1_000_000)                            # the cause is gone
    dev.reset_fault()
    dev.wait_state("ready", timeout_s=2.0)
    assert rig.drives[1].state == State.OPERATION_ENABLED
    assert _emcys(log, 1)[-1][1] == 0x0000


def test_adc_stuck_saturated_and_disconnected(rig):
    adc_power_up(rig)
    adc_words(rig, 300_000)                                   # calibration done, data flowing
    t0 = rig.now_us()
    rig.faults.at(t0, AdcStuck("x"))
    rig.faults.at(t0, AdcSaturated("y"))
    rig.faults.at(t0, AdcDisconnected("z"))
    codes = adc_words(rig, 200_000)
    xs = codes["x"][1:]
    assert len(xs) > 10 and len(set(xs)) == 1
    assert codes["y"][1:] and set(codes["y"][1:]) == {0x7FFFFF}
    assert codes["z"] == []                                   # DRDY never low
    assert all(rig.gpio_read(C.ADC_Z_DOUT) == 1 for _ in range(3))


def test_adc_dout_shorted_low(rig):
    adc_power_up(rig)
    adc_words(rig, 300_000)
    t0 = rig.now_us() + 3000
    rig.faults.at(t0, AdcDoutLow("x"))
    rig.run_until(t0 - 1)
    read_adc_word(rig, "x")
    assert rig.gpio_read(C.ADC_X_DOUT) == 1                             # 25th clock: high
    rig.run_until(t0)
    assert read_adc_word(rig, "x") == 0 and rig.gpio_read(C.ADC_X_DOUT) == 0   # still low after the 25th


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


def test_host_link_loss_cuts_the_pc_bridge_both_ways():
    """The PC's link is the python-can channel bridged onto the bus: cut, nothing passes either way."""
    import can

    from gard_emulator import Rig, RigConfig
    channel = "gard-test-pc-link"
    rig = Rig(RigConfig(seed=1), python_can_channel=channel)
    pc = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    asked = []
    rig.bus.add_monitor(lambda t, cid, d, who: asked.append(t) if cid == 0x601 else None)
    request = can.Message(arbitration_id=0x601, data=bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0]), is_extended_id=False)

    def pc_asks(until_us):
        """The PC asks node 1 for 0x1000 every 10 ms until ``until_us``; the ids it received."""
        got = []
        while rig.now_us() < until_us:
            pc.send(request)
            rig.run_for(10_000)
            while (m := pc.recv(0)) is not None:
                got.append(m.arbitration_id)
        return got
    try:
        rig.run_until(rig.config.drive.boot_us + 1000)
        rig.faults.at(100_000, HostLinkLoss(), until_us=200_000)
        before = pc_asks(95_000)
        n_before = len(asked)
        rig.run_until(100_000)
        assert not rig.pc_link_connected
        during = pc_asks(195_000)
        assert len(asked) == n_before and 0x581 not in during   # nothing in, nothing out while cut
        rig.run_until(200_000)
        assert rig.pc_link_connected
        after = pc_asks(290_000)
        assert 0x581 in before and 0x581 in after              # SDO answers reach the PC
    finally:
        pc.shutdown()
        rig.close()


def test_axis_jam_makes_the_drive_fault_motor_blocked(rig):
    boot(rig)
    enable(rig, C.NODE_Y)
    assert sdo_write(rig, C.NODE_Y, 0x60FF, 0, int(10.0 * C.counts_per_mm()), 4) is None   # 10 mm/s
    sync(rig, 50)
    rig.faults.at(rig.now_us(), AxisJam("y"))
    rig.run_for(1)
    y_jam = rig.position_mm()[1]
    frames = sync(rig, 500)
    assert rig.position_mm()[1] == pytest.approx(y_jam, abs=1e-9)
    emcy = [struct.unpack_from("<H", d)[0] for cid, d in frames if cid == C.COB_EMCY + C.NODE_Y]
    assert emcy == [ERR_MOTOR_BLOCKED]                       # after the stall timeout, once
    assert rig.drives[C.NODE_Y].state == State.FAULT
