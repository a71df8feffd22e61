"""Admittance virtual dynamics (Eq. 1-3, Algorithm 2)."""
import numpy as np
import pytest
from hypothesis import given, strategies as st

from pygard._gard import ffi, lib
from pygard.errors import GardInvalidArgument, GardOutOfRange, check


def make(mass, damping, mu, v0=(0.0, 0.0)):
    p = ffi.new("gard_admittance_params_t *", {"mass_kg": mass, "damping_n_s_per_m": damping, "friction_mu": mu})
    a = ffi.new("gard_admittance_t *")
    a.v_mm_s = list(v0)
    return a, p


def step(a, p, f, dt=0.001):
    out = ffi.new("float[2]")
    check(lib.gard_admittance_step(a, p, list(f), dt, out), "admittance")
    return np.array([out[0], out[1]])


@given(st.floats(0.5, 50), st.floats(0, 50), st.floats(0.001, 0.5),
       st.floats(-300, 300), st.floats(-300, 300))
def test_zero_force_decays_to_rest_and_never_reverses(mass, damping, mu, vx, vy):
    a, p = make(mass, damping, mu, (vx, vy))
    v0 = np.array([vx, vy])
    prev = np.hypot(vx, vy)
    for _ in range(40000):
        v = step(a, p, (0, 0))
        s = np.hypot(*v)
        assert s <= prev + 1e-4
        assert v @ v0 >= 0
        prev = s
        if s == 0:
            break
    assert prev == 0.0


@given(st.floats(1, 30), st.floats(-20, 20), st.floats(-20, 20))
def test_constant_force_accelerates_at_f_over_m(mass, fx, fy):
    a, p = make(mass, 0.0, 0.0)
    for _ in range(500):
        v = step(a, p, (fx, fy))
    # Tustin: the first sample is averaged with the zero before it.
    expect = np.array([fx, fy]) / mass * 1000.0 * (0.5 - 0.0005)
    assert np.allclose(v, expect, rtol=2e-3, atol=1e-3)


@given(st.lists(st.tuples(st.floats(-30, 30), st.floats(-30, 30)), min_size=2, max_size=60),
       st.floats(1, 30), st.floats(0, 20), st.floats(0, 0.1))
def test_matches_equation_3_with_friction_on_the_magnitude(forces, mass, damping, mu):
    a, p = make(mass, damping, mu)
    v = np.zeros(2)
    f_last = np.zeros(2)
    dt = 0.001
    for f in forces:
        f = np.asarray(f)
        y = 1000 * dt / mass
        v = v * (1 - min(damping * dt / mass, 1)) + (f + f_last) / 2 * y
        s = np.hypot(*v)
        drop = 1000 * mu * 9.80665 * dt
        v = np.zeros(2) if s <= drop else v * (s - drop) / s
        f_last = f
        got = step(a, p, f)
        assert np.allclose(got, v, rtol=1e-4, atol=1e-3)


def test_bad_arguments_leave_the_state_unchanged():
    a, p = make(5.0, 0.0, 0.02, (10.0, 0.0))
    out = ffi.new("float[2]")
    for f, dt in [((np.nan, 0), 0.001), ((0, 0), 0.0), ((0, 0), np.inf)]:
        st_ = lib.gard_admittance_step(a, p, list(f), dt, out)
        assert st_ < 0
        assert a.v_mm_s[0] == 10.0
    p.mass_kg = 0.0
    with pytest.raises(GardOutOfRange):
        check(lib.gard_admittance_step(a, p, [0, 0], 0.001, out), "admittance")
    p.mass_kg = float("nan")
    with pytest.raises(GardInvalidArgument):
        check(lib.gard_admittance_step(a, p, [0, 0], 0.001, out), "admittance")
