"""Plant profiles (gard_emulator.plant) and each imperfection's model: backlash dead band, lead error,
compliance, the PI loop's bandwidth from a step response (scipy as the oracle), the encoder's
velocity quantisation, the torque ripple's frequency, the torque and acceleration limits, the
load cell's noise, drift and cross-talk; determinism and observation on the hardware plant."""

import dataclasses
import math

import numpy as np
import pytest
from emu_helpers import boot, enable
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from gard_emulator import Rig, RigConfig
from gard_emulator import contract as C
from gard_emulator import plant as P
from gard_emulator.axis import Axis, AxisConfig, GantryConfig
from gard_emulator.loadcell import LoadCell, LoadCellConfig
from gard_emulator.patient import ConstantForce
from gard_emulator.seeding import stream

CPR = C.COUNTS_PER_REV
CPM = C.counts_per_mm()


# -- profiles and specs ---------------------------------------------------------------------------
def test_profiles_and_specs():
    assert P.parse("ideal").terms == frozenset() and P.parse("ideal").ideal
    assert P.parse("hardware").terms == frozenset(P.IMPERFECTIONS)
    assert P.parse("ideal+backlash + encoder").terms == {"backlash", "encoder"}
    assert P.parse("hardware-compliance").terms == frozenset(P.IMPERFECTIONS) - {"compliance"}
    assert P.parse("ideal+backlash-backlash").ideal
    # the ideal plant's rig is the emulator's default rig
    assert P.rig_config("ideal", 3) == dataclasses.replace(RigConfig(seed=3), plant="ideal")


@pytest.mark.parametrize("bad,why", [("", "profile name"), ("fast", "unknown profile 'fast'"),
                                     ("ideal+nope", "unknown imperfection 'nope'"),
                                     ("ideal+", "expected a profile"), ("ideal backlash", "expected a profile"),
                                     (None, "profile name")])
def test_a_bad_plant_spec_names_the_problem(bad, why):
    with pytest.raises(ValueError, match=why):
        P.parse(bad)


def test_a_device_is_the_same_for_a_seed_and_another_for_another_seed():
    a, b, c = P.rig_config("hardware", 1), P.rig_config("hardware", 1), P.rig_config("hardware", 2)
    assert a == b
    assert a.axis_x.lead_error_um_per_300mm != c.axis_x.lead_error_um_per_300mm
    # within the accuracy class, for many devices
    slopes = [P.rig_config("hardware", s).axis_y.lead_error_um_per_300mm for s in range(50)]
    assert max(abs(x) for x in slopes) <= P.LEAD_C7_UM_PER_300MM
    assert min(slopes) < -20 and max(slopes) > 20          # both ways


# -- backlash -------------------------------------------------------------------------------------
def _backlash_oracle(nut, h, c):
    """The textbook backlash (play) operator: the output moves only when the input's dead
    band [x - h, x + h] pushes it."""
    return min(max(c, nut - h), nut + h)


@given(st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=40))
@settings(max_examples=60, deadline=None)
def test_backlash_is_a_dead_band_of_the_nut_play(moves_mm):
    b = 0.05
    ax = Axis(AxisConfig(backlash_mm=b, guide_friction_n=2.0))
    c = ax.carriage_mm(ax.position_mm, 0.0)
    for m in moves_mm:
        ax.move(int(round(m * ax.uc_per_mm)))
        ax.update_play(0.0)
        c = _backlash_oracle(ax.position_mm, b / 2, c)
        assert ax.carriage_mm(ax.position_mm, 0.0) == pytest.approx(c, abs=1e-9)


def test_a_reversal_smaller_than_the_play_leaves_the_carriage_where_it_is():
    ax = Axis(AxisConfig(backlash_mm=0.05, guide_friction_n=2.0))
    step = int(0.01 * ax.uc_per_mm)
    for _ in range(100):                        # 1 mm towards +x: the nut's face pushes the carriage
        ax.move(step)
        ax.update_play(0.0)
    c0 = ax.carriage_mm(ax.position_mm, 0.0)
    assert c0 == pytest.approx(ax.position_mm - 0.025)
    for _ in range(4):                          # back 0.04 mm < 0.05: nothing moves
        ax.move(-step)
        ax.update_play(0.0)
        assert ax.carriage_mm(ax.position_mm, 0.0) == pytest.approx(c0)
    for _ in range(4):                          # 0.08 mm back in all: the carriage follows by 0.03
        ax.move(-step)
        ax.update_play(0.0)
    assert ax.carriage_mm(ax.position_mm, 0.0) == pytest.approx(c0 - 0.03)


