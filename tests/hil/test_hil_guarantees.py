"""The core's guarantees on the emulated device (the firmware's tick, the CiA 402
drives' velocity loop and SYNC/PDO latency, the 80 SPS load cell), host and MCU
configuration: random maps (pygard.maps.gen) and adversarial patients
(pygard.sim.guarantees) as in tests/test_guarantees.py, the handle's true position
from the emulator.

On the hardware plant (gard_emulator.plant: PI drives with friction, ripple and the
encoder's velocity estimate, backlash, lead error, compliance, a noisy cell) the
device is configured as on the real one (gard_emulator.plant.device_settings: the
drives' identified lag for the feed-forward and the guard): the guarantees hold
on the encoders' positions (what the core controls), and the handle stays within
them plus what the mechanics add, which no controller on encoders can see."""
import dataclasses

import numpy as np
import pytest

from gard_emulator import patient as P
from gard_emulator import plant as PL
from hil_helpers import assert_clean_stop, boot
from pygard.sim import guarantees as G
from pygard.maps import gen as mapgen
from pygard import metrics
from pygard.core import ControlParams, Controller, SpringForceMap
from pygard.sim.hil import EmulatedDevice

CONFIGS = {"host": None, "mcu": EmulatedDevice.MCU_CONFIG}
F_MAX_N = 60.0   # guarantees.patient_force's largest push


def plant_params(plant: str, **kw) -> ControlParams:
    """ControlParams with the plant's stopping-guard lag (the device configuration)."""
    return ControlParams(lag_s=PL.device_settings(plant, 1)["lag_s"], **kw)


def mechanics_bound_mm(rc, x_max_mm: float, force_n: float) -> float:
    """The most the handle can be away from where the encoders put it: lead error (at the far
    end, and its wobble), half the play, and the compliance under ``force_n`` (each axis; the
    larger, as a vector bound over both)."""
    out = []
    cx, cy = rc.gantry.compliance_mm_per_n(x_max_mm)
    for a, c in ((rc.axis_x, cx), (rc.axis_y, cy)):
        out.append(abs(a.lead_error_um_per_300mm) * 1e-3 / 300.0 * 650.0 + a.lead_wobble_um * 1e-3 / 2
                   + a.backlash_mm / 2 + force_n * (c + 1.0 / a.axial_stiffness_n_per_mm))
    return float(np.hypot(*out))


def force_patient(seed: int, seconds: float, pattern: str) -> P.HandModel:
    """An adversarial pattern of guarantees.patient_force, applied by time."""
    f = G.patient_force(np.random.default_rng(seed), int(seconds / G.DT_S) + 1, pattern)

    def fn(t_s, x, y, vx, vy):
        i = min(len(f) - 1, max(0, int(t_s / G.DT_S)))
        return f[i]
    return P.Scripted(fn)


def run_on_device(device_factory, config, ctrl, start, mode, patient, seconds, plant="ideal"):
    fw = dict(CONFIGS[config] or {})
    if not PL.parse(plant).drive_identical_to_ideal:
        fw["drive_lag_us"] = PL.device_settings(plant, 1)["drive_lag_us"]
    dev = boot(device_factory(seed=1, controller=ctrl, config=fw or None,
                              rig_config=PL.rig_config(plant, 1)))
    dev.move_to(*start, speed_mm_s=150.0)
    if patient is not None:
        dev.rig.set_patient(patient)
    dev.run(mode)
    tel = dev.rec(seconds)
    assert dev.state == "running" and not dev.fault_names, dev.fault_names
    # a PI drive against Coulomb friction creeps to rest within ~0.1 s of the ramp's end
    assert_clean_stop(dev, mode, settle_s=0.02 if PL.parse(plant).drive_identical_to_ideal else 0.2)
    return tel


WALL_CASES = [(plant, config, mode, pattern) for plant, configs in (("ideal", ("host", "mcu")),
                                                                     ("hardware", ("host",)))
              for config in configs
              for mode, pattern in (("transparent", "slide"), ("aan_hard", "reversal"), ("aan_soft", "push"))]


