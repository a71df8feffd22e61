"""Homing alarms on the emulated device: switch never found, switch stuck closed (docs/hardware.md,
docs/firmware.md "Homing"). Every alarm is the HOMING fault with the protective stop; no mode
may run afterwards."""
import numpy as np
import pytest

from gard_emulator.axis import AxisConfig
from gard_emulator.faults import LimitStuck
from gard_emulator.rig import RigConfig
from hil_helpers import (GARD_OK, HOMING, STATE, assert_protective_stop, assert_standstill,
                         assert_stays_stopped)
from pygard.errors import GardStateError


def home_with(dev, fault, timeout_s):
    """Power up to HOMING, inject ``fault`` (rig FaultInjector), command homing, record until it
    ends. Returns (telemetry, injection time)."""
    dev.run_until(lambda d: d.state == "homing", 5.0)
    t = dev.now_us + 1000
    dev.rig.faults.at(t, fault)
    dev.run_for(0.03)                      # past the 5 ms switch debounce
    dev.home()
    dev.start_recording()
    try:
        dev.run_until(lambda d: d.state in ("ready", "protective_stop"), timeout_s, 0.01)
        dev.run_for(0.3)
    finally:
        tel = dev.stop_recording()
    return tel, t


def test_homing_switch_never_found(device_factory):
    """X home switch stuck open and room to search (the rig's X hard stops moved 1000 mm out, so
    the seek is not ended by a stall): the seek gives up after 1.5 x travel (975 mm) -> HOMING."""
    rc = RigConfig(seed=1, axis_x=AxisConfig(name="x", travel_mm=650.0, stop_margin_mm=1000.0))
    dev = device_factory(rig_config=rc)
    x0 = dev.true_pos()[0]
    tel, t = home_with(dev, LimitStuck("x", closed=False), 40.0)
    assert dev.state == "protective_stop" and dev.first_fault == "homing", dev.faults
    assert_protective_stop(dev, tel, "HOMING", t, "homing_switch_never_found", soft_limits=False)
    k = tel.any_fault_tick()
    assert tel.homing_phase[k - 1, 0] == HOMING["seek"]            # the alarm came in the seek
    travelled = x0 - tel.true_pos_mm[k, 0]
    assert travelled == pytest.approx(1.5 * 650.0, abs=2.0)        # NOT_FOUND at 1.5 x travel
    assert tel.homing_phase[k - 1, 1] == HOMING["done"]             # Y homed normally meanwhile
    assert not dev.homed
    assert_standstill(tel.tail(k + 60), "after the alarm")
    with pytest.raises(GardStateError):                             # no mode without homing
        dev.move_to(100.0, 100.0)


def test_homing_switch_stuck_open_hits_the_end_stop(device_factory):
    """The same fault on the real geometry (hard stop 3 mm behind the switch): the seek stalls
    against the end stop, which the following-error check catches long before 1.5 x travel
    (documented: FOLLOWING during SEEK); the motor never grinds on."""
    dev = device_factory(seed=1)
    tel, t = home_with(dev, LimitStuck("x", closed=False), 10.0)
    assert dev.state == "protective_stop"
    assert_protective_stop(dev, tel, "FOLLOWING", t, "homing_switch_stuck_open_end_stop", soft_limits=False)
    k = tel.any_fault_tick()
    assert tel.homing_phase[k - 1, 0] == HOMING["seek"]
    assert tel.true_pos_mm[k, 0] == pytest.approx(-3.0, abs=1e-6)   # at the hard stop
    # caught within the following window (50 ms) of reaching the stop
    k_stop = tel.first(tel.true_pos_mm[:, 0] <= -3.0 + 1e-6)
    assert k - k_stop <= 60
    assert_standstill(tel.tail(k + 60), "after the stall")
    assert not dev.homed


def test_homing_switch_stuck_closed(device_factory):
    """Y home switch stuck closed: homing starts with the back-off (switch engaged at start),
    the switch is still engaged 10 mm later -> STUCK alarm, HOMING fault."""
    dev = device_factory(seed=1)
    y0 = dev.true_pos()[1]
    f = LimitStuck("y", closed=True)
    tel, t = home_with(dev, f, 10.0)
    assert dev.state == "protective_stop" and dev.first_fault == "homing", dev.faults
    assert_protective_stop(dev, tel, "HOMING", t, "homing_switch_stuck_closed", soft_limits=False)
    k = tel.any_fault_tick()
    assert tel.homing_phase[k - 1, 1] == HOMING["backoff"]          # engaged at start -> back-off
    assert HOMING["seek"] not in tel.homing_phase[:k, 1]
    assert tel.true_pos_mm[k, 1] - y0 == pytest.approx(10.0, abs=0.1)   # release_max_mm
    assert_standstill(tel.tail(k + 60), "after the alarm")
    assert_stays_stopped(dev, 0.2, "alarm latched")
    # HOMING has no persisting cause: the reset is accepted and homing must be commanded again;
    # with the switch still stuck it ends in the same alarm
    assert dev.try_reset_fault() == GARD_OK
    dev.run_until(lambda d: d.state == "homing", 3.0)
    assert not dev.homed
    with pytest.raises(GardStateError):
        dev.move_to(100.0, 100.0)
    dev.home()
    dev.run_until(lambda d: d.state in ("ready", "protective_stop"), 10.0)
    assert dev.state == "protective_stop" and "HOMING" in dev.fault_names
    # the switch repaired: reset, home, READY
    dev.rig.faults.clear(f)
    assert dev.try_reset_fault() == GARD_OK
    dev.run_until(lambda d: d.state == "homing", 3.0)
    dev.home()
    tel = dev.rec_until(lambda d: d.state in ("ready", "protective_stop"), 20.0)
    assert dev.state == "ready" and dev.homed and not dev.fault_names, dev.faults
    assert np.all(tel.state[-1] == STATE["ready"])