def test_a_push_above_the_guide_friction_takes_up_the_play():
    ax = Axis(AxisConfig(backlash_mm=0.05, guide_friction_n=2.0))
    n = ax.position_mm
    assert ax.carriage_mm(n, 1.9) == pytest.approx(n - 0.025)     # below the friction: stays
    assert ax.carriage_mm(n, 2.1) == pytest.approx(n + 0.025)     # pressed against the other face
    assert ax.carriage_mm(n, -2.1) == pytest.approx(n - 0.025)


# -- lead error and compliance -----------------------------------------------------------------------
def test_lead_error_is_the_travel_deviation_plus_the_wobble():
    cfg = AxisConfig(lead_error_um_per_300mm=40.0, lead_wobble_um=8.0, lead_wobble_phase_rad=0.3)
    ax = Axis(cfg)
    x = np.linspace(0.0, 650.0, 2001)
    e = np.array([ax.lead_error_mm(v) for v in x])
    assert ax.lead_error_mm(300.0) == pytest.approx(0.040 + 0.004 * math.sin(2 * math.pi * 300 / 2 + 0.3))
    wobble = e - 0.040 * x / 300.0
    assert wobble.max() - wobble.min() == pytest.approx(0.008, rel=0.01)    # peak to peak, once per rev
    # no other transmission error: the carriage is the motor side plus the lead error
    assert ax.carriage_mm(300.0, 50.0) == pytest.approx(300.0 + ax.lead_error_mm(300.0))


def test_compliance_deflects_the_handle_by_force_over_stiffness():
    g = GantryConfig(post_stiffness_n_per_mm=1400.0, beam_ei_n_mm2=2.8e10)
    cx, cy = g.compliance_mm_per_n(650.0)
    assert cx == pytest.approx(1 / 1400.0)
    assert cy == pytest.approx(1 / 1400.0 + 650.0 ** 3 / (3 * 2.8e10))    # cantilever 3EI/L^3 in series
    assert g.compliance_mm_per_n(10.0)[1] == pytest.approx(g.compliance_mm_per_n(50.0)[1])   # clamped end
    rig = Rig(P.rig_config("ideal+compliance", 1), patient=ConstantForce(20.0, -30.0))
    boot(rig)
    rig.gpio_write(C.ADC_SPEED, 1)
    rig.gpio_write(C.ADC_PDWN, 1)                # the force is sampled on the ADC grid (80 SPS)
    rig.run_for(100_000)
    (hx, hy), (mx, my) = rig.position_mm(), rig.motor_position_mm()
    kx = 1 / P.AXIAL_STIFFNESS_N_PER_MM + 1 / P.POST_STIFFNESS_N_PER_MM
    ky = 1 / P.AXIAL_STIFFNESS_N_PER_MM + rig.config.gantry.compliance_mm_per_n(mx)[1]
    assert hx - mx == pytest.approx(20.0 * kx, rel=1e-6)
    assert hy - my == pytest.approx(-30.0 * ky, rel=1e-6)


@given(st.floats(-300, 300), st.floats(-300, 300))
@settings(max_examples=10, deadline=None)
def test_on_the_hardware_plant_the_force_bends_the_handle_but_never_turns_the_motors(fx, fy):
    rig = Rig(P.rig_config("hardware", 1), patient=ConstantForce(fx, fy, 30.0))
    boot(rig)
    enable(rig, C.NODE_X)                        # enabled, target 0: the PI loop holds
    rig.gpio_write(C.ADC_PDWN, 1)
    rig.run_for(300_000)
    assert rig.motor_position_mm() == (100.0, 100.0) and rig.axes["x"].encoder_counts() == 0
    hx, hy = rig.position_mm()
    c = rig.config
    bound = lambda a, f, k: (abs(a.lead_error_um_per_300mm) * 1e-3 / 300 * 100 + a.lead_wobble_um * 1e-3 / 2
                             + a.backlash_mm / 2 + abs(f) * k)
    cx, cy = c.gantry.compliance_mm_per_n(100.0)
    assert abs(hx - 100.0) <= bound(c.axis_x, fx, cx + 1 / c.axis_x.axial_stiffness_n_per_mm) + 1e-9
    assert abs(hy - 100.0) <= bound(c.axis_y, fy, cy + 1 / c.axis_y.axial_stiffness_n_per_mm) + 1e-9


