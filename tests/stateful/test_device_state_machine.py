"""Hypothesis RuleBasedStateMachine over the emulated device (firmware + rig):
random mode changes, map edits, parameter writes, moves, faults and resets,
with the host port's configuration or the STM32 port's (EmulatedDevice.MCU_CONFIG:
queued map work, one ADS1232 word per tick).
Invariants after every rule: the state is a documented one; the handle never
leaves the workspace soft limits; in PROTECTIVE_STOP and READY nothing moves
(after the drives have had time to stop); no exception other than a
documented GardError escapes a command."""
import numpy as np
from hypothesis import settings, strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from gard_emulator import faults as F
from gard_emulator.patient import ConstantForce
from gard_emulator.rig import Rig, RigConfig
from pygard.sim import experiments as E
from pygard.core import ControlParams, Controller, SpringForceMap
from pygard.errors import GardError
from pygard.sim.hil import STATES, EmulatedDevice

SOFT_MIN, SOFT_MAX = (2.0, 2.0), (648.0, 548.0)
MODES = ["powered", "transparent", "aan_hard", "aan_soft", "guided"]


class Device(RuleBasedStateMachine):
    @initialize(seed=st.integers(0, 3), mcu=st.booleans())
    def boot(self, seed, mcu):
        s = E.shape("circle")
        self.mrm = s.mrm
        self.spring = SpringForceMap(self.mrm, 6.0, shift=1)
        self.ctrl = Controller(self.mrm, ControlParams(path_speed_mm_s=40.0, path_dir=s.start_dir,
                                                       workspace_min_mm=(5, 5), workspace_max_mm=(645, 545)),
                               spring=self.spring)
        self.rig = Rig(RigConfig(seed=seed))
        self.dev = EmulatedDevice(self.rig, self.ctrl, config=EmulatedDevice.MCU_CONFIG if mcu else None)
        self.dev.boot_and_home()
        self.start = s.start
        self.stopped_since = None

    def _run(self, seconds):
        self.dev.run_for(seconds)

    def _command(self, fn, *args):
        try:
            fn(*args)
        except GardError:
            pass  # refused with a documented error: fine, state must be unchanged

    @rule(mode=st.sampled_from(MODES))
    def run_mode(self, mode):
        self._command(self.dev.run, mode)
        self._run(0.05)

    @rule()
    def move_to_start(self):
        self._command(lambda: self.dev.move_to(*self.start, speed_mm_s=120.0, wait_s=None))
        self._run(0.1)

    @rule(fx=st.floats(-30, 30), fy=st.floats(-30, 30))
    def push(self, fx, fy):
        self.rig.set_patient(ConstantForce(fx, fy))
        self._run(0.1)

    @rule(x=st.floats(225, 425), y=st.floats(175, 375), r=st.floats(1, 25), perm=st.booleans())
    def edit_map(self, x, y, r, perm):
        rect = self.mrm.disc(x, y, r, perm)
        self.spring.update(rect)
        self._run(0.02)

    @rule(speed=st.floats(-10, 400), mass=st.floats(-1, 60))
    def write_params(self, speed, mass):
        p = self.ctrl.params.replace(path_speed_mm_s=speed, mass_kg=mass)
        try:
            self.ctrl.set_params(p)
        except GardError:
            assert self.ctrl.params != p  # refused and unchanged
        self._run(0.02)

    @rule(kind=st.sampled_from(["silent", "drive_fault", "adc", "estop"]))
    def fault(self, kind):
        f = {"silent": lambda: F.DriverSilent(1), "drive_fault": lambda: F.DriverFault(2),
             "adc": lambda: F.AdcStuck("x"), "estop": None}[kind]
        if f is None:
            self.dev.estop()
        else:
            self.rig.faults.at(self.rig.now_us() + 1000, f(), until_us=self.rig.now_us() + 60_000)
        self._run(0.12)

    @rule()
    def reset(self):
        self._command(self.dev.reset_fault)  # refused while a cause persists
        self._run(0.3)

    @rule()
    def halt(self):
        self._command(self.dev.halt)
        self._run(0.1)

    @invariant()
    def state_is_documented(self):
        assert self.dev.state in STATES

    @invariant()
    def inside_soft_limits(self):
        x, y = self.rig.position_mm()
        assert SOFT_MIN[0] - 0.5 <= x <= SOFT_MAX[0] + 0.5
        assert SOFT_MIN[1] - 0.5 <= y <= SOFT_MAX[1] + 0.5

    @invariant()
    def still_when_stopped(self):
        if self.dev.state in ("protective_stop", "ready"):
            if self.stopped_since is None:
                self.stopped_since = self.rig.now_us()
            elif self.rig.now_us() - self.stopped_since > 200_000:
                assert np.hypot(*self.rig.velocity_mm_s()) < 0.5
        else:
            self.stopped_since = None


Device.TestCase.settings = settings(max_examples=8, stateful_step_count=14, deadline=None)
TestDevice = Device.TestCase
