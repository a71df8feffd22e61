"""Hypothesis RuleBasedStateMachine: a hostile node on the bus beside normal use.

The firmware (host port, or the STM32 port's configuration) on the emulated rig,
the PC client (pygard.device over canopen) on the same bus in virtual time
(VirtualBench), and gard_emulator.hostile.HostileNode sending what anyone with bus
access can: NMT commands to any node and to all, SDO bursts, block-download
initiates it never continues, stray aborts (to the server and as answers),
garbage on the SDO COB-IDs, a stray abort ahead of every request of the PC.

Asserted (issue 10, "the bus cannot lock the device"):
* the device can always be halted: the client's halt() is confirmed within
  HALT_LIMIT_S of virtual time (one SDO timeout when the controller was put into
  NMT STOPPED before the client saw its heartbeat say so, else a few ms) and the
  firmware is not RUNNING afterwards;
* once the hostile traffic stops, the device is brought back to READY without a
  power cycle (NMT start, fault reset, homing), with the map, the clinician limits
  and the mode parameters as they were.
"""
import numpy as np
from hypothesis import settings, strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from gard_emulator.hostile import HostileNode
from pygard.core import ControlParams, Controller, MotionRestrictionMap, SpringForceMap
from pygard.device import LIMITS, PARAMS, GardDeviceError, VirtualBench
from pygard.errors import GardError
from pygard.sim.hil import STATES

SDO_TIMEOUT_S = 0.1                   # the client's, virtual seconds
HALT_LIMIT_S = SDO_TIMEOUT_S + 0.005  # one timeout (NMT STOPPED unseen), then the answer
HALT_TYPICAL_S = 0.005                # otherwise: executed in the next tick, answered at once


def circle_map(r_mm: float = 100.0) -> MotionRestrictionMap:
    m = MotionRestrictionMap(2600, 2200, 0.25)
    m.disc(325.0, 275.0, r_mm + 0.25, True)
    m.disc(325.0, 275.0, r_mm - 0.25, False)
    return m


def snapshot(dev) -> dict:
    return {"map": dev.map_info(), "limits": {k: dev.get_limit(k) for k in LIMITS},
            "params": {k: dev.get_param(k) for k in PARAMS}}


class HostileBus(RuleBasedStateMachine):
    @initialize(seed=st.integers(0, 3), mcu=st.booleans())
    def boot(self, seed, mcu):
        m = circle_map()
        ctrl = Controller(m, ControlParams(path_speed_mm_s=40.0, path_dir=(0.0, 1.0)),
                          spring=SpringForceMap(m, 12.0, shift=2))
        self.bench = VirtualBench(ctrl, seed=seed, mcu=mcu)
        self.rig = self.bench.rig
        self.fw = self.bench.device
        self.dev = self.bench.connect(sdo_timeout_s=SDO_TIMEOUT_S)
        self.fw.boot_and_home()
        self.dev.set_limits(max_speed_mm_s=120.0, max_force_n=60.0)
        self.dev.set_params(path_speed_mm_s=35.0, mass_kg=3.0, damping_n_s_per_m=12.0)
        self.before = snapshot(self.dev)
        self.hostile = HostileNode(self.rig)
        self.halts = []

    def _run(self, ms: float):
        self.rig.run_for(int(ms * 1000))

    # -- normal use ---------------------------------------------------------------
    @rule(mode=st.sampled_from(["transparent", "powered", "aan_hard", "aan_soft"]))
    def run_mode(self, mode):
        try:
            self.dev.run(mode)
        except GardError:
            pass  # refused (state, a hostile's stop) or unanswered: a documented error
        self._run(30)

    @rule()
    def read_state(self):
        try:
            assert self.dev.state in STATES
        except GardError:
            pass
        self._run(5)

    # -- hostile traffic ------------------------------------------------------------
    @rule(cmd=st.sampled_from([0x01, 0x02, 0x80, 0x81, 0x82]), node=st.sampled_from([0, 1, 2, 0x10]))
    def nmt(self, cmd, node):
        self.hostile.nmt(cmd, node)
        self._run(20)

    @rule(n=st.integers(1, 64))
    def sdo_burst(self, n):
        self.hostile.sdo_burst(n)
        self._run(10)

    @rule(index=st.sampled_from([0x2311, 0x2321, 0x1017, 0x2000]))
    def block_initiate(self, index):
        self.hostile.block_initiate(index=index)
        self._run(5)

    @rule(index=st.integers(0, 0xFFFF), sub=st.integers(0, 0xFF), to_server=st.booleans())
    def stray_abort(self, index, sub, to_server):
        self.hostile.abort(index, sub, 0x08000000, to_server=to_server)
        self._run(5)

    @rule(cob=st.sampled_from([0x610, 0x590]), data=st.binary(min_size=0, max_size=8))
    def garbage(self, cob, data):
        self.hostile.garbage(cob, data)
        self._run(5)

    @rule(on=st.booleans())
    def answer_every_request(self, on):
        self.hostile.answer_requests(on)

    # -- the property -----------------------------------------------------------------
    @rule()
    def halt_gets_through(self):
        t0 = self.rig.now_us()
        try:
            self.dev.halt()                   # GardTimeout if it did not get through
        except GardDeviceError as e:
            # a fault the device reported (EMCY) since the last command is raised
            # after the halt went through; a refusal would have no fault
            assert e.fault is not None, e
        dt = (self.rig.now_us() - t0) / 1e6
        self.halts.append(dt)
        assert dt <= HALT_LIMIT_S, f"halt confirmed {dt * 1e3:.1f} ms after the request"
        assert self.fw.state != "running"
        self._run(5)

    @invariant()
    def state_is_documented(self):
        if hasattr(self, "fw"):
            assert self.fw.state in STATES

    def teardown(self):
        if not hasattr(self, "bench"):
            return
        try:
            # the hostile traffic stops; nothing is power cycled
            self.hostile.close()
            self.dev.start()                  # NMT start of the controller, should it be stopped
            self._run(10)
            try:
                self.dev.halt()               # a mode may still run
            except GardDeviceError as e:
                assert e.fault is not None, e
            t0 = self.rig.now_us()
            while (state := self.dev.state) not in ("homing", "ready"):
                # a protective stop is reset as soon as its causes are gone (the drives
                # come back by themselves within ~1 s); other states pass by themselves
                if state == "protective_stop":
                    try:
                        self.dev.reset_fault()
                    except GardDeviceError as e:
                        assert e.abort_code == 0x08000022, e
                assert self.rig.now_us() - t0 < 4_000_000, (
                    f"not back within 4 s: {state}, faults {self.dev.faults}")
                self._run(50)
            if state == "homing" and not self.dev.homed:
                self.dev.home()
            self.dev.wait_state("ready", timeout_s=30)
            assert self.dev.faults == []
            assert snapshot(self.dev) == self.before
            self.dev.halt()                   # and normal use works again
            self.dev.run("transparent")
            self._run(50)
            assert self.dev.state == "running"
            if self.halts:
                assert np.median(self.halts) <= HALT_TYPICAL_S, self.halts
        finally:
            self.bench.close()


HostileBus.TestCase.settings = settings(max_examples=8, stateful_step_count=16, deadline=None)
TestHostileBus = HostileBus.TestCase
