"""Axis (non-backdrivable, end stops, encoder), limit switch (hysteresis, bounce, faults), load cell."""

import math
import statistics

import numpy as np
import pytest
from emu_helpers import boot, enable, sdo_write
from hypothesis import given, settings
from hypothesis import strategies as st

from gard_emulator import Rig, RigConfig
from gard_emulator import contract as C
from gard_emulator.axis import UC_PER_COUNT, Axis, AxisConfig
from gard_emulator.limit_switch import LimitSwitch, LimitSwitchConfig
from gard_emulator.loadcell import RATED_10KG_N, LoadCell, LoadCellConfig
from gard_emulator.patient import ConstantForce
from gard_emulator.seeding import stream

CPM = C.counts_per_mm()


@given(st.floats(-2000, 2000), st.floats(-2000, 2000), st.booleans())
@settings(max_examples=25, deadline=None)
def test_user_force_never_moves_the_axis(fx, fy, enabled):
    rig = Rig(RigConfig(seed=1), patient=ConstantForce(fx, fy, 30.0))
    boot(rig)
    if enabled:
        enable(rig, C.NODE_X)          # enabled, target velocity 0: the drive holds still
    rig.gpio_write(C.ADC_PDWN, 1)      # ADCs sample the force, and its torque load reaches the drives
    rig.run_for(300_000)
    assert rig.position_mm() == (100.0, 100.0)
    assert rig.axes["x"].encoder_counts() == 0


@given(st.lists(st.integers(-10**12, 10**12), min_size=1, max_size=30))
@settings(max_examples=60, deadline=None)
def test_hard_stops_bound_the_travel_and_encoder_quantises(moves):
    ax = Axis(AxisConfig(travel_mm=650.0, initial_mm=100.0))
    start_counts = ax.pos_uc // UC_PER_COUNT
    for d in moves:
        blocked = ax.move(d)
        assert ax.stop_min_uc <= ax.pos_uc <= ax.stop_max_uc
        assert blocked == ax.at_stop
        assert ax.encoder_counts() == math.floor(ax.pos_uc / UC_PER_COUNT) - start_counts
    assert -3.0 <= ax.position_mm <= 653.0


def test_a_jammed_axis_does_not_move():
    ax = Axis(AxisConfig())
    ax.jammed = True
    assert ax.move(10**9) is True and ax.position_mm == 100.0


def _scripted_run(query_times):
    """Same commands; optionally observe the rig at extra instants.  Returns the final state bits."""
    rig = Rig(RigConfig(seed=9))
    boot(rig)
    enable(rig, C.NODE_X, mode=C.MODE_PV)
    schedule = [(100_000, 30_000), (400_000, -55_000), (650_000, 12_345), (900_000, 0)]
    for t, v in schedule:
        rig.clock.call_at(rig.now_us() + t, rig.drives[1].od.write, 0x60FF, 0, int(v).to_bytes(4, "little", signed=True))
    t0 = rig.now_us()
    for q in sorted(query_times):
        rig.clock.call_at(t0 + q, lambda: (rig.position_mm(), rig.gpio_read(C.LIMIT_X), rig.hand_force()))
    rig.run_for(1_200_000)
    d = rig.drives[1]
    return rig.axes["x"].pos_uc, d.motor.v, d.position_actual()


@given(st.lists(st.integers(1, 1_199_999), max_size=25))
@settings(max_examples=15, deadline=None)
def test_observing_the_rig_does_not_change_its_trajectory(queries):
    assert _scripted_run(queries) == _scripted_run([])


def _switch(**kw):
    kw.setdefault("bounce_pairs_max", 0)
    kw.setdefault("repeatability_mm", 0.0)
    ax = Axis(AxisConfig())
    return LimitSwitch(LimitSwitchConfig(**kw), ax.uc_per_mm, stream(0, "sw")), ax.uc_per_mm


def test_trip_point_and_hysteresis():
    sw, upm = _switch(trip_mm=0.0, hysteresis_mm=0.1)
    levels = []
    for t, x in enumerate([1.0, 0.01, 0.0, -0.5, 0.05, 0.099, 0.1, 0.05, 0.0]):
        sw.check(t, int(round(x * upm)))
        levels.append(sw.level(t))
    assert levels == [0, 0, 1, 1, 1, 1, 0, 0, 1]


