"""The paper's examples and figures, reproduced on the core with the plant
model (speed/acceleration-limited drives with a 2 ms velocity-loop lag).
Each target is the paper's number; see docs/experiments.md for the setup."""
import numpy as np
import pytest

from pygard.sim import experiments as E
from pygard import maps, metrics
from pygard.core import ControlParams, Controller, Plant


def test_explicit_tangential_marching_spirals_out_but_ievc_stays_within_a_cell():
    """§5.1: marching along the local tangent accumulates error outward on a
    circle; IEVC on the circle's map stays within one cell over 10 laps."""
    r0, speed, dt, res = 25.0, 100.0, 0.001, 0.25
    laps = 10
    n = int(laps * 2 * np.pi * r0 / speed / dt)
    # explicit: velocity = speed * tangent at the current position, same plant
    plant = Plant()
    pos = np.array([325.0 + r0, 275.0])
    vel = np.zeros(2)
    radii = []
    for _ in range(n):
        rvec = pos - (325.0, 275.0)
        tangent = np.array([-rvec[1], rvec[0]]) / np.hypot(*rvec)
        cmd = speed * tangent
        dv = np.clip((cmd - vel) * dt / plant.tau_s, -plant.a_max_mm_s2 * dt, plant.a_max_mm_s2 * dt)
        v1 = vel + dv
        pos = pos + 0.5 * (vel + v1) * dt
        vel = v1
        radii.append(np.hypot(*(pos - (325.0, 275.0))))
    radii = np.array(radii)
    assert radii[-1] - r0 > 1.0  # spirals outward by more than a millimetre
    assert np.all(np.diff(radii[:: n // 20]) > 0)

    m = maps.from_implicit(maps.circle(r0, (325.0, 275.0)), 0.5, (290, 360, 240, 310), res)
    c = Controller(m, ControlParams(path_speed_mm_s=speed, path_dir=(0, 1)))
    c.set_mode("powered", (325.0 + r0, 275.0))
    tr = c.run(n, dt, (325.0 + r0, 275.0))
    dev = np.abs(np.hypot(*(tr.pos_mm - (325.0, 275.0)).T) - r0)
    assert dev.max() <= 0.25 + res  # half the band plus one cell
    assert metrics.distance_outside(m, tr.pos_mm).max() <= res
    path = np.sum(np.hypot(*np.diff(tr.pos_mm, axis=0).T))
    assert path > 0.97 * laps * 2 * np.pi * r0


@pytest.mark.parametrize("shape", ["lemniscate", "circle", "hand_closed", "hand_line"])
def test_powered_mode_error_fig6(shape):
    r = E.run_powered(shape, laps_s=10.0)
    assert r["mae_mm"] <= E.PAPER["powered_mae_mm"][shape]
    assert r["ideal_mean_mm"] < 0.1  # centre-line distance, not hidden by the band
    assert r["path_mm"] > 0.95 * 50.0 * 10.0  # it really moved at the set speed


@pytest.mark.parametrize("mass", [5, 10, 15, 20, 25, 30])
def test_transparent_velocity_mae_table2(mass):
    r = E.run_transparent_mass(mass, seconds=8.0)
    px, py = E.PAPER["transparent_vel_mae_mm_s"][mass]
    ex, ey = r["vel_mae_mm_s"]
    assert ex <= px and ey <= py


@pytest.mark.parametrize("shape", ["circle", "hand"])
@pytest.mark.parametrize("noise", [0.0, 3.8, 7.7])
def test_aan_hard_boundary_with_noise_table3(shape, noise):
    r = E.run_aan_hard(shape, noise, seconds=8.0)
    assert r["mae_mm"] <= E.PAPER["aan_hard_mae_mm"][(shape, noise)]
    assert r["mean_speed_mm_s"] > 20.0  # the subject really moved along it


def test_rom_then_transparent_never_leaves_the_range_fig8():
    r = E.run_rom(seconds=6.0)
    assert r["push_fraction"] > 0.2  # the hand does push against the boundary
    assert r["max_outside_mm"] <= 0.25


def test_robot_guided_path_following():
    r = E.run_guided(seconds=10.0, speed_mm_s=30.0)
    assert r["max_outside_mm"] <= 0.25
    assert r["mean_speed_mm_s"] == pytest.approx(30.0, rel=0.1)
