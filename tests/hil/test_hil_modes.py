"""Boot -> calibration -> drive configuration -> homing -> READY, then every mode of the paper on
the emulated device (the C firmware running the c_core controller, patients from
emulator/patient.py), each ended by a clean stop (halt -> READY, drives stay enabled, velocity
ramps to 0)."""
import math

import numpy as np
import pytest

from gard_emulator import contract
from gard_emulator import patient as P
from hil_helpers import (CIA402, HOMING, HOMING_ZERO_TOL_MM, SOFT_MAX, STATE, assert_clean_stop,
                         assert_within_soft_limits, boot)
from pygard.sim import experiments as E
from pygard import maps, metrics
from pygard.core import ControlParams, Controller, SpringForceMap, flag_names
from pygard.names import MOTION_CORE_FLAG_SHIFT
from pygard.errors import GardStateError
from pygard.sim.hil import EmulatedDevice


def start_mode(dev, start, mode, patient=None):
    dev.move_to(*start, speed_mm_s=150.0)
    assert np.hypot(*(dev.true_pos() - np.array(start))) < 0.05
    if patient is not None:
        dev.rig.set_patient(patient)
    dev.run(mode)
    assert dev.state == "running"


def arc_mm(p):
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


# --------------------------------------------------------------------------- boot
def test_boot_calibrate_configure_home_ready(device_factory):
    dev = device_factory(seed=1)
    p_start = dev.true_pos()
    dev.start_recording()
    dev.run_until(lambda d: d.state == "homing", 5.0)
    dev.run_for(0.2)                                      # HOMING waits for the command
    with pytest.raises(GardStateError):                  # nothing moves before homing
        dev.move_to(200.0, 200.0)
    with pytest.raises(GardStateError):
        dev.jog(10.0, 0.0)
    dev.home()
    dev.run_until(lambda d: d.state in ("ready", "protective_stop"), 20.0)
    dev.run_for(0.1)
    tel = dev.stop_recording()

    assert dev.state == "ready" and dev.homed and not dev.fault_names, dev.faults
    assert not np.any(tel.faults)
    order = list(dict.fromkeys(tel.state.tolist()))
    assert order == [STATE[s] for s in ("calibrating", "configuring", "homing", "ready")], order

    cal = tel.state == STATE["calibrating"]
    conf = tel.state == STATE["configuring"]
    homing = tel.state == STATE["homing"]
    # calibration: power-up settling, 26-SCLK offset calibration (~103 ms), tare (16 words, 200 ms)
    assert cal.sum() >= 300
    assert np.all(tel.enable_pin[cal] == 0), "power stage closed before the drives were configured"
    # the ADCs were set up as the contract says: powered, 80 SPS, gain 128
    for pin in (contract.ADC_PDWN, contract.ADC_SPEED, contract.ADC_GAIN0, contract.ADC_GAIN1):
        assert dev.rig.gpio_read(pin) == 1
    assert all(a.state == "running" for a in dev.rig.adcs.values())
    # configuration: relay closes during CONFIGURING, both drives Operation Enabled before homing
    assert tel.enable_pin[conf][0] == 0 and tel.enable_pin[conf][-1] == 1
    k_home = tel.first(homing)
    assert np.all(tel.drive_state[k_home] == CIA402["operation_enabled"])
    assert np.all(tel.enable_pin[k_home:] == 1)
    # nothing moved before homing was commanded
    k_seek = tel.first(tel.homing_phase[:, 0] != HOMING["idle"])
    assert k_seek > k_home + 150
    assert np.array_equal(tel.true_pos_mm[:k_seek], np.tile(p_start, (k_seek, 1)))
    # every homing phase, both axes, then DONE at the pull-off point
    for ax in (0, 1):
        phases = list(dict.fromkeys(tel.homing_phase[:, ax].tolist()))
        assert phases == [HOMING[p] for p in ("idle", "seek", "backoff", "latch", "pulloff", "done")], phases
    assert dev.telemetry.pos_mm[0] == pytest.approx(5.0, abs=0.05)
    assert dev.telemetry.pos_mm[1] == pytest.approx(5.0, abs=0.05)
    # the homed zero is the switch trip point (the emulator's 0), to a few um
    assert np.all(np.abs(dev.true_pos() - np.array([dev.telemetry.pos_mm[0], dev.telemetry.pos_mm[1]]))
                  < HOMING_ZERO_TOL_MM)
    # the seek went toward the switch, never past the hard stop 3 mm behind it
    assert tel.true_pos_mm.min() > -3.0
    # READY: target 0, drives enabled
    ready = tel.state == STATE["ready"]
    assert np.all(tel.target_mm_s[ready] == 0.0)
    assert np.all(tel.drive_state[ready] == CIA402["operation_enabled"])