@pytest.mark.parametrize("plant,config,mode,pattern", WALL_CASES)
def test_the_wall_holds_on_the_device(device_factory, plant, config, mode, pattern):
    """A maze of 30 mm corridors at 0.5 mm cells, 30-60 N pushes: never more than
    a cell outside the map (or the soft zone's outer edge) where the encoders put the
    handle; the handle itself within that and the plant's mechanical error."""
    sc = mapgen.make("maze", 4, res_mm=0.5)
    spring = SpringForceMap(sc.map, 12.0) if mode == "aan_soft" else None
    ctrl = Controller(sc.map, plant_params(plant, mass_kg=3.0), spring=spring)
    seconds = 3.0
    tel = run_on_device(device_factory, config, ctrl, sc.start_mm, mode,
                        force_patient(7, seconds + 1.0, pattern), seconds, plant)
    keep = G.outer_mask(sc, spring)
    breach = metrics.distance_outside(keep, tel.pos_mm)
    assert breach.max() <= sc.map.res_mm, breach.max()
    handle = metrics.distance_outside(keep, tel.true_pos_mm)
    slack = mechanics_bound_mm(PL.rig_config(plant, 1), 650.0, F_MAX_N)
    assert handle.max() <= sc.map.res_mm + slack, (handle.max(), slack)
    assert np.hypot(*np.diff(tel.true_pos_mm, axis=0).T).sum() > 20.0  # it moved


@pytest.mark.parametrize("plant,config", [("ideal", "host"), ("ideal", "mcu"), ("hardware", "host")])
def test_powered_follows_a_spiral_on_the_device(device_factory, plant, config):
    """Powered at 100 mm/s along a 1 mm spiral band (0.25 mm cells): inside the
    band within a cell, through its tight inner turn, without turning round."""
    sc = mapgen.make("spiral", 2, res_mm=0.25)
    d0 = sc.path_mm[4] - sc.path_mm[0]
    ctrl = Controller(sc.map, plant_params(plant, path_speed_mm_s=100.0, path_dir=(float(d0[0]), float(d0[1]))))
    tel = run_on_device(device_factory, config, ctrl, tuple(sc.path_mm[0]), "powered", None, 4.0, plant)
    assert metrics.distance_outside(sc.map, tel.pos_mm).max() <= sc.map.res_mm
    slack = mechanics_bound_mm(PL.rig_config(plant, 1), 650.0, 0.0)
    assert metrics.distance_outside(sc.map, tel.true_pos_mm).max() <= sc.map.res_mm + slack
    idx, _ = G._nearest_index(sc.path_mm, tel.pos_mm[::10].astype(float))
    assert np.all(np.diff(idx) >= -4)  # onward along the path, never back
    assert idx[-1] - idx[0] > 600      # > 300 mm of the spiral (0.5 mm per point)


@pytest.mark.parametrize("plant", ["ideal", "hardware"])
@pytest.mark.parametrize("seed", [1, 2])
def test_a_push_along_a_band_moves_the_handle_on_the_device(device_factory, plant, seed):
    """No sticking: 5 N along a 1 mm band (AAN hard) from rest moves the handle more than
    1 mm in 0.5 s — on the hardware plant through the drives' friction, the screw's drag
    and the play."""
    sc = mapgen.make("band", seed, res_mm=0.25, band_mm=1.0)
    start = np.asarray(sc.path_mm[len(sc.path_mm) // 3])
    t = G.tangent_at(sc, start)
    ctrl = Controller(sc.map, plant_params(plant))
    tel = run_on_device(device_factory, "host", ctrl, tuple(start), "aan_hard", P.ConstantForce(*(5.0 * t)), 0.5,
                        plant)
    moved = float(np.hypot(*(tel.pos_mm[-1] - tel.pos_mm[0])))
    assert moved > 1.0, moved
    assert metrics.distance_outside(sc.map, tel.pos_mm).max() <= sc.map.res_mm


@pytest.mark.parametrize("plant", ["ideal", "hardware"])
def test_a_handle_outside_is_back_inside_within_200_ms_on_the_device(device_factory, plant):
    """Recovery: the handle left 0.2 mm outside a band (a move there, as after a map edit),
    at rest and with no force, is back inside within 200 ms of the mode's start."""
    sc = mapgen.make("band", 3, res_mm=0.25, band_mm=1.0)
    i = len(sc.path_mm) // 2
    p = sc.path_mm[i]
    t = G.tangent_at(sc, p)
    outside = p + np.array([-t[1], t[0]]) * (sc.band_mm / 2 + 0.2)       # off the band, sideways
    assert metrics.distance_outside(sc.map, outside[None])[0] > 0.0
    ctrl = Controller(sc.map, plant_params(plant))
    tel = run_on_device(device_factory, "host", ctrl, tuple(outside), "transparent", None, 0.4, plant)
    d = metrics.distance_outside(sc.map, tel.pos_mm)
    assert d[0] > 0.0
    inside = np.flatnonzero(d == 0.0)
    assert len(inside) and tel.t_s[inside[0]] - tel.t_s[0] <= 0.2, d[::20]
    assert np.all(d[inside[0]:] <= sc.map.res_mm)                        # and stays within a cell