# -- the velocity loop --------------------------------------------------------------------------------
def _oracle_bandwidth_hz(drive) -> float:
    """-3 dB of the continuous closed loop with the drive's own gains (scipy.signal)."""
    kp, ki, j = drive.motor.kp, drive.motor.ki, drive.motor.j
    sys = signal.TransferFunction([kp, ki], [j, kp, ki])
    w = np.logspace(0, 5, 20000)
    _, h = signal.freqresp(sys, w)
    return float(w[np.flatnonzero(np.abs(h) < 1 / math.sqrt(2))[0]] / (2 * math.pi))


def test_pi_loop_bandwidth_from_a_step_response_is_the_stated_one():
    rig = Rig(P.rig_config("ideal+velocity_loop", 0))
    oracle = _oracle_bandwidth_hz(rig.drives[1])
    assert oracle == pytest.approx(P.PI_BANDWIDTH_HZ, rel=0.01)            # the gains' design
    measured = P.identify("ideal+velocity_loop").bandwidth_hz
    assert measured == pytest.approx(oracle, rel=0.08)                      # the emulated drive
    # the ideal plant's lag: 1 / (2 pi tau)
    assert P.identify("ideal").bandwidth_hz == pytest.approx(1 / (2 * math.pi * 2e-3), rel=0.02)


def test_identified_lags_and_the_device_settings():
    ideal = P.identify("ideal")
    assert ideal.ramp_lag_us == pytest.approx(2000.0, abs=25.0)            # tau, as the drive is built
    pi = P.identify("ideal+velocity_loop")
    assert abs(pi.ramp_lag_us) < 150.0         # a PI loop follows a ramp without lag (type 2)
    enc = P.identify("ideal+encoder")
    # the encoder estimate adds half a loop period (a count difference is the mean velocity over
    # the period) and its discrete first-order filter's ramp lag T (1 - a) / a
    T = RigConfig().drive.loop_us
    a = 1 - math.exp(-2 * math.pi * P.VELOCITY_FILTER_HZ * T * 1e-6)
    assert enc.ramp_lag_us - ideal.ramp_lag_us == pytest.approx(T / 2 + T * (1 - a) / a, rel=0.05)
    assert P.device_settings("ideal") == {"drive_lag_us": 2000, "lag_s": P.GUARD_LAG_S}
    hw = P.device_settings("hardware")
    assert hw["drive_lag_us"] == max(0, round(P.identify("hardware").ramp_lag_us))
    assert hw["lag_s"] >= P.GUARD_LAG_S


def _constant_speed(spec, rev_s, seconds=0.3, **drive):
    rc = P.rig_config(spec, 1)
    rc = dataclasses.replace(rc, drive=dataclasses.replace(rc.drive, **drive))
    rig = Rig(rc)
    boot(rig)
    enable(rig, C.NODE_X)
    d = rig.drives[1]
    od = d.od
    od.set(od.entry(0x60FF, 0), int(rev_s * CPR))
    rig.run_for(100_000)
    L = rc.drive.loop_us
    v, rep = [], []
    for _ in range(int(seconds * 1e6 / L)):
        rig.run_for(L)
        v.append(d.velocity_counts_s)
        rep.append(d.velocity_actual())
    return np.array(v), np.array(rep), L * 1e-6