# --------------------------------------------------------------------------- Powered
def test_powered_circle(device_factory):
    """Powered Mode on the paper's circle (Fig. 6): the paper's MAE (distance outside the
    permitted band) <= 0.012 mm over a full lap, at the set speed."""
    s = E.shape("circle")
    ctrl = Controller(s.mrm, ControlParams(path_speed_mm_s=50.0, path_dir=s.start_dir))
    dev = boot(device_factory(seed=1, controller=ctrl))
    start_mode(dev, s.start, "powered")
    lap_s = 2 * math.pi * 100.0 / 50.0
    tel = dev.rec(lap_s + 0.3)
    assert dev.state == "running" and not dev.fault_names
    d = metrics.distance_outside(s.mrm, tel.true_pos_mm)
    assert d.mean() <= 0.012, f"Powered MAE {d.mean():.4f} mm"
    assert d.max() < s.mrm.res_mm                                 # never a cell out
    assert s.ideal_distance(tel.true_pos_mm).mean() < 0.1          # and on the curve itself
    speed = np.hypot(*tel.true_vel_mm_s.T)[200:]                   # after the spin-up
    assert speed.mean() == pytest.approx(50.0, rel=0.01)
    assert speed.min() > 45.0 and speed.max() < 51.0
    a = np.unwrap(np.arctan2(tel.true_pos_mm[:, 1] - E.CENTER[1], tel.true_pos_mm[:, 0] - E.CENTER[0]))
    assert abs(a[-1] - a[0]) >= 2 * math.pi * 0.99                # a full lap
    assert_clean_stop(dev, "powered")


# --------------------------------------------------------------------------- Transparent
def test_transparent_in_rom_with_patient(device_factory):
    """Transparent Mode inside a recorded range-of-motion map (Fig. 8): a spring hand pulls
    toward targets far outside the ROM; the end-effector moves freely inside and stops at the
    boundary (the distance outside stays below one cell)."""
    rom_path = E.hand_stroke(3, True, n=600, size_mm=120.0)
    m = maps.from_rom(rom_path, E.EXTENT, E.RES_MM)
    ctrl = Controller(m, ControlParams(mass_kg=3.0, friction_mu=0.02))
    dev = boot(device_factory(seed=1, controller=ctrl))
    c = E.CENTER
    start_mode(dev, c, "transparent")
    dev.rig.set_patient(P.SpringHand(P.circle(c, 200.0, 4.0, t0_s=dev.now_us * 1e-6), stiffness_n_per_mm=0.2,
                                     max_force_n=25.0))
    tel = dev.rec(4.0)
    assert dev.state == "running" and not dev.fault_names
    assert arc_mm(tel.true_pos_mm) > 300.0                        # it moves
    assert np.abs(tel.force_n[:, :2]).max() > 15.0                 # pushed hard against the edge
    d = metrics.distance_outside(m, tel.true_pos_mm)
    assert d.max() < m.res_mm, f"left the ROM by {d.max():.3f} mm"
    r = np.hypot(*(tel.true_pos_mm - np.array(c)).T)
    assert np.mean(r > 90.0) > 0.5                                 # most of the time at the boundary
    assert_clean_stop(dev, "transparent")


# --------------------------------------------------------------------------- AAN hard
AAN_CASES = {
    # a hand that pulls the handle round a larger circle (off the path, outward and ahead)
    "pull_off_path": dict(radius=130.0, period=10.0, sync=True, k=0.1, fmax=30.0),
    "pull_inward": dict(radius=70.0, period=10.0, sync=True, k=0.15, fmax=30.0),
}


