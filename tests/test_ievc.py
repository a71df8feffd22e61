"""IEVC (Algorithm 1 + 4) properties, through the binding."""
import numpy as np
import pytest
from hypothesis import assume, given, strategies as st

from pygard import metrics
from pygard._gard import ffi, lib
from pygard.core import MotionRestrictionMap, RingCache
from pygard.errors import GardInvalidArgument, check

RINGS = RingCache(2, 40)


def ievc(m, p, v, lookahead=0.02, variant=0, brake=1600.0, centerline=0, wall=800.0):
    prm = ffi.new("gard_ievc_params_t *", {"lookahead_s": lookahead, "recovery_speed_mm_s": 10.0,
                                            "brake_mm_s2": brake, "wall_decel_mm_s2": wall,
                                            "variant": variant, "centerline": centerline})
    view = lib.gard_view_of_map(m.cdata)
    out = ffi.new("float[2]")
    flags = ffi.new("uint32_t *")
    check(lib.gard_ievc_step(prm, RINGS.cdata, m.cdata, ffi.new("gard_view_t *", view), list(p), list(v), out, flags),
          "ievc")
    return np.array([out[0], out[1]], dtype=np.float64), int(flags[0])


def random_map(draw, res):
    m = MotionRestrictionMap(int(60 / res), int(60 / res), res)
    for _ in range(draw(st.integers(1, 5))):
        if draw(st.booleans()):
            m.disc(draw(st.floats(5, 55)), draw(st.floats(5, 55)), draw(st.floats(0.5, 15)))
        else:
            pts = draw(st.lists(st.tuples(st.floats(5, 55), st.floats(5, 55)), min_size=2, max_size=5))
            m.polyline(pts, draw(st.floats(0.3, 4)))
    return m


@st.composite
def scene(draw):
    res = draw(st.sampled_from([0.1, 0.25, 0.5, 1.0]))
    m = random_map(draw, res)
    mask = m.to_mask()
    ys, xs = np.nonzero(mask)
    assume(len(xs) > 0)
    i = draw(st.integers(0, len(xs) - 1))
    p = ((xs[i] + draw(st.floats(0.01, 0.99))) * res, (ys[i] + draw(st.floats(0.01, 0.99))) * res)
    speed = draw(st.floats(0.01, 160))
    a = draw(st.floats(0, 2 * np.pi))
    v = (speed * np.cos(a), speed * np.sin(a))
    variant = draw(st.sampled_from([0, 1]))
    centerline = draw(st.sampled_from([0, 1]))
    return m, p, v, (variant, centerline)


@given(scene())
def test_output_never_faster_and_never_backward(s):
    m, p, v, (variant, centre) = s
    out, _ = ievc(m, p, v, variant=variant, centerline=centre)
    assert np.hypot(*out) <= np.hypot(*v) * (1 + 1e-5) + 1e-6
    assert out @ np.asarray(v) >= -1e-6


@given(scene())
def test_one_tick_never_ends_more_than_a_cell_inside_the_prohibited_area(s):
    m, p, v, (variant, centre) = s
    out, _ = ievc(m, p, v, variant=variant, centerline=centre)
    q = np.asarray(p) + out * 0.001
    assert metrics.distance_outside(m, q[None, :])[0] <= m.res_mm


@given(st.floats(0.6, 3.0), st.floats(-0.7, 0.7), st.sampled_from([1.0, -1.0]), st.floats(20, 160))
def test_distance_outside_decays(offset_mm, slant, side, speed):
    """Start off a straight 0.5 mm band and integrate ideally at 1 kHz: the
    distance to the band decays (paper Fig. 4) — exponentially when the circle
    reaches the band, at the recovery speed (10 mm/s) when it does not."""
    m = MotionRestrictionMap(800, 200, 0.25)
    m.rect(5, 24.75, 195, 25.25)
    p = np.array([40.0, 25.0 + side * (0.25 + offset_mm)])
    v = np.array([1.0, slant]) / np.hypot(1.0, slant) * speed
    d0 = metrics.distance_outside(m, p[None])[0]
    for _ in range(400):
        out, _ = ievc(m, p, v)
        p = p + out * 0.001
        v = out if np.hypot(*out) > 1e-3 else v
    assert metrics.distance_outside(m, p[None])[0] <= 0.05 * d0 + 1e-6


def test_blocked_head_on_and_recovery_far_outside():
    m = MotionRestrictionMap(400, 400, 0.25)
    m.rect(10, 49.5, 90, 50.5)
    out, flags = ievc(m, (50, 50.4), (0, 80))
    assert np.allclose(out, 0) and flags & 2  # BLOCKED
    out, flags = ievc(m, (50, 55), (60, 0))
    assert flags & 4 and out[1] < 0 and np.hypot(*out) == pytest.approx(10.0, rel=1e-4)  # RECOVERING
    out, flags = ievc(m, (50, 90), (60, 0))
    assert flags & 8 and np.allclose(out, 0)  # LOST


@given(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)),
       st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True)))
def test_arbitrary_inputs_give_a_finite_bounded_output_or_an_error(p, v):
    m = MotionRestrictionMap(100, 100, 0.5)
    m.disc(25, 25, 10)
    with np.errstate(over="ignore"):
        finite = np.all(np.isfinite(np.asarray(p + v, dtype=np.float32)))  # the C side sees float32
    if not finite:
        with pytest.raises(GardInvalidArgument):
            ievc(m, p, v)
        return
    out, _ = ievc(m, p, v)
    assert np.all(np.isfinite(out))
    # never faster than asked, but for the way back in at the recovery speed (10 mm/s here),
    # which runs without the user's help
    speed = np.hypot(*np.asarray(v, dtype=np.float32).astype(np.float64))
    assert np.hypot(*out) <= max(speed, 10.0) * 1.0001 + 1e-3


@given(st.floats(0.01, 160), st.floats(0, 2 * np.pi), st.floats(20, 40), st.floats(20, 40),
       st.sampled_from([0.1, 0.25, 1.0]))
def test_open_space_passes_v_unchanged(speed, angle, x, y, res):
    """Nothing restricts motion in open space: IEVC is the identity there
    (aiming at a discrete cell would bend free motion)."""
    m = MotionRestrictionMap(int(60 / res), int(60 / res), res)
    m.rect(0, 0, 60, 60)
    v = (speed * np.cos(angle), speed * np.sin(angle))
    out, flags = ievc(m, (x, y), v, wall=0.0)
    assert np.allclose(out, np.asarray(v, dtype=np.float32), rtol=1e-5, atol=1e-5)
    assert flags == 1 << 11  # FREE
