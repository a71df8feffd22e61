"""Spring Force Map and Impedance Controller (§5.3, Algorithm 3)."""
import numpy as np
import pytest
from hypothesis import given, strategies as st

from pygard.sim import experiments
from pygard import metrics
from pygard._gard import ffi, lib
from pygard.core import MotionRestrictionMap, SpringForceMap
from pygard.errors import GardInvalidArgument, GardStateError, check


def band_map(res=0.25):
    m = MotionRestrictionMap(int(100 / res), int(100 / res), res)
    m.rect(10, 49.5, 90, 50.5)
    return m


@pytest.mark.parametrize("method", ["distance", "paper"])
@given(depth=st.lists(st.floats(0.0, 14.0), min_size=2, max_size=12), x=st.floats(30, 70))
def test_zero_inside_grows_with_depth_points_back(method, depth, x):
    m = band_map()
    s = SPRINGS[method]
    zone = s.zone_mm
    for y_in in (49.7, 50.0, 50.3):
        assert s.sample(x, y_in)[0] == 0.0
    depth = sorted(depth)
    fr = [s.sample(x, 50.5 + d)[0] for d in depth]
    assert all(b >= a - 1e-6 for a, b in zip(fr, fr[1:]))  # monotone with depth
    for d, f in zip(depth, fr):
        if d >= zone + 0.5:
            assert f == 1.0
        if 0.5 < d < zone - 0.5:
            frac, grad = s.sample(x, 50.5 + d)
            assert 0 < frac < 1
            assert grad[1] > 0  # so the force -grad points back toward the band


SPRINGS = {meth: SpringForceMap(band_map(), 6.0, method=meth) for meth in ("distance", "paper")}


@given(st.lists(st.tuples(st.floats(0, 100), st.floats(0, 100), st.floats(0.5, 20), st.booleans()),
                min_size=1, max_size=4),
       st.sampled_from(["distance", "paper"]), st.sampled_from([0, 1]))
def test_local_update_after_an_edit_equals_a_full_rebuild(edits, method, shift):
    m = band_map(0.5)
    s = SpringForceMap(m, 5.0, shift=shift, method=method)
    for (x, y, r, perm) in edits:
        s.update(m.disc(x, y, r, perm))
    full = SpringForceMap(m, 5.0, shift=shift, method=method)
    assert np.array_equal(s.to_array(), full.to_array())


def impedance(s, p, v, f_in, k=1.0, c=0.0):
    prm = ffi.new("gard_impedance_params_t *", {"k_n_per_mm": k, "c_n_s_per_mm": c})
    fo = ffi.new("float[2]")
    sp = ffi.new("float[2]")
    flags = ffi.new("uint32_t *")
    check(lib.gard_impedance_step(prm, s.cdata, list(p), list(v), list(f_in), fo, sp, flags), "impedance")
    return np.array([sp[0], sp[1]]), int(flags[0])


@given(st.floats(-5.5, 5.5).filter(lambda d: abs(d) > 0.6), st.floats(30, 70))
def test_spring_force_points_toward_the_permitted_area_with_hooke_magnitude(d, x):
    s = SPRINGS["distance"]
    y = 50.0 + d
    f, flags = impedance(s, (x, y), (0, 0), (0, 0), k=2.0)
    assert flags & (1 << 7)
    assert np.sign(f[1]) == -np.sign(d) and abs(f[0]) < 1e-3 * abs(f[1]) + 1e-6
    depth = abs(d) - 0.5
    # K * distance, to the quantisation and the cell size
    assert abs(np.hypot(*f) - 2.0 * depth) <= 2.0 * (0.25 + 6.0 / 255)


def test_damper_opposes_motion_along_the_spring_direction():
    s = SPRINGS["distance"]
    still, _ = impedance(s, (50, 53), (0, 0), (0, 0), k=1.0, c=0.5)
    toward, _ = impedance(s, (50, 53), (0, -20), (0, 0), k=1.0, c=0.5)
    away, _ = impedance(s, (50, 53), (0, 20), (0, 0), k=1.0, c=0.5)
    assert toward[1] > still[1] > away[1]  # still[1] < 0: pulls toward y = 50


def test_hold_experiment_hooke_r2_figure_10():
    """Fig. 10: a 14 cm zone around a permitted centre; the Hooke-exact field
    must reach R^2 >= 0.999; the paper's convolution field is measured too."""
    d = experiments.run_spring_zone("distance")
    assert d["r2"] >= 0.999
    assert d["k_fit_n_per_mm"] == pytest.approx(0.1, rel=0.05)
    p = experiments.run_spring_zone("paper")
    assert 0.99 < p["r2"] < 1.0


def test_soft_mode_needs_a_built_field_and_errors_are_clear():
    m = band_map()
    with pytest.raises(GardInvalidArgument, match="method"):
        SpringForceMap(m, 6.0, method="gauss")
    with pytest.raises(GardInvalidArgument, match="shift"):
        SpringForceMap(m, 6.0, shift=7)
    s = SpringForceMap(m, 6.0, pool_tiles=0, build=False)
    with pytest.raises(Exception, match="not enough caller memory"):
        s.build()
    assert not s.valid
    with pytest.raises(GardStateError):
        s.update(m.disc(10, 10, 1))