@pytest.mark.parametrize("case", ["pull_off_path", "pull_inward"])
def test_aan_hard_rail(device_factory, case):
    """AAN hard boundary on the circle's 0.5 mm band with a SpringHand pulling off the path:
    motion only along the rail (rail-like: within one cell of the band at every tick)."""
    s = E.shape("circle")
    ctrl = Controller(s.mrm, ControlParams(mass_kg=3.0, friction_mu=0.02))
    dev = boot(device_factory(seed=1, controller=ctrl))
    start_mode(dev, s.start, "aan_hard")
    t0 = dev.now_us * 1e-6
    c = AAN_CASES[case]
    hand = P.SpringHand(P.circle(E.CENTER, c["radius"], c["period"], phase_rad=0.3, t0_s=t0),
                        stiffness_n_per_mm=c["k"], max_force_n=c["fmax"])
    dev.rig.set_patient(hand)
    tel = dev.rec(3.0)
    assert dev.state == "running" and not dev.fault_names
    f_off = np.hypot(*tel.force_n[:, :2].T)
    assert f_off.mean() > 2.0                                      # the hand does pull
    assert arc_mm(tel.true_pos_mm) > 100.0                         # and the handle moves, along the rail
    d = metrics.distance_outside(s.mrm, tel.true_pos_mm)
    assert d.max() <= s.mrm.res_mm, f"left the band by {d.max():.3f} mm"
    assert d.mean() <= 0.067                                       # the paper's Table 3, circle, 0 N
    r = np.hypot(*(tel.true_pos_mm - np.array(E.CENTER)).T)
    assert np.all(np.abs(r - 100.0) < 0.5)
    assert_clean_stop(dev, f"aan_hard {case}")


# --------------------------------------------------------------------------- wall sliding
def test_wall_sliding(device_factory):
    """A straight wall (permitted x <= 350 mm) and a hand pushing diagonally into it (45 deg,
    15 N): the motion continues along the wall (the paper's sliding), never through it."""
    wall_x = 350.0
    m = maps.from_area(lambda X, Y: X - wall_x, E.EXTENT, E.RES_MM)
    assert m.permitted_at(wall_x - 0.2, 275.0) and not m.permitted_at(wall_x + 0.3, 275.0)
    ctrl = Controller(m, ControlParams(mass_kg=3.0, friction_mu=0.02))
    dev = boot(device_factory(seed=1, controller=ctrl))
    start_mode(dev, (330.0, 150.0), "transparent", P.PushIntoWall(45.0, 15.0))
    tel = dev.rec(2.0)
    assert dev.state == "running" and not dev.fault_names
    assert tel.true_pos_mm[:, 0].max() <= wall_x, "through the wall"
    assert metrics.distance_outside(m, tel.true_pos_mm).max() == 0.0
    at_wall = tel.true_pos_mm[:, 0] > wall_x - 0.5
    k = tel.first(at_wall)
    assert k is not None and k < 1000, "never reached the wall"
    # on the wall: still moving, along it (+y), with x held
    later = tel.tail(k + 100)
    assert np.all(later.true_pos_mm[:, 0] > wall_x - 0.5)
    vy = later.true_vel_mm_s[:, 1]
    assert np.all(vy > 10.0), "sliding stopped at the wall"
    assert np.abs(later.true_vel_mm_s[:, 0]).max() < 2.0
    assert later.true_pos_mm[-1, 1] - later.true_pos_mm[0, 1] > 10.0 * (len(later) / 1000.0)
    assert_within_soft_limits(tel)
    assert_clean_stop(dev, "wall sliding")


# --------------------------------------------------------------------------- AAN soft
@pytest.mark.parametrize("config", ["host", "mcu"])
def test_aan_soft_spring_zone(device_factory, config):
    """AAN soft boundary (Spring Force Map, 140 mm zone, k = 0.1 N/mm) around a horizontal band:
    a constant 6 N push out of the band; the end-effector enters the zone and settles where the
    spring equals the push (Hooke: 60 mm), inside the zone."""
    k_n_per_mm, push_n, zone_mm = 0.1, 6.0, 140.0
    m = maps.empty(E._snap((125.0, 525.0, 75.0, 475.0), 1.0), 1.0)
    m.rect(125.0, 274.5, 525.0, 275.5)
    spring = SpringForceMap(m, zone_mm, method="distance")
    ctrl = Controller(m, ControlParams(mass_kg=2.0, friction_mu=0.02, k_n_per_mm=k_n_per_mm, c_n_s_per_mm=0.02),
                      spring=spring)
    dev = boot(device_factory(seed=1, controller=ctrl,
                              config=EmulatedDevice.MCU_CONFIG if config == "mcu" else None))
    start_mode(dev, (325.0, 275.0), "aan_soft", P.ConstantForce(0.0, push_n))
    tel = dev.rec(4.0)
    assert dev.state == "running" and not dev.fault_names
    y = tel.true_pos_mm[:, 1]
    band_edge = 275.5
    d_end = y[-1] - band_edge
    assert y.max() > band_edge + 10.0                              # it entered the zone
    assert 0.0 < d_end < zone_mm                                   # and is still inside it
    # settled: at rest for the last 0.5 s, where the spring balances the push
    assert np.abs(tel.true_vel_mm_s[-500:]).max() < 0.05
    assert np.ptp(y[-500:]) < 0.05
    f_meas = tel.force_n[-500:, 1].mean()
    assert f_meas == pytest.approx(push_n, abs=0.1)                # the load cell sees the push
    assert k_n_per_mm * d_end == pytest.approx(f_meas, rel=0.05), (d_end, f_meas)
    flags = flag_names(int(tel.motion_flags[-1]) >> MOTION_CORE_FLAG_SHIFT)
    assert "in_zone" in flags, flags
    assert_clean_stop(dev, "aan_soft")


