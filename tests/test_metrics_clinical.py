"""The clinical kinematic metrics (pygard.metrics.clinical, sparc, ldlj):
published reference values, each metric against an analytic profile, and
properties (invariances) on seeded random movements."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pygard import metrics as M
from pygard.errors import GardInvalidArgument

FS = 100.0


# -- the reference implementation's published values ---------------------------------
def test_sparc_and_ldlj_of_the_reference_gaussian():
    # Balasubramanian et al.'s README: t = np.arange(-1, 1, 0.01), exp(-5 t^2) at 100 Hz
    t = np.arange(-1, 1, 0.01)
    v = np.exp(-5 * t ** 2)
    assert M.sparc(v, 100.0) == pytest.approx(-1.41403, abs=5e-6)
    assert M.ldlj(v, 100.0) == pytest.approx(-5.81636, abs=5e-6)


def test_sparc_against_scipy_spectrum_of_a_gaussian():
    # An independent oracle: the magnitude spectrum by scipy.fft (rfft),
    # then the arc length by the paper's definition.
    import scipy.fft

    t = np.arange(-1.5, 1.5, 0.01)
    v = np.exp(-t ** 2 / (2 * 0.2 ** 2))
    nfft = 2 ** (int(np.ceil(np.log2(len(v)))) + 4)
    mag = np.abs(scipy.fft.rfft(v, nfft))
    f = scipy.fft.rfftfreq(nfft, 1 / FS)
    mag /= mag.max()
    sel = f <= 10.0
    f, mag = f[sel], mag[sel]
    idx = np.nonzero(mag >= 0.05)[0]
    f, mag = f[idx[0]:idx[-1] + 1], mag[idx[0]:idx[-1] + 1]
    want = -np.sum(np.hypot(np.diff(f) / (f[-1] - f[0]), np.diff(mag)))
    assert M.sparc(v, FS) == pytest.approx(want, rel=1e-12)


def test_smoothness_ranks_a_bell_above_two_submovements():
    t = np.arange(0, 2, 0.01)
    one = np.exp(-((t - 1) / 0.25) ** 2)
    two = np.exp(-((t - 0.6) / 0.15) ** 2) + np.exp(-((t - 1.4) / 0.15) ** 2)
    assert M.sparc(one, FS) > M.sparc(two, FS)
    assert M.ldlj(one, FS) > M.ldlj(two, FS)


def test_smoothness_of_no_movement_is_nan_and_bad_input_raises():
    assert math.isnan(M.sparc(np.zeros(50), FS))
    assert math.isnan(M.ldlj(np.zeros(50), FS))
    assert math.isnan(M.ldlj([1.0, 2.0], FS))
    for bad in ([[1.0, 2.0]], [1.0, float("nan"), 2.0]):
        with pytest.raises(GardInvalidArgument, match="speed"):
            M.sparc(bad, FS)
    with pytest.raises(GardInvalidArgument, match="fs"):
        M.ldlj([1.0, 2.0, 3.0], 0)


# -- analytic profiles ---------------------------------------------------------------
def min_jerk(a, b, t0, T, t):
    """Minimum-jerk reach from a to b starting at t0, lasting T."""
    tau = np.clip((t - t0) / T, 0.0, 1.0)
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    return np.asarray(a) + np.outer(s, np.asarray(b) - np.asarray(a))


def threshold_crossing(D, T, thr):
    """Times (from the start) at which a min-jerk reach of D mm in T s has
    speed thr: roots of 30 D/T (tau^2 - 2 tau^3 + tau^4) = thr."""
    c = thr * T / (30 * D)
    roots = np.roots([1, -2, 1, 0, -c])
    real = sorted(r.real * T for r in roots if abs(r.imag) < 1e-9 and 0 < r.real < 1)
    return real[0], real[-1]


REACH = dict(a=(300.0, 200.0), b=(420.0, 250.0), t0=0.7, T=1.2)
D = math.hypot(120.0, 50.0)


def reach_trial(**kw):
    t = np.arange(0, 3.0, 1 / FS)
    return t, min_jerk(REACH["a"], REACH["b"], REACH["t0"], REACH["T"], t)


def test_minimum_jerk_reach_gives_its_closed_form_metrics():
    t, p = reach_trial()
    k = M.clinical(t, p, target_mm=REACH["b"])
    on, off = threshold_crossing(D, REACH["T"], 5.0)
    v = k.values
    # peak of a min-jerk profile: 1.875 D / T, mid-movement
    assert v["peak_speed_mm_s"].value == pytest.approx(1.875 * D / REACH["T"], rel=2e-3)
    assert v["movement_time_s"].value == pytest.approx(off - on, abs=0.02)
    assert v["reaction_time_s"].value == pytest.approx(REACH["t0"] + on, abs=0.02)
    assert v["time_to_peak_s"].value == pytest.approx(REACH["T"] / 2 - on, abs=0.02)
    assert v["n_speed_peaks"].value == 1
    assert v["path_length_ratio"].value == pytest.approx(1.0, abs=2e-3)
    assert v["initial_direction_error_deg"].value == pytest.approx(0.0, abs=1e-6)
    assert v["endpoint_error_mm"].value < 0.2
    assert v["straight_line_rmse_mm"].value == pytest.approx(0.0, abs=1e-6)
    assert k.params["threshold_mm_s"] == 5.0 and k.params["cutoff_hz"] == 10.0


def test_reach_towards_a_wrong_point_gives_its_direction_and_endpoint_error():
    t = np.arange(0, 3.0, 1 / FS)
    a = np.array(REACH["a"])
    tgt = a + np.array([100.0, 0.0])
    ang = math.radians(25.0)
    end = a + 100.0 * np.array([math.cos(ang), math.sin(ang)])
    p = min_jerk(a, end, 0.5, 1.0, t)
    v = M.clinical(t, p, target_mm=tgt).values
    # (measured from the onset position, already a few tenths of a mm along the reach)
    assert v["initial_direction_error_deg"].value == pytest.approx(25.0, abs=0.1)
    assert v["endpoint_error_mm"].value == pytest.approx(np.hypot(*(end - tgt)), abs=0.2)
    # the straight segment to the target: the path's distance from it grows to
    # 100 sin 25 deg; as a closed form over the samples of the movement:
    assert v["straight_line_rmse_mm"].value > 10.0


def test_semicircular_path_has_ratio_pi_over_two_and_rms_r_over_root_two():
    # constant angular speed over a semicircle of radius r from a to b
    r, w = 60.0, math.pi / 2.0  # rad/s: 2 s for the half circle
    t = np.arange(0, 6.0, 1 / FS)
    th = np.clip((t - 2.0) * w, 0, math.pi)
    c = np.array([350.0, 250.0])
    p = np.column_stack([c[0] - r * np.cos(th), c[1] + r * np.sin(th)])
    v = M.clinical(t, p, target_mm=c + [r, 0.0]).values
    assert v["path_length_ratio"].value == pytest.approx(math.pi / 2, rel=5e-3)
    # distance to the chord r sin(theta), theta uniform in time: RMS r / sqrt(2)
    # (the low-pass rounds the abrupt start and stop: a few more samples near the chord)
    assert v["straight_line_rmse_mm"].value == pytest.approx(r / math.sqrt(2), rel=2e-2)
    # (a step in speed: the Butterworth's overshoot at the abrupt start)
    assert v["peak_speed_mm_s"].value == pytest.approx(r * w, rel=5e-2)


def test_two_submovements_give_two_speed_peaks():
    t = np.arange(0, 4.0, 1 / FS)
    a, mid, b = np.array([300.0, 200.0]), np.array([360.0, 200.0]), np.array([420.0, 200.0])
    p = np.where((t < 2.0)[:, None], min_jerk(a, mid, 0.5, 1.0, t), min_jerk(mid, b, 2.1, 1.0, t))
    assert M.clinical(t, p, target_mm=b).values["n_speed_peaks"].value == 2


def test_tracking_error_and_paper_mae_against_a_circle():
    from pygard import maps

    R, delta = 100.0, 0.8
    t = np.arange(0, 8.0, 1 / FS)
    a = 2 * np.pi * t / 8.0
    c = np.array([325.0, 275.0])
    p = c + (R + delta) * np.column_stack([np.cos(a), np.sin(a)])
    ideal = c + R * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 4000, endpoint=False)),
                                     np.sin(np.linspace(0, 2 * np.pi, 4000, endpoint=False))])
    band, res = 0.5, 0.25
    m = maps.from_implicit(maps.circle(R, tuple(c)), band, (210, 440, 160, 390), res)
    v = M.clinical(t, p, path_mm=ideal, path_closed=True, mrm=m).values
    assert v["tracking_error_mm"].value == pytest.approx(delta, abs=1e-3)
    # outside the band by delta - band / 2, up to the cells' squares
    assert v["paper_mae_mm"].value == pytest.approx(delta - band / 2, abs=res)


def test_rom_areas_of_a_traced_circle_and_square():
    R = 80.0
    t = np.arange(0, 10.0, 1 / FS)
    a = 2 * np.pi * t / 10.0
    p = np.array([325.0, 275.0]) + R * np.column_stack([np.cos(a), np.sin(a)])
    v = M.clinical(t, p).values
    assert v["rom_hull_area_mm2"].value == pytest.approx(math.pi * R * R, rel=2e-3)
    # the fan fill on 0.5 mm cells: the area within a perimeter's band of cells
    assert abs(v["rom_map_area_mm2"].value - math.pi * R * R) <= 2 * math.pi * R * M.ROM_RES_MM
    side = 100.0
    s = np.linspace(0, 4, 1000, endpoint=False)
    sq = np.array([300.0, 200.0]) + side * np.column_stack([
        np.clip(s, 0, 1) - np.clip(s - 2, 0, 1), np.clip(s - 1, 0, 1) - np.clip(s - 3, 0, 1)])
    v = M.clinical(np.arange(1000) / FS, sq).values
    assert v["rom_hull_area_mm2"].value == pytest.approx(side * side, rel=1e-2)


def test_interaction_force_mean_and_peak():
    t = np.arange(0, 5.0, 1 / FS)
    p = np.column_stack([300 + 20 * t, 200 + 0 * t])
    f = np.column_stack([3.0 * np.ones_like(t), 4.0 * np.ones_like(t)])
    v = M.clinical(t, p, f).values
    assert v["mean_force_n"].value == pytest.approx(5.0, rel=1e-9)
    assert v["peak_force_n"].value == pytest.approx(5.0, rel=1e-9)
    # |F| = 6 |sin(2 pi 0.5 t)|, well inside the 10 Hz pass band: mean 2 A / pi
    f2 = np.column_stack([6.0 * np.sin(np.pi * t), 0 * t])
    v = M.clinical(t, p, f2).values
    assert v["mean_force_n"].value == pytest.approx(12 / math.pi, rel=2e-2)
    assert v["peak_force_n"].value == pytest.approx(6.0, rel=1e-2)


# -- no movement, broken telemetry --------------------------------------------------------
@pytest.mark.parametrize("case", ["still", "empty", "one", "nan", "slow"])
def test_no_movement_gives_nan_with_a_reason_never_an_exception(case):
    t = np.arange(0, 2.0, 1 / FS)
    p = np.tile([300.0, 200.0], (len(t), 1))
    if case == "empty":
        t, p = t[:0], p[:0]
    elif case == "one":
        t, p = t[:1], p[:1]
    elif case == "nan":
        p = np.full_like(p, np.nan)
    elif case == "slow":
        p = p + np.column_stack([2.0 * t, 0 * t])  # 2 mm/s: below the 5 mm/s threshold
    k = M.clinical(t, p, target_mm=(400.0, 200.0))
    for name in ("movement_time_s", "peak_speed_mm_s", "sparc", "ldlj", "path_length_ratio"):
        assert math.isnan(k.values[name].value) and "no movement" in k.values[name].reason
    assert list(k.values) == list(M.METRIC_INFO)


def test_what_does_not_apply_says_why():
    t, p = reach_trial()
    v = M.clinical(t, p).values
    assert "no target" in v["endpoint_error_mm"].reason
    assert "path" in v["tracking_error_mm"].reason
    assert "map" in v["paper_mae_mm"].reason
    assert "force" in v["mean_force_n"].reason
    assert "line" in v["rom_hull_area_mm2"].reason


def test_bad_arguments_raise_and_name_the_problem():
    t, p = reach_trial()
    with pytest.raises(GardInvalidArgument, match="threshold"):
        M.clinical(t, p, threshold_mm_s=0)
    with pytest.raises(GardInvalidArgument, match="pos_mm"):
        M.clinical(t, p[:-1])
    with pytest.raises(GardInvalidArgument, match="target"):
        M.clinical(t, p, target_mm=(1.0, float("inf")))
    with pytest.raises(GardInvalidArgument, match="path_mm"):
        M.clinical(t, p, path_mm=[[1.0, 2.0]])


def test_dropped_rows_are_interpolated_not_skipped_time():
    t, p = reach_trial()
    full = M.clinical(t, p, target_mm=REACH["b"]).values
    keep = np.ones(len(t), dtype=bool)
    keep[::7] = False  # one TPDO set in seven lost
    gappy = M.clinical(t[keep], p[keep], target_mm=REACH["b"]).values
    assert gappy["movement_time_s"].value == pytest.approx(full["movement_time_s"].value, abs=0.02)
    assert gappy["peak_speed_mm_s"].value == pytest.approx(full["peak_speed_mm_s"].value, rel=1e-2)


# -- properties ---------------------------------------------------------------------------
@st.composite
def movements(draw):
    """A seeded sum of 1-3 minimum-jerk submovements with rest before and after."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    n_sub = draw(st.integers(1, 3))
    t = np.arange(0, 1.0 + 1.4 * n_sub + 0.8, 1 / FS)
    p = np.tile(rng.uniform(100, 500, 2), (len(t), 1))
    start = 0.5
    for _ in range(n_sub):
        T = rng.uniform(0.5, 1.2)
        d = rng.uniform(-120, 120, 2)
        p = p + min_jerk((0.0, 0.0), d, start, T, t)
        start += T + rng.uniform(0.0, 0.2)
    target = p[-1] + rng.uniform(-20, 20, 2)
    force = rng.normal(0, 2, (len(t), 2))
    return t, p, target, force


