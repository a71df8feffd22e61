"""The HAL facade of docs/hil-contract.md, end to end with the firmware as master, and determinism."""

import hashlib
import math
import statistics
import struct

import pytest
from emu_helpers import adc_power_up, adc_words

from gard_emulator import Rig, RigConfig
from gard_emulator import contract as C
from gard_emulator.bench import ReferenceTraffic, frame_costs_us, load_factory, realtime_factor
from gard_emulator.cia402 import State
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
        rig.port.deliver(0x181, b"")              # a flood the firmware did not drain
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
    assert (a, b) == (0, 1) and rig.critical_nesting == 0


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


def _jog(dev, vx_mm_s, vy_mm_s, seconds):
    """Jog for ``seconds``, refreshed every 100 ms as a PC would (the firmware's dead man is 250 ms)."""
    for _ in range(int(round(seconds / 0.1))):
        dev.jog(vx_mm_s, vy_mm_s)
        dev.run_for(0.1)


def test_the_firmware_runs_the_drives_through_the_contract_only(booted_firmware):
    rig, dev = booted_firmware
    for d in rig.drives.values():
        assert d.nmt == "OPERATIONAL" and d.state == State.OPERATION_ENABLED
        assert d.sm.mode == C.MODE_CSV and d.od_value(0x1017) > 0           # configured by the firmware
    log = []
    rig.bus.add_monitor(lambda t, cid, d, who: log.append((t, cid, d)))
    rig.run_for(100_000)
    assert len([1 for _t, cid, _d in log if cid == 0x181]) == 100     # one TPDO1 per SYNC per tick
    x0, y0 = rig.position_mm()
    _jog(dev, 10.0, 5.0, 1.0)
    x1, y1 = rig.position_mm()
    assert x1 - x0 == pytest.approx(10.0, abs=0.5) and y1 - y0 == pytest.approx(5.0, abs=0.5)
    assert rig.velocity_mm_s() == pytest.approx((10.0, 5.0), abs=0.05)
    # TPDO1 carries the position latched at the last SYNC: at most one tick of travel (20 counts) old
    tpdo_pos = struct.unpack("<Hi", [d for _t, cid, d in log if cid == 0x181][-1])[1]
    assert 0 <= rig.drives[1].position_actual() - tpdo_pos <= 21
    tpdo2 = struct.unpack("<i", [d for _t, cid, d in log if cid == 0x281][-1])[0]
    assert tpdo2 == pytest.approx(10.0 * C.counts_per_mm(), abs=40)
    assert 0.0 < rig.bus.load < 1.0


def test_the_force_reaches_the_adc_pins():
    f_a, f_b = (5.0, -3.0, 10.0), (25.0, 7.0, 40.0)
    rig = Rig(RigConfig(seed=6), patient=Schedule([(0.0, ConstantForce(*f_a)), (1.0, ConstantForce(*f_b))]))
    adc_power_up(rig)
    a_codes = adc_words(rig, 1_000_000)
    b_codes = adc_words(rig, 1_000_000)
    counts_per_n = rig.loadcell.nominal_volts_per_newton() * 128 / 2.5 * 0x7FFFFF
    for i, k in enumerate("xyz"):
        a = statistics.fmean(a_codes[k][-40:])
        b = statistics.fmean(b_codes[k][6:])                       # skip the sinc^4 settling
        assert (b - a) / counts_per_n == pytest.approx(f_b[i] - f_a[i], abs=0.01)
    assert all(a.calibrations == 1 for a in rig.adcs.values())
    assert sum(len(a_codes[k]) + len(b_codes[k]) for k in "xyz") > 3 * 2 * 70   # ~80 SPS each


def _run(seed, seconds=0.5):
    """Boot, home and jog with the firmware as master, a spring hand pulling; the frames on the
    wire with their times, the firmware's force readings and the y axis position."""
    from pygard.sim.hil import EmulatedDevice

    patient = SpringHand(circle((120.0, 110.0), 20.0, 2.0), tremor_n=0.5) + ForceNoise(7.7)
    rig = Rig(RigConfig(seed=seed), patient=patient)
    trace = hashlib.sha256()
    rig.bus.add_monitor(lambda t, cid, d, who: trace.update(t.to_bytes(8, "little") + cid.to_bytes(2, "little") + d))
    dev = EmulatedDevice(rig, None)
    dev.boot_and_home()
    dev.start_recording()
    _jog(dev, 8.0, 4.0, seconds)
    tel = dev.stop_recording()
    dev.close()
    rig.close()
    return trace.hexdigest(), tel.force_n.tobytes(), rig.axes["y"].pos_uc


def test_same_seed_gives_an_identical_run():
    assert _run(11) == _run(11)


def test_different_seeds_differ():
    a, b = _run(11, 0.2), _run(12, 0.2)
    assert a[0] != b[0] and a[1] != b[1]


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


def test_bench_loads_a_controller_as_a_factory(tmp_path):
    spec = tmp_path / "traffic.py"
    spec.write_text("from gard_emulator.bench import ReferenceTraffic\n\n\n"
                    "def make(rig):\n    return ReferenceTraffic(rig)\n")
    factory = load_factory(f"{spec}:make")
    rig = Rig(RigConfig(seed=0))
    m = factory(rig)
    m.attach()
    rig.run_for(1_000_000)
    assert m.started and rig.drives[1].velocity_counts_s != 0.0
    with pytest.raises(ValueError, match="file.py:callable"):
        load_factory("no-colon")