# --------------------------------------------------------------------------- guided
def test_guided_passive_hand(device_factory):
    """Robot-guided path following (§6.6): the virtual leading point runs along the circle at
    the set speed and pulls a passive hand (damping only) with it, on the path."""
    s = E.shape("circle")
    ctrl = Controller(s.mrm, ControlParams(path_speed_mm_s=30.0, path_dir=s.start_dir, mass_kg=2.0,
                                           guide_k_n_per_mm=0.5, guide_c_n_s_per_mm=0.05))
    dev = boot(device_factory(seed=1, controller=ctrl))
    passive = P.Scripted(lambda t, x, y, vx, vy: (-0.02 * vx, -0.02 * vy))
    start_mode(dev, s.start, "guided", passive)
    tel = dev.rec(4.0)
    assert dev.state == "running" and not dev.fault_names
    speed = np.hypot(*tel.true_vel_mm_s.T)
    assert speed[-2000:].mean() == pytest.approx(30.0, rel=0.03)
    # the passive hand resists: the measured force opposes the motion
    v = tel.true_vel_mm_s[-2000:]
    f = tel.force_n[-2000:, :2]
    assert np.mean(np.sum(v * f, axis=1) < 0) > 0.9
    d = metrics.distance_outside(s.mrm, tel.true_pos_mm)
    assert d.mean() <= 0.012 and d.max() < s.mrm.res_mm
    assert arc_mm(tel.true_pos_mm) > 90.0
    assert_clean_stop(dev, "guided")


# --------------------------------------------------------------------------- free motion
@pytest.mark.parametrize("direction_deg", [90.0, 30.0, 200.0])
def test_transparent_free_motion_follows_the_push(device_factory, direction_deg):
    m = maps.from_area(lambda X, Y: -np.ones_like(X), E.EXTENT, 1.0)
    ctrl = Controller(m, ControlParams(mass_kg=2.0, friction_mu=0.02))
    dev = boot(device_factory(seed=1, controller=ctrl))
    a = math.radians(direction_deg)
    start_mode(dev, (325.0, 200.0), "transparent", P.ConstantForce(6.0 * math.cos(a), 6.0 * math.sin(a)))
    p0 = dev.true_pos()
    dev.run_for(0.4)
    d = dev.true_pos() - p0
    assert np.hypot(*d) > 20.0
    err = math.degrees(math.atan2(d[1], d[0])) - direction_deg
    assert abs((err + 180.0) % 360.0 - 180.0) < 2.0, f"moved at {err:.1f} deg off the push"
    assert_clean_stop(dev, "free motion")


# --------------------------------------------------------------------------- soft limits
def test_pushing_into_the_soft_limit_stops_at_it(device_factory):
    m = maps.from_area(lambda X, Y: -np.ones_like(X), E.EXTENT, 1.0)
    ctrl = Controller(m, ControlParams(mass_kg=3.0, friction_mu=0.02))
    dev = boot(device_factory(seed=1, controller=ctrl))
    start_mode(dev, (600.0, 300.0), "transparent", P.ConstantForce(20.0, 0.0))
    tel = dev.rec(1.5)
    assert dev.state == "running" and not dev.fault_names
    assert tel.true_pos_mm[:, 0].max() > SOFT_MAX[0] - 1.0         # it got there
    assert tel.pos_mm[:, 0].max() <= SOFT_MAX[0], f"firmware position {tel.pos_mm[:, 0].max()}"
    assert_within_soft_limits(tel, "pushed into +x")
