"""Facts stated once: every name table, default and pin that Python uses is
the C code's, read through the binding. Each test here is one drift issue 11
found (a copy that had fallen behind), so a copy that comes back fails."""
import dataclasses

import numpy as np
import pytest

from gard_emulator import contract
from pygard import device, names
from pygard.sim import hil
from pygard._gard import ffi, lib
from pygard.core import FLAGS, MODES, ControlParams, flag_names


def _c_leaves(ctype, prefix=""):
    """Every scalar member of a C struct type, as dotted paths (arrays: the path)."""
    out = []
    for name, f in ctype.fields:
        t = f.type
        if t.kind == "struct":
            out += _c_leaves(t, f"{prefix}{name}.")
        else:
            out.append(prefix + name)
    return out


def test_flags_are_the_cores_every_bit():
    # FLAGS stopped at bit 11 while C had 14 bits: "searching" (12) was dropped.
    assert flag_names(1 << 12) == ["searching"]
    assert flag_names(1 << 13) == ["guard"]
    for bit in range(32):
        c = ffi.string(lib.gard_flag_name(bit)).decode()
        if c == "?":
            assert not flag_names(1 << bit)
        else:
            assert FLAGS[c.lower()] == 1 << bit


def test_modes_states_faults_come_from_c():
    assert [ffi.string(lib.gard_mode_name(v)).decode().lower() for v in sorted(MODES.values())] == list(MODES)
    assert len(MODES) == lib.GARD_MODE_COUNT
    # the state list was typed in hil.py, device.py and the HIL helpers
    assert hil.STATES is names.STATES and device.STATES is names.STATES
    assert names.STATES == [ffi.string(lib.gard_fw_state_name(s)).decode().lower()
                            for s in range(lib.GARD_FW_STATE_COUNT)]
    assert ffi.string(lib.gard_fw_state_name(lib.GARD_FW_STATE_COUNT)).decode() == "?"
    # the fault names were copied into device.py
    assert device.FAULTS is names.FAULTS
    assert len(names.FAULTS) == lib.GARD_FW_FAULT_COUNT and names.FAULTS[0] == "none"
    assert all(n != "?" for n in names.FAULTS)
    for f in range(1, lib.GARD_FW_FAULT_COUNT):
        assert names.fault_names(names.fault_bit(names.FAULTS[f])) == [names.FAULTS[f]]


def test_emulator_pins_are_the_hals():
    # gard_hal.h and emulator/contract.py both numbered the pins, unchecked
    assert names.PINS == {n: getattr(contract, n) for n in names.PINS}
    assert contract.PIN_COUNT == lib.GARD_HAL_PIN_COUNT
    assert sorted(contract.OUTPUT_PINS + contract.INPUT_PINS) == list(range(lib.GARD_HAL_PIN_COUNT))


def test_emulator_contract_matches_the_firmware_config():
    cfg = ffi.new("gard_fw_config_t *")
    lib.gard_fw_config_default(cfg)
    assert (cfg.can.node[0], cfg.can.node[1], cfg.can.own_node) == (contract.NODE_X, contract.NODE_Y,
                                                                      contract.NODE_CONTROLLER)
    assert cfg.tick_period_us == contract.TICK_PERIOD_US
    assert (cfg.axis[0].travel_mm, cfg.axis[1].travel_mm) == (contract.TRAVEL_X_MM, contract.TRAVEL_Y_MM)
    assert cfg.axis[0].counts_per_mm == contract.counts_per_mm()


def test_control_params_defaults_are_the_cores():
    # ControlParams repeated gard_ctrl_default_params by hand
    p = ffi.new("gard_ctrl_params_t *")
    lib.gard_ctrl_default_params(p)
    assert ControlParams() == ControlParams.from_c(p)
    c = ControlParams().to_c()
    assert bytes(ffi.buffer(c)) == bytes(ffi.buffer(p))
    # every member of gard_ctrl_params_t has its ControlParams field
    from pygard.core import _C_PATH
    assert sorted(_C_PATH.values()) == sorted(_c_leaves(ffi.typeof("gard_ctrl_params_t")))
    assert sorted(_C_PATH) == sorted(f.name for f in dataclasses.fields(ControlParams))


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(ControlParams)])
def test_control_params_round_trip_each_field(name):
    base = ControlParams()
    v = getattr(base, name)
    if isinstance(v, bool):
        new = not v
    elif isinstance(v, str):
        new = "paper" if v == "subcell" else "subcell"
    elif isinstance(v, tuple):
        new = (v[0] + 0.5, v[1] + 0.25)
    else:
        new = float(str(np.float32(v * 0.5 + 0.125)))  # a float32, written shortest
    q = base.replace(**{name: new})
    assert ControlParams.from_c(q.to_c()) == q


@pytest.mark.parametrize("kind", ["Fault", "_FrameFault", "_AdcFault", "FaultInjector", "UniformBlock", "nope"])
def test_both_scenario_fault_checks_refuse_what_is_no_fault_kind(kind):
    # the schema and make_fault each had their own test of a fault kind, and
    # make_fault took the abstract Fault classes
    from pygard import schema
    from pygard.sim import scenario
    from pygard.errors import GardInvalidArgument

    with pytest.raises(schema.Refusal):
        scenario._fault_kind(kind, ("faults", 0, "kind"))
    with pytest.raises(GardInvalidArgument, match="unknown fault kind"):
        scenario.make_fault({"kind": kind, "at_s": 0.0})


def test_every_fault_kind_passes_both_checks():
    from gard_emulator import faults
    from pygard.sim import scenario

    for kind in faults.KINDS:
        assert scenario._fault_kind(kind, ("faults", 0, "kind")) == kind


def test_the_package_front_door_gives_the_library():
    """`import pygard` is the front door: every name in __all__ is the
    defining module's own object (no copy), and the import stays cheap (the
    binding and numpy-heavy modules load on first use)."""
    import importlib
    import subprocess
    import sys

    import pygard

    for name in pygard.__all__:
        obj = getattr(pygard, name)
        if name in pygard._EXPORTS:
            assert obj is getattr(importlib.import_module(f"pygard.{pygard._EXPORTS[name]}"), name)
    with pytest.raises(AttributeError, match="no_such_thing"):
        pygard.no_such_thing
    out = subprocess.run([sys.executable, "-c", "import sys, pygard; print('pygard.core' in sys.modules)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
