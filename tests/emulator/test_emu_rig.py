"""The HAL facade of docs/hil-contract.md, end to end with the pure-Python test master, and determinism."""

import hashlib
import math
import statistics

import pytest
from emu_master import PythonMaster

from gard_emulator import Rig, RigConfig
from gard_emulator import contract as C
from gard_emulator.bench import ReferenceTraffic, frame_costs_us, load_factory, realtime_factor
from gard_emulator.faults import LimitStuck
from gard_emulator.patient import ConstantForce, ForceNoise, Schedule, SpringHand, circle


def test_pins_follow_the_contract(rig):
    for p in C.OUTPUT_PINS:
        assert rig.gpio_read(p) == 0                                # reset state
    for p in C.INPUT_PINS:
        with pytest.raises(ValueError, match="input"):
            rig.gpio_write(p, 1)
    for bad in (-1, C.PIN_COUNT, "3"):
        with pytest.raises(ValueError, match="no GPIO pin"):
            rig.gpio_read(bad)
    rig.gpio_write(C.ADC_GAIN1, 1)
    assert {a.gain for a in rig.adcs.values()} == {64}
    rig.gpio_write(C.ADC_GAIN0, 1)
    assert {a.gain for a in rig.adcs.values()} == {128}
    rig.gpio_write(C.ADC_SPEED, 1)
    assert {a.sps for a in rig.adcs.values()} == {80}
    assert {a.state for a in rig.adcs.values()} == {"powerdown"}
    rig.gpio_write(C.ADC_PDWN, 1)
    assert {a.state for a in rig.adcs.values()} == {"settling"}
    rig.gpio_write(C.ADC_X_SCLK, 1)
    assert rig.gpio_read(C.ADC_X_SCLK) == 1
    assert rig.gpio_read(C.ADC_X_DOUT) == 1                         # no data yet
    rig.gpio_write(C.DRIVE_ENABLE, 1)
    assert all(d.power for d in rig.drives.values())


def test_time_only_moves_in_delay_us(rig):
    t = rig.now_us()
    rig.gpio_write(C.ADC_PDWN, 1)
    rig.can_send(C.COB_NMT, b"\x01\x00")
    assert rig.now_us() == t
    arrived = []

    def tick():
        rig.delay_us(300)                                          # the firmware busy-waits
        arrived.append((rig.now_us(), rig.can_receive()))
    rig.set_tick(tick, first_us=60_000)
    rig.run_until(60_500)
    assert arrived[0][0] == 60_300
    with pytest.raises(ValueError):
        rig.delay_us(-1)


def test_tick_at_1khz_poll_between_and_unregister(rig):
    ticks, polls = [], []
    rig.set_tick(lambda: ticks.append(rig.now_us()))
    rig.set_poll(lambda: polls.append(rig.now_us()), period_us=250)
    rig.run_until(5_000)
    assert ticks == [1000, 2000, 3000, 4000, 5000]
    assert len(polls) == 20
    rig.set_tick(None)
    rig.set_poll(None)
    rig.run_until(10_000)
    assert len(ticks) == 5 and len(polls) == 20


def test_a_tick_that_overruns_its_period_is_run_once_late(rig):
    ticks = []

    def slow():
        ticks.append(rig.now_us())
        if len(ticks) == 2:
            rig.delay_us(2500)                                     # spans two more tick periods
    rig.set_tick(slow)
    rig.run_until(8_000)
    assert ticks == [1000, 2000, 4500, 5000, 6000, 7000, 8000]
    assert rig.ticks_late == 1 and rig.ticks_missed == 1


def test_can_send_reports_a_full_fifo_and_receive_empty(rig):
    assert rig.can_receive() is None
    results = [rig.can_send(0x300, bytes(8)) for _ in range(rig.config.controller_tx_depth + 2)]
    assert results.count(1) == rig.config.controller_tx_depth + 1 and results[-1] == 0
    with pytest.raises(ValueError):
        rig.can_send(0x800, b"")


def test_can_status_bits_and_critical_section(rig):
    assert rig.can_status() == 0
    for _ in range(rig.config.controller_rx_depth + 5):
        rig.port._deliver_queue(0x181, b"")              # a flood the firmware did not drain
    assert rig.can_status() == rig.CAN_RX_OVERRUN
    assert rig.can_status() == 0                          # latched until read
    rig.port.tec = 200
    assert rig.can_status() == rig.CAN_ERROR_PASSIVE
    rig.port.bus_off = True
    assert rig.can_status() & rig.CAN_BUS_OFF
    a = rig.critical_enter()
    b = rig.critical_enter()
    rig.critical_exit(b)
    rig.critical_exit(a)
    assert (a, b) == (0, 1) and rig._critical == 0


def test_watchdog_resets_the_outputs(rig):
    resets = []
    rig.on_watchdog_reset = lambda: resets.append(rig.now_us())
    rig.gpio_write(C.DRIVE_ENABLE, 1)
    rig.watchdog_start(5000)
    rig.set_tick(lambda: rig.watchdog_kick() if rig.now_us() < 20_000 else None)
    rig.run_until(20_000)
    assert resets == [] and rig.gpio_read(C.DRIVE_ENABLE) == 1
    rig.run_until(30_000)
    assert resets == [24_000] and rig.gpio_read(C.DRIVE_ENABLE) == 0
    assert not any(d.power for d in rig.drives.values())


