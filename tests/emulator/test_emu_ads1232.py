"""ADS1232 pin-level behaviour (SBAS350): data rate, bit protocol, 25th/26th pulse, standby, clipping."""

import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gard_emulator.ads1232 import ADS1232, ADS1232Config, to_signed24
from gard_emulator.clock import Clock
from gard_emulator.seeding import stream

QUIET = {k: 0.0 for k in ADS1232Config().noise_nv_rms}


def make(v=0.0, sps=80, gain=128, **cfg):
    """An ADC with exact timing; noise-free and offset-free unless cfg says otherwise."""
    cfg.setdefault("osc_tolerance", 0.0)
    cfg.setdefault("offset_uv_max", 0.0)
    cfg.setdefault("noise_nv_rms", QUIET)
    clock = Clock()
    vin = {"v": v}
    adc = ADS1232(clock, lambda t: vin["v"](t) if callable(vin["v"]) else vin["v"], stream(0, "adc"),
                  ADS1232Config(**cfg))
    adc.set_gain(gain)
    adc.set_speed(1 if sps == 80 else 0)
    adc.set_pdwn(1)
    return clock, adc, vin


def wait_drdy(clock, adc, limit_us=2_000_000, step_us=10):
    end = clock.now_us + limit_us
    while clock.now_us < end:
        if adc.dout() == 0:
            return clock.now_us
        clock.run_until(clock.now_us + step_us)
    raise AssertionError("DRDY never went low")


def read(adc, pulses=25):
    v = 0
    for i in range(pulses):
        adc.sclk(1)
        if i < 24:
            v = (v << 1) | adc.dout()
        adc.sclk(0)
    return to_signed24(v)


def test_first_data_after_settling_then_every_period_80sps():
    clock, adc, _ = make(1e-3)
    times = []
    for _ in range(5):
        times.append(wait_drdy(clock, adc, step_us=1))
        read(adc)
    assert times[0] == 51_000
    assert [b - a for a, b in zip(times, times[1:])] == [12_500] * 4


def test_data_rate_10sps():
    clock, adc, _ = make(1e-3, sps=10)
    t0 = wait_drdy(clock, adc, step_us=100)
    read(adc)
    t1 = wait_drdy(clock, adc, step_us=100)
    assert t0 == 401_000 and t1 - t0 == 100_000


def test_oscillator_tolerance_spreads_the_data_rate_per_chip():
    periods = set()
    for seed in range(4):
        a = ADS1232(Clock(), lambda t: 0.0, stream(seed, "adc"), ADS1232Config(osc_tolerance=0.002))
        a.set_speed(1)
        periods.add(a.period_us)
    assert len(periods) > 1 and all(12_475 <= p <= 12_525 for p in periods)


@given(st.floats(min_value=-0.03, max_value=0.03, allow_nan=False))
@settings(max_examples=60, deadline=None)
def test_word_is_msb_first_twos_complement_and_clips(v):
    clock, adc, _ = make(v)
    wait_drdy(clock, adc, step_us=500)
    code = read(adc)
    lsb = 2.5 / 128 / 0x7FFFFF
    assert code == max(-0x800000, min(0x7FFFFF, round(v / lsb)))
    if v > 2.5 / 128:
        assert code == 0x7FFFFF
    if v < -2.5 / 128:
        assert code == -0x800000


def test_25th_pulse_forces_dout_high_until_new_data():
    lsb = 2.5 / 128 / 0x7FFFFF
    clock, adc, _ = make(1000 * lsb)              # code 1000: LSB is 0
    t = wait_drdy(clock, adc)
    assert read(adc, pulses=24) == 1000
    assert adc.dout() == 0                        # only 24 pulses: DOUT keeps the last bit (0)...
    clock.run_until(t + 12_500 - 50)
    assert adc.dout() == 1                        # ...until t_update before the next data
    clock.run_until(t + 12_500)
    assert adc.dout() == 0                        # new data
    read(adc, pulses=24)
    adc.sclk(1)
    adc.sclk(0)                                   # 25th pulse
    assert adc.dout() == 1
    clock.run_until(t + 2 * 12_500 - 1)
    assert adc.dout() == 1
    clock.run_until(t + 2 * 12_500)
    assert adc.dout() == 0