def test_encoder_velocity_is_quantised_to_a_count_per_loop_period():
    # without its filter the estimate is a whole number of counts per 250 us period
    v, rep, dt = _constant_speed("ideal+encoder", 3.3, loop_us=250, velocity_filter_hz=1e9)
    q = 1.0 / dt
    assert np.all(np.abs(rep / q - np.round(rep / q)) < 1e-9)
    assert len(set(rep.tolist())) >= 2                                     # 13.2 counts/period: 13 or 14
    assert np.mean(rep) == pytest.approx(np.mean(v), rel=2e-3)             # unbiased
    # with the drive's 400 Hz filter: between the quanta, and still unbiased
    v, rep, dt = _constant_speed("ideal+encoder", 3.3)
    assert np.std(rep) < 0.6 * q / math.sqrt(12) and np.std(rep) > 0
    assert np.mean(rep) == pytest.approx(np.mean(v), rel=2e-3)


def test_torque_ripple_makes_a_speed_ripple_at_24_per_revolution():
    rev_s = 5.0
    v, _, dt = _constant_speed("ideal+velocity_loop+ripple", rev_s, seconds=0.5)
    f = np.fft.rfftfreq(len(v), dt)
    spec = np.abs(np.fft.rfft(v - v.mean()))
    assert f[np.argmax(spec)] == pytest.approx(P.RIPPLE_PER_REV * rev_s, rel=0.02)
    small = _constant_speed("ideal+velocity_loop+ripple", rev_s, seconds=0.5,
                            ripple_torque_fraction=P.RIPPLE_FRACTION / 2)[0]
    assert np.std(small) == pytest.approx(np.std(v) / 2, rel=0.15)         # linear in the torque
    # the lag model with ripple alone ripples at the same frequency
    v, _, dt = _constant_speed("ideal+ripple", rev_s, seconds=0.5)
    spec = np.abs(np.fft.rfft(v - v.mean()))
    assert np.fft.rfftfreq(len(v), dt)[np.argmax(spec)] == pytest.approx(P.RIPPLE_PER_REV * rev_s, rel=0.02)


def test_pi_loop_accelerates_within_the_drive_limit_and_the_torque_limit():
    rc = P.rig_config("ideal+velocity_loop", 1)
    rig = Rig(rc)
    boot(rig)
    enable(rig, C.NODE_X)
    d = rig.drives[1]
    d.od.set(d.od.entry(0x60FF, 0), int(60 * CPR))
    L = rc.drive.loop_us
    ref, v = [], []
    for _ in range(int(0.12e6 / L)):
        rig.run_for(L)
        ref.append(d.sm.v_dem)
        v.append(d.velocity_counts_s)
    ref, v = np.array(ref), np.array(v)
    a_ref = np.diff(ref) / (L * 1e-6) / CPR
    assert a_ref.max() <= C.MAX_ACCEL_REV_S2 * (1 + 1e-9)                 # the reference's 800 rev/s^2
    a = np.diff(v) / (L * 1e-6) / CPR                                      # the motor: torque-limited
    a_torque = (C.MAX_TORQUE_NM - rc.axis_x.friction_nm) / rc.axis_x.inertia_kgm2 / (2 * math.pi)
    assert a.max() <= a_torque * (1 + 1e-6)
    assert v[-1] == pytest.approx(60 * CPR, rel=0.01)


def test_a_push_the_torque_limit_cannot_beat_stalls_the_pi_loop():
    # the self-locking screw against 400 N: 400 * 2 mm / (2 pi 0.35) = 0.36 N.m > 0.22 N.m
    rig = Rig(P.rig_config("ideal+velocity_loop", 1), patient=ConstantForce(-400.0, 0.0))
    boot(rig)
    enable(rig, C.NODE_X)
    rig.gpio_write(C.ADC_SPEED, 1)               # 80 SPS: the drive has the force after the first sample
    rig.gpio_write(C.ADC_PDWN, 1)
    rig.run_for(100_000)
    d = rig.drives[1]
    d.od.set(d.od.entry(0x60FF, 0), int(5 * CPR))
    rig.run_for(200_000)
    assert rig.motor_position_mm()[0] == 100.0 and d.motor.torque_nm == pytest.approx(C.MAX_TORQUE_NM)