def _finite(values):
    return {k: m.value for k, m in values.items() if m.ok}


@settings(max_examples=25)
@given(movements(), st.floats(0, 2 * math.pi), st.floats(-200, 200), st.floats(-200, 200))
def test_metrics_do_not_change_under_a_rigid_motion(mv, angle, dx, dy):
    t, p, target, force = mv
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    shift = np.array([dx, dy])
    a = M.clinical(t, p, force, target_mm=target).values
    b = M.clinical(t, p @ rot.T + shift, force @ rot.T, target_mm=rot @ target + shift).values
    for name, va in _finite(a).items():
        if name == "rom_map_area_mm2":  # rasterized: a rotation moves the cell edges
            assert b[name].value == pytest.approx(va, rel=0.05, abs=200)
        else:
            assert b[name].value == pytest.approx(va, rel=1e-6, abs=1e-6), name


@settings(max_examples=25)
@given(movements(), st.floats(0.2, 5.0))
def test_metrics_scale_with_space_when_the_threshold_does(mv, k):
    t, p, target, force = mv
    a = M.clinical(t, p, target_mm=target).values
    b = M.clinical(t, p * k, target_mm=target * k, threshold_mm_s=5.0 * k).values
    scale = {"peak_speed_mm_s": k, "endpoint_error_mm": k, "straight_line_rmse_mm": k, "rom_hull_area_mm2": k * k}
    for name, va in _finite(a).items():
        if name == "rom_map_area_mm2":
            continue
        assert b[name].value == pytest.approx(va * scale.get(name, 1.0), rel=1e-6, abs=1e-9), name


