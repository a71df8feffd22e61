"""The app's connection to one GARD controller: a client like any other.

Everything goes through :class:`pygard.device.GardDevice` over CANopen (SDO,
PDO, EMCY, heartbeat), so the same app drives a real controller on
``socketcan``/``pcan``/... or, by default, the emulated device
(:class:`pygard.device.EmulatedBench`: firmware + rig on a python-can
virtual channel, paced at real time) with the mouse as the patient's hand.

The client's calls block (an SDO round trip waits for the device), and the
canopen SDO client serves one transfer at a time: every device call of the
app runs on one worker thread (:class:`DeviceWorker`), in order, except that
an urgent call (e-stop, halt) goes before everything still queued; the
server awaits the returned futures and keeps every call short (it polls
for a move's arrival instead of waiting on the thread), so an e-stop waits
for one SDO transfer at most. Telemetry arrives on the canopen notifier
thread (TelemetryTap).

Safety: the app stays outside the control loop. It produces the PC heartbeat
the firmware watches (0x1016); a killed server or an unplugged cable stops
it, and a running mode then ends in a protective stop (HOST_LINK) within
``HEARTBEAT_CONSUMER_PERIODS`` heartbeat periods of device time.
"""
from __future__ import annotations

import concurrent.futures
import itertools
import queue
import threading
import uuid
from typing import Callable, Optional

from ..core import ControlParams, Controller, MotionRestrictionMap, SpringForceMap
from ..device import EmulatedBench, GardDevice
from .hand import PointerHand
from .telemetry import Sample, TelemetryTap

HEARTBEAT_PERIOD_S = 0.1
# 2 s: long enough that a busy PC's stall (GC, another process) does not trip
# a running patient, short enough that a dead PC stops the device promptly.
HEARTBEAT_CONSUMER_PERIODS = 20
# The emulated device's clock catches up after its host stalls (gard_emulator.clock
# run_paced runs flat out until it is back on time): seconds of device time
# can then pass between two wall-clock heartbeats. In the same process a dead
# app is a dead emulator anyway, so its watch is looser: 5 s.
EMULATED_CONSUMER_PERIODS = 50
# The emulated controller's map: the whole 650 x 550 mm workspace at 0.25 mm,
# with its Spring Force Map at 1 mm cells, as the MCU port holds it.
EMULATED_GRID = (2600, 2200, 0.25)
EMULATED_WORKSPACE_MM = ((5.0, 5.0), (645.0, 545.0))


class DeviceWorker:
    """One thread that runs device calls in order, urgent ones first."""

    def __init__(self, name: str = "gard-device"):
        self._q: queue.PriorityQueue = queue.PriorityQueue()
        self._seq = itertools.count()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn: Callable, *args, urgent: bool = False, **kw) -> concurrent.futures.Future:
        fut: concurrent.futures.Future = concurrent.futures.Future()
        if self._closed:
            fut.set_exception(RuntimeError("the device link is closed"))
            return fut
        self._q.put((0 if urgent else 1, next(self._seq), fut, fn, args, kw))
        return fut

    def _run(self) -> None:
        while True:
            _prio, _n, fut, fn, args, kw = self._q.get()
            if fn is None:
                return
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args, **kw))
            except BaseException as e:  # handed to whoever awaits the call
                fut.set_exception(e)

    def shutdown(self) -> None:
        self._closed = True
        self._q.put((2, next(self._seq), None, None, (), {}))
        self._thread.join(timeout=5)


class DeviceLink:
    """One controller, its worker thread, heartbeat and telemetry tap."""

    def __init__(self, dev: GardDevice, bench: Optional[EmulatedBench] = None,
                 hand: Optional[PointerHand] = None, factor: float = 1.0):
        self.dev = dev
        self.bench = bench
        self.hand = hand            # None on a real device: the patient's own hand is on the handle
        self.factor = float(factor)  # device seconds per wall second (emulator pacing)
        self._worker = DeviceWorker()
        self.tap: Optional[TelemetryTap] = None
        self.period_s = 0.01

    @property
    def emulated(self) -> bool:
        return self.bench is not None

    @classmethod
    def emulated_device(cls, factor: float = 1.0, seed: int = 1) -> "DeviceLink":
        """The emulated device (firmware on the rig) on a fresh virtual channel,
        paced at ``factor`` x real time, with a PointerHand as the patient."""
        w, h, res = EMULATED_GRID
        mrm = MotionRestrictionMap(w, h, res)
        spring = SpringForceMap(mrm, 12.0, shift=2, build=False)
        lo, hi = EMULATED_WORKSPACE_MM
        ctrl = Controller(mrm, ControlParams(workspace_min_mm=lo, workspace_max_mm=hi), spring=spring)
        hand = PointerHand()
        channel = f"gard-app-{uuid.uuid4().hex[:8]}"
        bench = EmulatedBench(ctrl, channel=channel, factor=factor, seed=seed, patient=hand)
        try:
            dev = GardDevice.connect("virtual", channel)
        except Exception:
            bench.close()
            raise
        return cls(dev, bench, hand, factor)

    @classmethod
    def connect(cls, interface: str, channel: str, bitrate: int = 1_000_000) -> "DeviceLink":
        return cls(GardDevice.connect(interface, channel, bitrate=bitrate))

    def start(self, on_sample: Callable[[Sample], None]) -> None:
        """Wait for the controller to answer, start the PC heartbeat and the
        telemetry tap (blocking; call before serving)."""
        self.dev.wait_state("boot", "calibrating", "configuring", "homing", "ready", "running",
                            "protective_stop", timeout_s=30)
        self.period_s = self.dev.get("tpdo1_event_ms") / 1000.0 or 0.01
        periods = EMULATED_CONSUMER_PERIODS if self.emulated else HEARTBEAT_CONSUMER_PERIODS
        consumer_ms = int(round(periods * HEARTBEAT_PERIOD_S * 1000 * self.factor))
        self.dev.start_heartbeat(period_s=HEARTBEAT_PERIOD_S, consumer_ms=consumer_ms)
        self.tap = TelemetryTap(self.dev, self.period_s, on_sample)

    def call(self, fn: Callable, *args, urgent: bool = False, **kw) -> concurrent.futures.Future:
        """Run ``fn(*args, **kw)`` on the device thread: after every earlier
        call, or with ``urgent`` before every call not yet started."""
        return self._worker.submit(fn, *args, urgent=urgent, **kw)

    def abandon(self) -> None:
        """What a killed server looks like to the device: the heartbeat and
        every frame stop, no command is sent (tests of the firmware's watch)."""
        if self.tap is not None:
            self.tap.close()
        self.dev.stop_heartbeat()

    def close(self) -> None:
        """Orderly end: halt a running mode, stop the heartbeat (and turn the
        device's watch off, so the halted device reports no loss), close."""
        try:
            fut = self.call(self._shutdown)
            fut.result(timeout=5)
        except Exception:  # closing anyway: the heartbeat watch stops a running mode
            pass
        self._worker.shutdown()
        if self.tap is not None:
            self.tap.close()
        self.dev.close()
        if self.bench is not None:
            self.bench.close()

    def _shutdown(self) -> None:
        if self.dev.state == "running":
            self.dev.halt()
        self.dev.set("host_heartbeat", 0, raise_faults=False)
