"""Hand-force models."""

import math
import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gard_emulator import Rig, RigConfig
from gard_emulator.patient import (ConstantForce, ForceNoise, HoldAtPoints, PushIntoWall, PushToward, Schedule,
                              Scripted, SpringHand, circle, polyline)
from gard_emulator.seeding import stream


def _attach(m, seed=0):
    m.attach(lambda name: stream(seed, name))
    return m


def test_spring_hand_pulls_towards_its_target_and_saturates():
    h = _attach(SpringHand(lambda t: (100.0, 50.0), stiffness_n_per_mm=0.5, damping_n_s_per_mm=0.1, max_force_n=40.0))
    fx, fy, fz = h.force(0, 90.0, 50.0, 0.0, 0.0)
    assert (fx, fy, fz) == pytest.approx((5.0, 0.0, 0.0))
    fx, fy, _ = h.force(0, 100.0, 50.0, 10.0, 0.0)            # damping against own motion
    assert fx == pytest.approx(-1.0) and fy == 0.0
    fx, fy, _ = h.force(0, 0.0, -50.0, 0.0, 0.0)
    assert math.hypot(fx, fy) == pytest.approx(40.0)


@pytest.mark.parametrize("level", [3.8, 7.7])
def test_injected_noise_is_uniform_within_the_level(level):
    n = _attach(ForceNoise(level))
    xs, ys = [], []
    for k in range(4000):
        fx, fy, fz = n.force(k * 12_500, 0, 0, 0, 0)
        xs.append(fx)
        ys.append(fy)
        assert fz == 0.0
    for s in (xs, ys):
        assert max(map(abs, s)) <= level
        assert abs(statistics.fmean(s)) < 0.1 * level
        assert statistics.pstdev(s) == pytest.approx(level / math.sqrt(3), rel=0.05)
    assert n.rms_n == pytest.approx(level / math.sqrt(3))
    assert abs(statistics.correlation(xs, ys)) < 0.05


def test_zero_noise_level_is_silent():
    n = _attach(ForceNoise(0.0))
    assert n.force(123, 0, 0, 0, 0) == (0.0, 0.0, 0.0)


@given(st.lists(st.integers(0, 1_000_000), min_size=1, max_size=40))
@settings(max_examples=40, deadline=None)
def test_noise_value_depends_only_on_time(extra):
    probes = [0, 12_499, 12_500, 300_000, 999_999]
    a = _attach(ForceNoise(3.8), seed=4)
    ref = [a.force(t, 0, 0, 0, 0) for t in probes]
    b = _attach(ForceNoise(3.8), seed=4)
    for t in sorted(set(extra + probes)):
        v = b.force(t, 0, 0, 0, 0)
        if t in probes:
            assert v == ref[probes.index(t)]


def test_noise_is_held_over_one_adc_period():
    n = _attach(ForceNoise(7.7))
    first, last, nxt = (n.force(t, 0, 0, 0, 0) for t in (12_500, 24_999, 25_000))   # time only moves on
    assert first == last and nxt != last


def test_hold_at_points_targets_and_windows():
    pts = [(110.0, 100.0), (100.0, 130.0)]
    h = _attach(HoldAtPoints(pts, start=(100.0, 100.0), move_s=1.0, hold_s=2.0))
    wins = h.hold_windows()
    assert wins == [(1.0, 3.0, pts[0]), (4.0, 6.0, pts[1])]
    for start, end, p in wins:
        for t in (start, (start + end) / 2, end - 1e-6):
            assert h.target(t) == pytest.approx(p)
    mid = h.target(0.5)
    assert 100.0 < mid[0] < 110.0 and mid[1] == 100.0


def test_push_into_wall_and_push_toward():
    w = PushIntoWall(90.0, 20.0, ramp_s=0.1, t0_s=1.0, duration_s=2.0)
    assert w.force(500_000, 0, 0, 0, 0) == (0.0, 0.0, 0.0)
    assert w.force(1_050_000, 0, 0, 0, 0)[1] == pytest.approx(10.0)
    fx, fy, _ = w.force(2_000_000, 0, 0, 0, 0)
    assert abs(fx) < 1e-12 and fy == pytest.approx(20.0)
    assert w.force(3_500_000, 0, 0, 0, 0) == (0.0, 0.0, 0.0)
    p = PushToward((10.0, 0.0), 5.0, ramp_s=0.0)
    assert p.force(1, 0.0, 0.0, 0, 0) == pytest.approx((5.0, 0.0, 0.0))
    assert p.force(1, 10.0, 0.2, 0, 0) == (0.0, 0.0, 0.0)       # arrived


def test_sum_schedule_and_scripted():
    m = _attach(ConstantForce(1.0, 2.0, 3.0) + Scripted(lambda t, x, y, vx, vy: (x, y)))
    assert m.force(0, 10.0, 20.0, 0, 0) == (11.0, 22.0, 3.0)
    s = _attach(Schedule([(1.0, ConstantForce(5.0)), (2.0, ConstantForce(-5.0))]))
    assert [s.force(t, 0, 0, 0, 0)[0] for t in (500_000, 1_500_000, 2_500_000)] == [0.0, 5.0, -5.0]


def test_paths():
    c = circle((0.0, 0.0), 10.0, 4.0)
    assert c(0.0) == pytest.approx((10.0, 0.0)) and c(1.0) == pytest.approx((0.0, 10.0), abs=1e-9)
    p = polyline([(0, 0), (10, 0), (10, 10)], speed_mm_s=10.0)
    assert p(0.5) == pytest.approx((5.0, 0.0)) and p(1.5) == pytest.approx((10.0, 5.0))
    assert p(100.0) == (10.0, 10.0)


def test_rig_measures_the_hand_force_through_load_cell_and_adc():
    rig = Rig(RigConfig(seed=0), patient=ConstantForce(12.0, -7.0, 20.0))
    f = rig.hand_force()
    assert f == (12.0, -7.0, 20.0)
    v = rig.bridge_volts(rig.now_us())
    lc = rig.loadcell
    assert v[0] - lc.zero_v[0] == pytest.approx(12.0 * lc.nominal_volts_per_newton())
    with pytest.raises(TypeError):
        rig.set_patient("a hand")
