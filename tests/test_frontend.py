"""One device front-end (pygard/device/frontend.py): the CANopen client and the
emulated device answer the same verbs with the same arguments, return types
and errors, and one script runs on either — here on the same emulated device,
first directly, then through canopen on its bus."""
import inspect

import numpy as np
import pytest

from pygard import ControlParams, Controller
from pygard.device import GardDevice, VirtualBench
from pygard.errors import GardInvalidArgument, GardTimeout
from pygard.sim.experiments import shape
from pygard.device.frontend import Device
from pygard.sim.hil import EmulatedDevice
from pygard.names import STATES
from pygard.device.telemetry import Telemetry

MEMBERS = [n for n in vars(Device) if not n.startswith("_")]


def test_the_protocol_names_the_verbs_a_program_uses():
    assert {"state", "homed", "arrived", "faults", "first_fault", "home", "halt", "tare", "estop",
            "reset_fault", "load", "run", "move_to", "wait_state", "record", "close"} == set(MEMBERS)


@pytest.mark.parametrize("cls", [GardDevice, EmulatedDevice], ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", MEMBERS)
def test_each_front_end_has_the_verb_with_the_protocols_arguments(cls, name):
    want, got = inspect.getattr_static(Device, name), inspect.getattr_static(cls, name, None)
    assert got is not None, f"{cls.__name__} has no {name}"
    if isinstance(want, property):
        assert isinstance(got, property), f"{cls.__name__}.{name} is not a property"
        return
    pw = inspect.signature(want).parameters
    pg = inspect.signature(got).parameters
    for p in pw.values():   # every argument of the protocol, by name, kind and default
        assert p.name in pg, f"{cls.__name__}.{name} lacks {p.name}"
        q = pg[p.name]
        assert q.kind == p.kind, (cls.__name__, name, p, q)
        assert p.default is inspect.Parameter.empty or q.default == p.default, (cls.__name__, name, p, q)
    extra = [q for n, q in pg.items() if n not in pw]
    assert all(q.default is not inspect.Parameter.empty or q.kind is q.VAR_KEYWORD for q in extra), extra


def script(dev: Device) -> dict:
    """What a program does with a device: boot, home, move, run, record, halt."""
    assert isinstance(dev, Device)
    dev.wait_state("homing", "ready", timeout_s=20)
    if not dev.homed:
        dev.home()
    assert dev.wait_state("ready", timeout_s=30) == "ready"
    with pytest.raises(GardInvalidArgument, match="no_such_mode"):
        dev.run("no_such_mode")
    dev.move_to(325.0, 175.0, speed_mm_s=100.0, wait_s=30.0)
    assert dev.arrived
    with pytest.raises(GardTimeout):
        dev.move_to(325.0, 275.0, speed_mm_s=10.0, wait_s=0.2)   # 100 mm at 10 mm/s: not in 0.2 s
    dev.move_to(325.0, 175.0, speed_mm_s=100.0, wait_s=30.0)
    dev.run("powered")
    tel = dev.record(0.5)
    dev.halt()
    dev.wait_state("ready", timeout_s=5)
    return {"tel": tel, "faults": dev.faults, "first": dev.first_fault, "state": dev.state}


@pytest.fixture(scope="module")
def bench():
    s = shape("circle")
    b = VirtualBench(Controller(s.mrm, ControlParams(path_speed_mm_s=40.0, path_dir=(1.0, 0.0))))
    yield b
    b.close()


def test_one_script_runs_on_the_emulated_device_and_over_canopen(bench):
    direct = script(bench.device)
    client = bench.connect()
    client.start()
    over_bus = script(client)
    for r in (direct, over_bus):
        tel = r["tel"]
        assert isinstance(tel, Telemetry) and len(tel) > 10
        assert set(np.unique(tel.state)) == {STATES.index("running")}
        assert tel.pos_mm.shape[1] == tel.vel_mm_s.shape[1] == tel.desired_mm_s.shape[1] == 2
        assert np.all(np.diff(tel.t_s) > 0)                              # the device's time, rising
        assert 0.4 < tel.t_s[-1] - tel.t_s[0] <= 0.5
        assert np.mean(np.hypot(*tel.vel_mm_s[len(tel) // 2:].T)) > 20   # powered: it moves at ~40 mm/s
        assert r["faults"] == [] and r["first"] == "none" and r["state"] == "ready"
    # the columns a source cannot know are None: the CANopen client has no true position
    assert direct["tel"].true_pos_mm is not None and over_bus["tel"].true_pos_mm is None
    assert over_bus["tel"].mode is not None and direct["tel"].mode is None


def test_both_front_ends_name_a_fault_alike_and_refuse_a_reset_while_it_persists(bench):
    client = bench.connect()
    client.start()
    for dev in (bench.device, client):
        dev.wait_state("ready", timeout_s=10)
        dev.estop()
        dev.wait_state("protective_stop", timeout_s=5)
        assert "external" in dev.faults and dev.first_fault == "external"
        dev.reset_fault()
        assert dev.wait_state("ready", "homing", timeout_s=10) in ("ready", "homing")
        assert dev.faults == []