def test_26_pulses_run_the_offset_calibration():
    clock, adc, _ = make(0.0, offset_uv_max=2.0)
    wait_drdy(clock, adc)
    before = read(adc)
    lsb = 2.5 / 128 / 0x7FFFFF
    assert before * lsb == pytest.approx(adc.offset_v, abs=2 * lsb)   # uncalibrated: the chip's offset
    wait_drdy(clock, adc)
    t_cal = clock.now_us
    read(adc, pulses=26)
    assert adc.calibrations == 1 and adc.state == "calibrating"
    t_new = wait_drdy(clock, adc, step_us=100)
    assert t_new - t_cal == pytest.approx(103_000, abs=100)
    after = read(adc)
    assert abs(after * lsb) <= 20e-9 + lsb


def test_standby_when_sclk_held_high_then_settling_after_wake_up():
    clock, adc, _ = make(1e-3)
    wait_drdy(clock, adc)
    read(adc)
    adc.sclk(1)
    clock.run_until(clock.now_us + 12_000)        # < 12.46 ms: still awake
    assert adc.state != "standby"
    clock.run_until(clock.now_us + 500)
    assert adc.state == "standby" and adc.dout() == 1
    clock.run_until(clock.now_us + 200_000)
    assert adc.dout() == 1                        # no conversions in standby
    adc.sclk(0)
    t_wake = clock.now_us
    assert wait_drdy(clock, adc, step_us=100) - t_wake == pytest.approx(51_000, abs=100)


def test_a_clock_pulse_stretched_by_an_interrupt_corrupts_the_read():
    lsb = 2.5 / 128 / 0x7FFFFF
    clock, adc, _ = make(0x123456 * lsb)
    wait_drdy(clock, adc)
    v = 0
    for i in range(24):
        adc.sclk(1)
        if i == 10:
            clock.run_until(clock.now_us + 13_000)  # interrupt holds SCLK high
        v = (v << 1) | adc.dout()
        adc.sclk(0)
    assert v != 0x123456 and v & 0x1FFF == 0x1FFF    # the rest reads high: standby
    assert wait_drdy(clock, adc, step_us=100)
    assert read(adc) == 0x123456


def test_power_down_and_power_up():
    clock, adc, _ = make(1e-3)
    wait_drdy(clock, adc)
    adc.set_pdwn(0)
    clock.run_until(clock.now_us + 500_000)
    assert adc.dout() == 1 and adc.state == "powerdown"
    adc.set_pdwn(1)
    t_up = clock.now_us
    assert wait_drdy(clock, adc, step_us=100) - t_up == pytest.approx(51_000, abs=100)


def test_gain_pins_scale_the_code():
    v = 25e-3
    codes = {}
    for g in (1, 2, 64, 128):
        clock, adc, _ = make(v, gain=g)
        wait_drdy(clock, adc)
        codes[g] = read(adc)
    for g in (1, 2, 64):
        assert codes[g] == round(v / (2.5 / g / 0x7FFFFF))
    assert codes[128] == 0x7FFFFF                 # 25 mV x 128 > 2.5 V: clipped


def test_noise_is_about_44_nv_rms_at_80sps_gain_128():
    clock, adc, _ = make(0.0, noise_nv_rms=ADS1232Config().noise_nv_rms)
    lsb = 2.5 / 128 / 0x7FFFFF
    codes = []
    for _ in range(600):
        wait_drdy(clock, adc, step_us=100)
        codes.append(read(adc))
    rms_nv = statistics.pstdev(codes) * lsb * 1e9
    assert 40.0 < rms_nv < 48.0
    assert abs(statistics.fmean(codes)) * lsb < 5e-9


def test_sinc4_step_response_takes_four_conversions():
    lsb = 2.5 / 128 / 0x7FFFFF
    step_code = 240_000
    clock, adc, vin = make(0.0)
    t0 = wait_drdy(clock, adc)
    read(adc)
    vin["v"] = lambda t: step_code * lsb if t > t0 else 0.0   # step right after a conversion
    out = []
    for _ in range(5):
        wait_drdy(clock, adc, step_us=50)
        out.append(read(adc))
    assert out == [step_code * k // 24 for k in (1, 12, 23, 24, 24)]


def test_conversion_during_a_read_overwrites_the_register():
    clock, adc, _ = make(1e-3)
    t = wait_drdy(clock, adc)
    for _ in range(5):
        adc.sclk(1)
        adc.sclk(0)
    clock.run_until(t + 12_500)                    # new data arrives mid-read
    assert adc.corrupted_reads == 1


def test_unknown_fault_is_refused():
    _c, adc, _ = make()
    with pytest.raises(ValueError, match="unknown ADC fault"):
        adc.set_fault("melted")