def test_master_boots_the_drives_through_the_contract_only(booted_master):
    rig, m = booted_master
    assert [p for _t, p in m.log] == ["configure", "enable", "run"]
    assert all(s.errors == [] for s in m.sdo.values())
    assert m.sdo[1].results == [(0x6061, 0, C.MODE_CSV)]
    before = m.tpdo_count[1]
    rig.run_for(100_000)
    assert m.tpdo_count[1] - before == 100                          # one TPDO1 per SYNC per tick
    m.command_mm_s["x"] = 10.0
    m.command_mm_s["y"] = -5.0
    x0, y0 = rig.position_mm()
    rig.run_for(1_000_000)
    x1, y1 = rig.position_mm()
    assert x1 - x0 == pytest.approx(10.0, abs=0.1) and y1 - y0 == pytest.approx(-5.0, abs=0.1)
    # TPDO1 carries the position latched at the last SYNC: at most one tick of travel (20 counts) old
    assert 0 <= rig.axes["x"].encoder_counts() - m.position_counts["x"] <= 21
    assert m.velocity_counts == {"x": 20_000, "y": -10_000}
    assert 0.3 < rig.bus.load < 0.8


def test_master_reads_force_by_bit_banging():
    f_a, f_b = (5.0, -3.0, 10.0), (25.0, 7.0, 40.0)
    rig = Rig(RigConfig(seed=6), patient=Schedule([(0.0, ConstantForce(*f_a)), (1.0, ConstantForce(*f_b))]))
    m = PythonMaster(rig)
    m.attach()
    rig.run_until(1_000_000)
    n = {k: len(v) for k, v in m.adc_codes.items()}
    rig.run_until(2_000_000)
    counts_per_n = rig.loadcell.nominal_volts_per_newton() * 128 / 2.5 * 0x7FFFFF
    for i, k in enumerate("xyz"):
        a = statistics.fmean(m.adc_codes[k][n[k] - 40:n[k]])
        b = statistics.fmean(m.adc_codes[k][n[k] + 6:])            # skip the sinc^4 settling
        assert (b - a) / counts_per_n == pytest.approx(f_b[i] - f_a[i], abs=0.01)
        assert m.adc_state[k] == "running"
    assert all(a.calibrations == 1 for a in rig.adcs.values())
    assert sum(len(v) for v in m.adc_codes.values()) > 3 * 70      # ~80 SPS each


def test_master_homes_an_axis_on_its_switch(booted_master):
    rig, m = booted_master
    m.homing["x"].start()
    rig.run_for(8_000_000)
    hm = m.homing["x"]
    assert hm.state == "homed", hm.alarm
    sw = rig.switches["x"]
    release_mm = sw.trip_point_mm + sw.config.hysteresis_mm
    zero_mm = 100.0 + hm.zero_counts / C.counts_per_mm()
    assert zero_mm == pytest.approx(release_mm, abs=0.02)
    assert rig.position_mm()[0] == pytest.approx(zero_mm + hm.PULL_OFF_MM, abs=0.05)
    assert rig.gpio_read(C.LIMIT_X) == 0


def test_master_homing_alarms_when_the_switch_is_stuck_closed(booted_master):
    rig, m = booted_master
    rig.faults.now(LimitStuck("x", closed=True))
    m.homing["x"].start()
    rig.run_for(3_500_000)
    assert m.homing["x"].state == "alarm" and "still engaged" in m.homing["x"].alarm


def _run(seed, seconds=1.5):
    patient = SpringHand(circle((120.0, 110.0), 20.0, 2.0), tremor_n=0.5) + ForceNoise(7.7)
    rig = Rig(RigConfig(seed=seed), patient=patient)
    trace = hashlib.sha256()
    rig.bus.add_monitor(lambda t, cid, d, who: trace.update(t.to_bytes(8, "little") + cid.to_bytes(2, "little") + d))
    m = PythonMaster(rig)
    m.attach()
    rig.run_for(300_000)
    m.command_mm_s["x"] = 8.0
    m.homing["y"].start()
    rig.run_for(int(seconds * 1e6))
    codes = tuple(tuple(v) for v in m.adc_codes.values())
    return trace.hexdigest(), codes, rig.axes["y"].pos_uc


def test_same_seed_gives_an_identical_run():
    assert _run(11) == _run(11)


def test_different_seeds_differ():
    a, b = _run(11, 0.5), _run(12, 0.5)
    assert a[1] != b[1]


def test_reference_traffic_bench_moves_the_rig():
    rig = Rig(RigConfig(seed=0))
    t = ReferenceTraffic(rig)
    t.attach()
    rig.run_for(1_000_000)
    assert t.started and t.reads > 3 * 60
    assert rig.drives[1].velocity_counts_s != 0.0
    # the bench's figures are measured by `gard bench`, never asserted on the
    # wall clock here: only that the measurements run and give figures
    assert math.isfinite(realtime_factor(emulated_s=0.3, repeats=1, warmup_s=0.1))
    costs = frame_costs_us(2000)
    assert all(math.isfinite(v) and v > 0.0 for v in costs.values())


def test_bench_loads_the_test_master_as_a_factory():
    import os
    factory = load_factory(os.path.join(os.path.dirname(__file__), "emu_master.py:bench_master"))
    rig = Rig(RigConfig(seed=0))
    m = factory(rig)
    m.attach()
    rig.run_for(2_000_000)
    assert m.phase == "run" and rig.velocity_mm_s() != (0.0, 0.0)
    with pytest.raises(ValueError, match="file.py:callable"):
        load_factory("no-colon")