# -- the load cell ------------------------------------------------------------------------------------
def test_load_cell_noise_drift_and_crosstalk():
    cfg = LoadCellConfig(noise_fs_rms=2e-4, drift_fs_per_30min=1e-3, crosstalk=0.02, zero_balance_fs=0.0)
    cell = LoadCell(cfg, stream(4, "loadcell"), stream(4, "loadcell.noise"))
    fs = cell.full_scale_v
    t = np.arange(0, 20_000_000, 12_500)                                 # 20 s of 80 SPS samples
    v = np.array([cell.voltages((0.0, 0.0, 0.0), int(x)) for x in t])
    drift = np.array(cell.drift_v_per_s)
    resid = v - np.outer(t * 1e-6, drift)
    assert np.std(resid, axis=0) == pytest.approx([2e-4 * fs] * 3, rel=0.08)
    assert np.all(np.abs(drift) <= 1e-3 * fs / 1800.0)
    # the drift: a straight line through the noise
    slope = np.polyfit(t * 1e-6, v[:, 0], 1)[0]
    assert slope == pytest.approx(drift[0], abs=4 * 2e-4 * fs / (20 * math.sqrt(len(t) / 12)))
    # cross-talk: a pure x force shows on y and z within +-2 % of the rated output per newton
    quiet = LoadCell(dataclasses.replace(cfg, noise_fs_rms=0.0, drift_fs_per_30min=0.0), stream(4, "loadcell"))
    g = quiet.nominal_volts_per_newton()
    vx = np.array(quiet.voltages((50.0, 0.0, 0.0))) - np.array(quiet.voltages((0.0, 0.0, 0.0)))
    assert abs(vx[1]) <= 0.02 * 50 * g and abs(vx[2]) <= 0.02 * 50 * g and vx[1] != 0.0


def test_load_cell_noise_depends_on_time_only():
    def run(extra):
        cell = LoadCell(LoadCellConfig(noise_fs_rms=1e-3), stream(2, "loadcell"), stream(2, "loadcell.noise"))
        out = []
        for t in range(0, 200_000, 12_500):
            for e in extra:
                cell.voltages((1.0, 2.0, 3.0), t + e)        # someone looking in between, in time order
            out.append(cell.voltages((1.0, 2.0, 3.0), t + 12_000))
        return out
    assert run([]) == run([100, 3_000, 7_000])


# -- the hardware plant as a whole --------------------------------------------------------------------
def _hardware_scripted_run(query_times):
    rig = Rig(P.rig_config("hardware", 9), patient=ConstantForce(6.0, -3.0))
    boot(rig)
    enable(rig, C.NODE_X, mode=C.MODE_PV)
    rig.gpio_write(C.ADC_PDWN, 1)
    schedule = [(100_000, 30_000), (400_000, -55_000), (650_000, 12_345), (900_000, 0)]
    for t, v in schedule:
        rig.clock.call_at(rig.now_us() + t, rig.drives[1].od.write, 0x60FF, 0, int(v).to_bytes(4, "little", signed=True))
    t0 = rig.now_us()
    for q in sorted(query_times):
        rig.clock.call_at(t0 + q, lambda: (rig.position_mm(), rig.gpio_read(C.LIMIT_X)))
    rig.run_for(1_200_000)
    d = rig.drives[1]
    return rig.axes["x"].pos_uc, d.motor.v, d.motor.v_meas, d.motor.integ, d.position_actual(), rig.position_mm()


@given(st.lists(st.integers(1, 1_199_999), max_size=20))
@settings(max_examples=8, deadline=None)
def test_observing_the_hardware_plant_does_not_change_its_trajectory(queries):
    assert _hardware_scripted_run(queries) == _hardware_scripted_run([])


def test_the_home_switch_sees_the_carriage():
    """The switch trips where the carriage (not the motor side) reaches it: with the play taken
    up against the home end, 25 um of motor travel later."""
    rc = P.rig_config("ideal+backlash", 1)
    rc = dataclasses.replace(rc, axis_x=dataclasses.replace(rc.axis_x, initial_mm=1.0))
    rig = Rig(rc)
    boot(rig)
    enable(rig, C.NODE_X)
    d = rig.drives[1]
    d.od.set(d.od.entry(0x60FF, 0), int(-0.5 * CPM))                       # -0.5 mm/s
    while not rig.switches["x"].pressed:
        rig.run_for(250)
    motor = rig.motor_position_mm()[0]
    # moving towards -x, the nut's +x face pushes the carriage: carriage = motor + 0.025 mm
    assert motor == pytest.approx(-0.025, abs=0.008)