@given(st.floats(0.05, 0.4), st.floats(0.1, 50.0))
def test_smoothness_is_amplitude_invariant_and_nearly_duration_invariant(sigma, amp):
    t = np.arange(-4 * sigma, 4 * sigma, 1 / FS)
    v = np.exp(-t ** 2 / (2 * sigma ** 2))
    assert M.sparc(amp * v, FS) == pytest.approx(M.sparc(v, FS), rel=1e-9)
    assert M.ldlj(amp * v, FS) == pytest.approx(M.ldlj(v, FS), rel=1e-9)
    # the same bell twice as long: dimensionless, up to sampling
    t2 = np.arange(-8 * sigma, 8 * sigma, 1 / FS)
    v2 = np.exp(-t2 ** 2 / (2 * (2 * sigma) ** 2))
    assert M.sparc(v2, FS) == pytest.approx(M.sparc(v, FS), abs=0.03)
    assert M.ldlj(v2, FS) == pytest.approx(M.ldlj(v, FS), abs=0.05)


@given(st.lists(st.floats(0, 300), min_size=2, max_size=400))
def test_smoothness_of_a_profile_and_its_reverse_is_the_same(v):
    v = np.asarray(v)
    a, b = M.sparc(v, FS), M.sparc(v[::-1], FS)
    assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12)
    a, b = M.ldlj(v, FS), M.ldlj(v[::-1], FS)
    assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9)


