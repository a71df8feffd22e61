"""Determinism of a whole HIL run: same seed -> bit-identical telemetry (every field, every tick,
from power-up), and the CAN frames the drives received; another seed -> different noise."""
import numpy as np

from gard_emulator import patient as P
from gard_emulator.faults import CanDrop
from hil_helpers import make_device
from pygard.sim import experiments as E
from pygard.core import ControlParams, Controller


def run(seed):
    """Power-up, homing, a move, AAN hard on the circle with a tremulous hand and 3.8 N noise,
    and a CAN fault; everything recorded from the first tick."""
    s = E.shape("circle")
    ctrl = Controller(s.mrm, ControlParams(mass_kg=3.0, friction_mu=0.02))
    dev = make_device(seed=seed, controller=ctrl)
    dev.start_recording()
    dev.boot_and_home()
    dev.move_to(*s.start, speed_mm_s=150.0)
    t0 = dev.now_us * 1e-6
    dev.rig.set_patient(P.SpringHand(P.circle(E.CENTER, 130.0, 8.0, t0_s=t0), stiffness_n_per_mm=0.1,
                                     max_force_n=30.0, tremor_n=1.0) + P.ForceNoise(3.8))
    dev.run("aan_hard")
    dev.run_for(1.0)
    drop = dev.rig.faults.at(dev.now_us + 100_000, CanDrop(cob_ids=[0x182], probability=0.3))
    dev.run_for(0.3)
    tel = dev.stop_recording()
    wire = np.array(dev.wire_rpdo, dtype=np.int64)
    state = (dev.state, dev.faults, drop.hits)
    dev.close()
    dev.rig.close()
    return tel, wire, state


def test_same_seed_identical_telemetry():
    a, wa, sa = run(7)
    b, wb, sb = run(7)
    assert len(a) > 5000
    for name, va in a.as_dict().items():
        vb = getattr(b, name)
        assert va.shape == vb.shape and np.array_equal(va, vb), f"telemetry field {name} differs"
    assert np.array_equal(wa, wb), "RPDO1 frames on the wire differ"
    assert sa == sb
    # the run did what it was set up to do: moving on the rail, then the intermittent TPDO loss
    assert np.hypot(*a.true_vel_mm_s[-1300:-300].T).mean() > 10.0
    assert 0 < sa[2] < 300, sa


def test_different_seed_differs():
    a, wa, _ = run(7)
    c, wc, _ = run(8)
    n = min(len(a), len(c))
    # the load cell noise, the ADC oscillators, the switch scatter are the seed's
    assert not np.array_equal(a.force_n[:n], c.force_n[:n])
    assert not np.array_equal(a.true_pos_mm[:n], c.true_pos_mm[:n])