def test_contact_bounce_is_brief_and_settles_on_the_new_level():
    for seed in range(20):
        ax = Axis(AxisConfig())
        sw = LimitSwitch(LimitSwitchConfig(bounce_pairs_max=3, bounce_max_us=2000), ax.uc_per_mm,
                         stream(seed, "sw"))
        sw.check(1000, -int(ax.uc_per_mm))
        seq = [sw.level(t) for t in range(1000, 3100)]
        assert seq[0] == 1 and seq[-1] == 1
        flips = sum(1 for a, b in zip(seq, seq[1:]) if a != b)
        assert flips % 2 == 0 and flips <= 6
        assert all(v == 1 for v in seq[2001:])     # bounce over within 2 ms


def test_bounce_is_seeded():
    def trace(seed):
        ax = Axis(AxisConfig())
        sw = LimitSwitch(LimitSwitchConfig(), ax.uc_per_mm, stream(seed, "sw"))
        sw.check(0, -int(ax.uc_per_mm))
        return [sw.level(t) for t in range(0, 2500, 7)]
    assert trace(1) == trace(1)
    assert any(trace(1) != trace(s) for s in range(2, 6))


def test_stuck_open_and_stuck_closed():
    sw, upm = _switch()
    sw.check(0, -int(upm))
    sw.set_fault("stuck_open")
    assert sw.level(10) == 0
    sw.set_fault("stuck_closed")
    sw.check(20, int(100 * upm))
    assert sw.level(30) == 1
    sw.set_fault(None)
    assert sw.level(40) == 0
    with pytest.raises(ValueError):
        sw.set_fault("welded")


def test_trip_point_repeatability():
    ax = Axis(AxisConfig())
    sw = LimitSwitch(LimitSwitchConfig(repeatability_mm=0.002, bounce_pairs_max=0), ax.uc_per_mm, stream(3, "sw"))
    trips = []
    for k in range(300):
        trips.append(sw.trip_point_mm)
        sw.check(2 * k, -int(ax.uc_per_mm))
        sw.check(2 * k + 1, int(ax.uc_per_mm))
    assert statistics.pstdev(trips) == pytest.approx(0.002, rel=0.2)


def test_load_cell_rated_output_and_linearity():
    lc = LoadCell(LoadCellConfig(zero_balance_fs=0.0), stream(0, "lc"))
    vx, vy, vz = lc.voltages((RATED_10KG_N, -RATED_10KG_N / 2, 0.0))
    assert vx == pytest.approx(5e-3) and vy == pytest.approx(-2.5e-3) and vz == 0.0


@given(st.tuples(*[st.floats(-200, 200)] * 3), st.tuples(*[st.floats(-200, 200)] * 3))
@settings(max_examples=50, deadline=None)
def test_load_cell_is_affine(f1, f2):
    lc = LoadCell(LoadCellConfig(crosstalk=0.02, sensitivity_tolerance=0.05), stream(1, "lc"))
    v1, v2 = np.array(lc.voltages(f1)), np.array(lc.voltages(f2))
    vs = np.array(lc.voltages(tuple(a + b for a, b in zip(f1, f2))))
    v0 = np.array(lc.voltages((0.0, 0.0, 0.0)))
    assert np.allclose(vs - v0, (v1 - v0) + (v2 - v0), atol=1e-12)


def test_zero_balance_is_within_its_band():
    for seed in range(10):
        lc = LoadCell(LoadCellConfig(zero_balance_fs=0.01), stream(seed, "lc"))
        assert all(abs(z) <= 0.01 * 5e-3 for z in lc.zero_v)


def test_drive_homing_overshoot_limit_is_inside_the_switch_overtravel():
    """Default homing speed and acceleration stop well before the hard stop behind the switch."""
    rig = Rig(RigConfig(seed=0))
    boot(rig)
    d = rig.drives[1]
    v = d.od.value(0x6099, 1)
    a = d.od.value(0x609A)
    assert v * v / (2 * a) / CPM < rig.axes["x"].config.stop_margin_mm / 2
    assert sdo_write(rig, 1, 0x6099, 1, v, 4) is None