@settings(max_examples=25, suppress_health_check=[HealthCheck.data_too_large])
@given(st.integers(0, 120), st.data())  # 5 floats a row: longer traces exceed hypothesis' entropy
def test_any_telemetry_gives_every_metric_a_value_or_a_reason(n, data):
    """Random, broken telemetry: NaN, huge and repeated times, positions and
    forces: never an exception, every NaN has a reason."""
    vals = st.floats(allow_nan=True, allow_infinity=True, width=64)
    t = np.sort(np.array(data.draw(st.lists(st.one_of(st.floats(0, 100), vals), min_size=n, max_size=n)),
                         dtype=float))
    p = np.array(data.draw(st.lists(st.tuples(st.one_of(st.floats(-1e3, 1e3), vals),
                                              st.one_of(st.floats(-1e3, 1e3), vals)), min_size=n, max_size=n)),
                 dtype=float).reshape(n, 2)
    f = np.array(data.draw(st.lists(st.tuples(vals, vals), min_size=n, max_size=n)), dtype=float).reshape(n, 2)
    with np.errstate(all="ignore"):
        k = M.clinical(t, p, f, target_mm=(0.0, 0.0), path_mm=[[0.0, 0.0], [100.0, 0.0]])
    assert list(k.values) == list(M.METRIC_INFO)
    for name, m in k.values.items():
        assert (m.reason is None) == (not math.isnan(m.value)), (name, m)
