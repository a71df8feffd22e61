"""What the app does, apart from the web: the device's state in words, the
therapist's commands, the map on the device and its local mirror, ROM
recording, the game or mode being run and its trial in the store
(records.py), the console's patients, sessions and plans, and the pages'
presence.

Threads: all of this object's state lives on the asyncio loop of the server.
Telemetry arrives on the canopen thread and is handed to the loop; device
calls run on the link's device thread (:meth:`DeviceLink.call`) and are
awaited. A page is a :class:`Client` with a role: the therapist console may
do everything, the patient screen only what :data:`PATIENT_COMMANDS` lists —
checked here, on the server, whatever the page sends.
"""
from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import gc
import json
import math
import time
from collections import deque
from typing import Optional

from ..core import MODE_NAMES
from ..device import FAULTS, LIMITS, PARAMS, GardDeviceError
from ..errors import GardError, GardInvalidArgument, GardStateError
from ..store.records import LIMBS, SIDES
from . import library
from . import plan
from .game import Context, Staircase, check_level
from .games import GAMES
from .library import Grid, LibraryMap
from .link import DeviceLink
from .modes import CONFIG_ONLY, MODE_ASSISTANCE, MODE_PARAMS, PARAM_FORM
from .records import Records, TrialRun
from .telemetry import Sample
from .trace import StageTrace

PATIENT_COMMANDS = {"alive", "hand", "hand_release", "pause", "resume", "status"}
PRESENCE_TIMEOUT_S = 1.0     # no live page for this long while running: halt
# A page answers every PAGE_ALIVE_EVERY-th telemetry message with how many it
# has (its presence, and the server's flow control; the page reads the number
# from the status message). At most IN_FLIGHT sets are sent and not yet
# answered: a page that falls behind (a starved browser) would otherwise hold
# a backlog in the socket, each set older than the last (30 in flight were
# 300 ms of it, the p99 latency measured on a loaded machine: docs/app.md).
# 10 is 100 ms at 100 Hz: a window of 5 (50 ms) cut a starved page (its
# answers 60 ms late) to 35-43 sets/s, under the 50 the issue asks, while the
# page's own stalls, not the window, set its latency (docs/performance.md).
PAGE_ALIVE_EVERY = 2
IN_FLIGHT = 10
ROM_MIN_STEP_MM = 1.0
ROM_START_MARGIN_MM = 10.0   # a ROM recording starts at least this far inside the workspace

STATE_WORDS = {"boot": "booting", "calibrating": "calibrating the force sensor",
               "configuring": "configuring the drives", "homing": "not homed: press Home",
               "ready": "ready", "running": "running", "protective_stop": "stopped"}
FAULT_WORDS = {
    "none": "no fault", "soft_limit": "the handle reached the workspace's soft limit",
    "overspeed": "the handle moved faster than allowed", "overaccel": "the handle accelerated harder than allowed",
    "following": "a drive did not follow its command", "force_limit": "the hand force exceeded the clinician limit",
    "force_stale": "the force sensor stopped sending", "force_saturated": "the force sensor saturated",
    "force_sensor": "the force sensor failed", "drive_fault": "a drive reported a fault",
    "drive_comm": "a drive stopped answering", "drive_config": "a drive refused its configuration",
    "can_tx": "the controller could not send on the CAN bus", "can_bus_off": "the CAN bus is off",
    "limit_switch": "a limit switch tripped", "homing": "homing failed",
    "tick_missed": "the control loop missed a tick", "tick_overrun": "a control tick ran too long",
    "host_link": "the PC's heartbeat was lost", "motion": "the motion could not be executed",
    "external": "the e-stop was pressed"}
assert set(FAULT_WORDS) == set(FAULTS), "a fault without words"

LIMIT_FORM = {"max_speed_mm_s": ("max speed", "mm/s"), "max_force_n": ("max hand force", "N"),
              "workspace_min_x_mm": ("workspace min x", "mm"), "workspace_min_y_mm": ("workspace min y", "mm"),
              "workspace_max_x_mm": ("workspace max x", "mm"), "workspace_max_y_mm": ("workspace max y", "mm")}
assert set(LIMIT_FORM) == set(LIMITS)


class CommandError(GardError):
    """A command the app refuses, with the reason for the page."""


class Client:
    """One connected page."""

    def __init__(self, role: str, send, on_sent=None):
        self.role = role
        self.send = send                     # async fn(str)
        self.on_sent = on_sent               # fn(seq) after a telemetry message went out (the stage trace)
        self.last_alive = time.monotonic()
        self.control: asyncio.Queue = asyncio.Queue()
        # the newest telemetry set not yet sent, (seq, text): a newer one
        # replaces it, so what goes out when the window opens is the latest
        # set, never a backlog (the page only draws the newest; the trial's
        # rows are recorded on the server from every set)
        self.telemetry: Optional[tuple] = None
        self.superseded = 0   # sets replaced before they could be sent (the page was behind)
        self.wake = asyncio.Event()
        self.sent = 0
        self.received = 0     # telemetry messages the page says it has

    def alive(self, n=None) -> None:
        self.last_alive = time.monotonic()
        if isinstance(n, int) and 0 <= n <= self.sent:
            self.received = n
            self.wake.set()

    def push(self, text: str, telemetry: Optional[int] = None) -> None:
        """Queue a message; ``telemetry`` is the set's ``seq`` for a telemetry message."""
        if telemetry is None:
            self.control.put_nowait(text)
        else:
            if self.telemetry is not None:
                self.superseded += 1
            self.telemetry = (telemetry, text)
        self.wake.set()

    async def pump(self) -> None:
        """Send what is queued, control messages first."""
        while True:
            await self.wake.wait()
            self.wake.clear()
            while not self.control.empty():
                await self.send(self.control.get_nowait())
            if self.telemetry is not None and self.sent - self.received < IN_FLIGHT:
                (seq, text), self.telemetry = self.telemetry, None
                await self.send(text)
                self.sent += 1
                if self.on_sent is not None:
                    self.on_sent(seq)


@dataclasses.dataclass
class GameRun:
    game: object
    setup: object
    trial: Optional[TrialRun]  # None: not recorded (no patient, or no store)
    adapter: Optional[Staircase]
    exercise: Optional[tuple] = None   # (prescription id, position) of the plan it runs
    limit_s: Optional[float] = None    # the exercise's duration (game time)
    started: bool = False      # the device runs the game's mode
    paused: bool = False
    t_s: float = 0.0           # game time: only the stepped sets count
    last_state: Optional[dict] = None
    score: float = 0.0
    result: Optional[dict] = None
    level_sum: float = 0.0     # difficulty summed over the stepped sets (the trial's mean level)
    steps: int = 0


@dataclasses.dataclass
class ModeRun:
    """A mode run from the console or a plan: one trial from Run to the
    device leaving RUNNING (or the exercise's duration)."""

    mode: str
    map: LibraryMap
    trial: Optional[TrialRun]
    exercise: Optional[tuple] = None
    limit_s: Optional[float] = None
    t_s: float = 0.0            # running time
    seen_running: bool = False
    end_reason: Optional[str] = None   # what the command that stops it says (else the device's state)


def _err_text(e: BaseException) -> str:
    return str(e) or type(e).__name__


class AppService:
    def __init__(self, link: DeviceLink, records: Records, patient: Optional[str] = None):
        self.link = link
        self.records = records
        self.first_patient = patient
        self.mode_run: Optional[ModeRun] = None
        self.rom_trial: Optional[TrialRun] = None
        self.map_edited = False                       # the device's map was edited live since its upload
        self.loop: Optional[asyncio.AbstractEventLoop] = None
        self.clients: set = set()
        self.latest: Optional[Sample] = None
        self.status: dict = {}
        self.grid: Optional[Grid] = None
        self.current: Optional[LibraryMap] = None     # the app's mirror of the device's map
        self.path: Optional[LibraryMap] = None        # the last trajectory (path tracing)
        self.rom: Optional[LibraryMap] = None         # the patient's ROM, from the store
        self.rom_points: Optional[list] = None        # recording
        self.rom_preview: Optional[LibraryMap] = None
        self.rom_source: Optional[str] = None         # the trial that recorded the preview
        self.map_version = 0
        self.map_png = b""
        self.rom_png = b""
        self.run: Optional[GameRun] = None
        self.log: deque = deque(maxlen=200)
        self.homing_requested = False
        self.halted_for_presence = 0
        self.presence_timeout_s = PRESENCE_TIMEOUT_S  # the browser tests give a loaded machine's pages longer
        self._refresh_pending = False
        self._refresh_again = False
        self._refresh_task = None
        self._watch_task = None
        self.trace: Optional[StageTrace] = None       # gard bench's latency stages (trace.py), else off

    # -- life cycle -------------------------------------------------------------------
    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        loop = self.loop
        self.records.on_problem = lambda text: loop.call_soon_threadsafe(self.note, text)
        self.records.on_change = lambda: loop.call_soon_threadsafe(self._records_changed)
        await asyncio.to_thread(self.link.start, self._on_sample_threadsafe)
        await self.dev_call(self._read_geometry)
        await self.set_map(library.workspace(self.grid), upload=False)
        if not self.records.available:
            self.note(f"not recording: {self.records.problem}")
        elif self.first_patient:
            try:
                await self.choose_patient(self.first_patient)
            except GardError as e:
                self.note(f"--patient {self.first_patient}: {e}")
        await self.refresh()
        self._watch_task = asyncio.create_task(self._watch_presence())
        # what is alive now (the firmware's and the client's tables, the
        # store, numpy, Starlette) lives as long as the server: keep it out of
        # the collector's full passes, which otherwise stop every thread for
        # up to 15 ms (measured by gard bench, gc_pauses_ms); the garbage of
        # the start-up first, or it would never be collected
        gc.collect()
        gc.freeze()

    async def stop(self) -> None:
        if self._watch_task:
            self._watch_task.cancel()
        ends = []
        if self.run is not None and self.run.started:
            ends.append(self._end_run({"stopped": "server shutdown", "score": self.run.score}, "stopped"))
        ends.append(self._end_mode_run("stopped"))
        ends.append(self._end_rom_trial("stopped"))
        for f in ends:
            if f is not None:
                with contextlib.suppress(GardError):
                    await f
        if self.records.session is not None:
            with contextlib.suppress(GardError):
                await self.records.end_session("completed")
        await asyncio.to_thread(self.link.close)
        await asyncio.to_thread(self.records.close)

    def _read_geometry(self) -> None:
        dev = self.link.dev
        info = dev.map_info()
        lo = (dev.get_limit("workspace_min_x_mm"), dev.get_limit("workspace_min_y_mm"))
        hi = (dev.get_limit("workspace_max_x_mm"), dev.get_limit("workspace_max_y_mm"))
        self.grid = Grid(info["width"], info["height"], info["res_mm"], lo, hi)

    async def dev_call(self, fn, *a, urgent: bool = False, **kw):
        return await asyncio.wrap_future(self.link.call(fn, *a, urgent=urgent, **kw))

    async def stop_motion(self) -> None:
        """Halt a running mode or move and wait (here, not on the device
        thread) until the device is out of RUNNING."""
        dev = self.link.dev
        if await self.dev_call(lambda: dev.state) != "running":
            return
        await self.dev_call(dev.halt, urgent=True)
        await self._poll(lambda: dev.state != "running", 5.0, "the device did not stop")

    async def move_to(self, x_mm: float, y_mm: float, speed_mm_s: float, timeout_s: float = 30.0) -> None:
        """A straight move, its arrival polled from the loop (the e-stop never
        waits behind it)."""
        dev = self.link.dev
        await self.dev_call(dev.move_to, x_mm, y_mm, speed_mm_s, None)
        await self._poll(lambda: dev.state != "running" or dev.arrived, timeout_s,
                         f"the move to ({x_mm:.0f}, {y_mm:.0f}) mm did not arrive")
        if await self.dev_call(lambda: dev.state) != "running":
            raise CommandError(f"the move to ({x_mm:.0f}, {y_mm:.0f}) mm was stopped: {self.state_words()}")

    async def _poll(self, predicate, timeout_s: float, what: str, every_s: float = 0.02) -> None:
        t_end = time.monotonic() + timeout_s
        while not await self.dev_call(predicate):
            if time.monotonic() > t_end:
                raise CommandError(f"{what} within {timeout_s:g} s")
            await asyncio.sleep(every_s)

    @property
    def homed(self) -> bool:
        """From the latest telemetry (0x2503 bit 0), fresher than the last status read."""
        return self.latest is not None and self.latest.flag("homed")

    @property
    def device_state(self) -> str:
        return self.latest.state if self.latest is not None else self.status.get("state", "boot")

    # -- status ------------------------------------------------------------------------
    def _read_status(self) -> dict:
        dev = self.link.dev
        state = dev.state
        faults = dev.faults
        mode = dev.get("mode")
        params = {n: round(dev.get_param(n), 4) for n in PARAM_FORM}
        limits = {n: round(dev.get_limit(n), 3) for n in LIMITS}
        device_limits = {n: round(v, 3) for n, v in dev.device_limits().items()}
        return {"state": state, "homed": dev.homed, "faults": faults, "mode": MODE_NAMES.get(mode, "idle"),
                "map": dev.map_info(), "params": params, "limits": limits, "device_limits": device_limits}

    async def refresh(self) -> None:
        try:
            st = await self.dev_call(self._read_status)
        except GardError as e:
            self.note(f"status read failed: {e}")
            return
        self.status = st
        self.broadcast(self.status_message())

    def _schedule_refresh(self) -> None:
        # A change seen while a refresh is on its way is read again after it:
        # that refresh may have read the state before the change (a boot that
        # went from configuring to homing between its reads stayed
        # "configuring" on the page until the next change).
        if self._refresh_pending:
            self._refresh_again = True
            return
        self._refresh_pending = True

        async def go():
            try:
                while True:
                    self._refresh_again = False
                    await self.refresh()
                    if not self._refresh_again:
                        break
            finally:
                self._refresh_pending = False
        self._refresh_task = asyncio.ensure_future(go())   # the loop keeps tasks weakly only

    def state_words(self) -> str:
        st = self.status
        s = st.get("state", "boot")
        if s == "homing" and self.homing_requested:
            return "homing…"
        if s == "running":
            mode = st.get("mode", "idle")
            return f"running {mode.replace('_', ' ')}" if mode != "idle" else "running (a move)"
        if s == "protective_stop":
            first = self.latest.fault if self.latest is not None and self.latest.fault != "none" else None
            names = st.get("faults") or ([first] if first else [])
            return "stopped: " + ("; ".join(FAULT_WORDS.get(f, f) for f in names) or "protective stop")
        return STATE_WORDS.get(s, s)

    def status_message(self) -> str:
        run = self.run
        game = None
        if run is not None:
            game = {"name": run.game.name, "title": run.game.title, "mode": run.game.mode, "level": run.game.level,
                    "adapt": run.adapter is not None, "started": run.started, "paused": run.paused,
                    "view": run.setup.view, "score": run.score, "result": run.result}
        return json.dumps({
            "type": "status", "words": self.state_words(), "device": self.status, "emulated": self.link.emulated,
            "alive_every": PAGE_ALIVE_EVERY,
            "map": {"name": self.current.name if self.current else None,
                    "kind": self.current.kind if self.current else None, "version": self.map_version,
                    "path": None if self.path is None else self.path.name},
            "extent_mm": list(self.grid.extent) if self.grid else None,
            "rom": {"kept": self.rom is not None, "ref": self.rom.ref if self.rom else None,
                    "recording": self.rom_points is not None,
                    "preview": self.rom_preview is not None,
                    "points": len(self.rom_points) if self.rom_points is not None else 0},
            "game": game, "records": self.records.status(), "recording": self._recording_what(),
            "games": {n: g.describe() for n, g in GAMES.items()},
            "library": library.BUNDLED, "param_form": PARAM_FORM, "mode_params": MODE_PARAMS,
            "limit_form": LIMIT_FORM,
            "hand": None if self.link.hand is None else {"k_n_per_mm": self.link.hand.k,
                                                         "max_force_n": self.link.hand.max_force_n},
            "log": list(self.log)[-12:]})

    def _active_trial(self) -> Optional[TrialRun]:
        if self.run is not None and self.run.started and self.run.trial is not None:
            return self.run.trial
        return self.mode_run.trial if self.mode_run is not None else self.rom_trial

    def _recording_what(self) -> Optional[dict]:
        """The trial being recorded now, for the pages (ids only)."""
        for what, trial in (("game", self.run.trial if self.run is not None and self.run.started else None),
                            ("mode", self.mode_run.trial if self.mode_run is not None else None),
                            ("rom", self.rom_trial)):
            if trial is not None:
                return {"what": what, "trial": trial.id, "session": trial.session_id}
        return None

    def _records_changed(self) -> None:
        """The store changed (a trial ended, a patient was added): pages that
        show it ask again (the therapist's command ``records``)."""
        self.broadcast(json.dumps({"type": "records", "status": self.records.status()}))

    def note(self, text: str, **extra) -> None:
        entry = {"t": time.strftime("%H:%M:%S"), "text": text, **extra}
        self.log.append(entry)
        self.broadcast(json.dumps({"type": "log", **entry}))

    # -- pages ----------------------------------------------------------------------------
    def add_client(self, c: Client) -> None:
        self.clients.add(c)
        c.push(self.status_message())

    def remove_client(self, c: Client) -> None:
        self.clients.discard(c)
        self._check_presence()

    def broadcast(self, text: str, telemetry: Optional[int] = None) -> None:
        for c in list(self.clients):
            c.push(text, telemetry)

    async def _watch_presence(self) -> None:
        while True:
            await asyncio.sleep(0.1)
            self._check_presence()

    def _check_presence(self) -> None:
        """No live page while the device runs: halt it (the tab was closed,
        the browser died or the network between them is gone)."""
        s = self.latest
        if s is None or s.state != "running":
            return
        now = time.monotonic()
        if any(now - c.last_alive < self.presence_timeout_s for c in self.clients):
            return
        if self.halted_for_presence and now - self.halted_for_presence < 1.0:
            return
        self.halted_for_presence = now
        if self.run is not None:
            self.run.paused = True
        if self.mode_run is not None:
            self.mode_run.end_reason = "stopped"
        self.note(f"no page has answered for {self.presence_timeout_s:g} s: device halted")
        asyncio.ensure_future(self._halt_quietly())

    async def _halt_quietly(self) -> None:
        try:
            await self.stop_motion()
        except GardError as e:
            self.note(f"halt failed: {e}")
        await self.refresh()

    # -- telemetry --------------------------------------------------------------------------
    def _on_sample_threadsafe(self, s: Sample) -> None:
        loop = self.loop
        if loop is not None and not loop.is_closed():
            if self.trace is not None:
                self.trace.tapped(s.seq, s.wall_s)
            loop.call_soon_threadsafe(self._on_sample, s)

    def telemetry_sent(self, seq: int) -> None:
        if self.trace is not None:
            self.trace.sent(seq)

    def _on_sample(self, s: Sample) -> None:
        trace = None if self.trace is None else self.trace.row(s.seq)
        prev = self.latest
        self.latest = s
        if prev is None or (prev.state, prev.mode, prev.fault) != (s.state, s.mode, s.fault):
            if s.state != "homing":
                self.homing_requested = False
            self._schedule_refresh()
            if self.run is not None and self.run.started and s.state != "running" and not self.run.paused:
                self.run.paused = True
                self._trial_event(self.run, {"kind": "device_stopped", "state": s.state, "fault": s.fault})
                self.note(f"game paused: the device is {s.state.replace('_', ' ')}")
        if self.rom_points is not None:
            p = self.rom_points
            if not p or math.hypot(s.pos_mm[0] - p[-1][0], s.pos_mm[1] - p[-1][1]) >= ROM_MIN_STEP_MM:
                p.append(s.pos_mm)
        if self.rom_trial is not None:
            self.records.sample(self.rom_trial, s)
        if self.mode_run is not None:
            self._step_mode_run(self.mode_run, s)
        game = None
        run = self.run
        if run is not None:
            if run.trial is not None and run.started:
                self.records.sample(run.trial, s)   # before the step: an event is stamped with this set's time
            if run.started and not run.paused and s.state == "running":
                game = self._step_game(run, s)
            else:
                game = run.last_state
        hand = self.link.hand
        msg = s.to_json()
        msg["type"] = "t"
        msg["hand"] = None if hand is None else {"pointer": hand.pointer_mm, "force_n": hand.last_force_n}
        msg["game"] = game
        text = json.dumps(msg)
        if trace is not None:
            trace.append(time.time())
        self.broadcast(text, telemetry=s.seq)

    # -- games -----------------------------------------------------------------------------------
    def _trial_event(self, run, e: dict) -> None:
        if run.trial is not None:
            self.records.event(run.trial, e)

    def _step_game(self, run: GameRun, s: Sample):
        run.t_s += self.link.period_s
        run.level_sum += run.game.level
        run.steps += 1
        step = run.game.step(dataclasses.replace(s, t_s=run.t_s))
        run.last_state = step.state
        run.score = step.score
        for e in step.events:
            self._trial_event(run, e)
            if e.get("kind") == "outcome" and run.adapter is not None:
                a = run.adapter.feed(e["success"], run.game.level)
                if a is not None:
                    run.game.set_level(a["to"])
                    self._trial_event(run, a)
                    self.note(f"difficulty {a['from']} → {a['to']} (success rate {a['success_rate']:.0%})", event=a)
                    self.broadcast(self.status_message())   # the console's game line shows the new level
            if e.get("kind") in ("level", "done", "wall_cleared", "adapt"):
                self.note(f"{run.game.title}: {e['kind'].replace('_', ' ')}", event=e)
        if step.edits:
            asyncio.ensure_future(self.live_edits(step.edits, source=run.game.name))
        if step.target_mm is not None:
            self.link.call(self.link.dev.send_game_target, *step.target_mm)
        over = run.limit_s is not None and run.t_s >= run.limit_s - 1e-9
        if step.done or over:
            if over and not step.done:
                self._trial_event(run, {"kind": "duration_reached", "duration_s": run.limit_s})
            self._end_run({"score": step.score, "state": step.state}, "completed")
            asyncio.ensure_future(self._halt_quietly())
        return step.state

    def _end_run(self, result: dict, end_reason: str):
        """End the game's trial (its outcome to the store, the game stays on
        the page with its result); the store's work as a future, or None."""
        run = self.run
        if run is None or not run.started:
            return None
        run.result = result
        run.started = False
        fut = None
        if run.trial is not None:
            g = run.game
            mean_level = run.level_sum / run.steps if run.steps else g.level
            lm = run.setup.map
            trajectory = lm.kind == "trajectory" and lm.path_mm is not None
            fut = self._finish_trial(run.trial, score=run.score, success=g.trial_success(run.trial.outcomes),
                                     assistance_level=g.assistance_level(mean_level), end_reason=end_reason,
                                     path_mm=lm.path_mm if trajectory else None,
                                     path_closed=lm.closed if trajectory else None)
            run.trial = None
        self.broadcast(self.status_message())
        return fut

    def _finish_trial(self, trial: TrialRun, **outcome):
        """The trial's end to the store, with the device's map as it is now
        (a snapshot: the mirror may be edited while the metrics compute)."""
        m = self.current.mrm
        mask = m.to_mask()
        outcome["mrm"] = lambda: type(m).from_mask(mask, m.res_mm, m.origin_mm)
        fut = self.records.end_trial(trial, **outcome)

        def said(f):
            if f.cancelled():
                return
            e = f.exception()
            if e is not None:
                self.note(f"trial {trial.id} could not be ended: {e}")
            else:
                t = f.result()
                self.note(f"trial {t.id} kept: {t.activity}, {t.telemetry_rows} telemetry rows, "
                          f"{t.end_reason}" + (f", score {t.score:g}" if t.score is not None else ""))
        fut.add_done_callback(said)
        return fut

    # -- a mode run as a trial --------------------------------------------------------------
    def _step_mode_run(self, mr: ModeRun, s: Sample) -> None:
        if mr.trial is not None:
            self.records.sample(mr.trial, s)
        if s.state == "running":
            mr.seen_running = True
            mr.t_s += self.link.period_s
            if mr.limit_s is not None and mr.t_s >= mr.limit_s - 1e-9:
                if mr.trial is not None:
                    self.records.event(mr.trial, {"kind": "duration_reached", "duration_s": mr.limit_s})
                self._end_mode_run("completed")
                asyncio.ensure_future(self._halt_quietly())
        elif mr.seen_running:   # halted, e-stopped, faulted: the run is over
            reason = mr.end_reason or ("completed" if s.fault == "none" else
                                       "stopped" if s.fault == "external" else "error")
            if mr.trial is not None and s.fault != "none":
                self.records.event(mr.trial, {"kind": "device_stopped", "fault": s.fault,
                                              "words": FAULT_WORDS.get(s.fault, s.fault)})
            self._end_mode_run(reason)

    def _end_mode_run(self, end_reason: str):
        mr, self.mode_run = self.mode_run, None
        if mr is None:
            return None
        self.note(f"{mr.mode.replace('_', ' ')} ended ({end_reason})")
        if mr.trial is None:
            return None
        trajectory = mr.map.kind == "trajectory" and mr.map.path_mm is not None
        return self._finish_trial(mr.trial, assistance_level=MODE_ASSISTANCE.get(mr.mode),
                                  end_reason=end_reason, path_mm=mr.map.path_mm if trajectory else None,
                                  path_closed=mr.map.closed if trajectory else None)

    def _end_rom_trial(self, end_reason: str):
        t, self.rom_trial = self.rom_trial, None
        return None if t is None else self._finish_trial(t, assistance_level=MODE_ASSISTANCE["transparent"],
                                                         end_reason=end_reason)

    def _map_ref(self, lm: LibraryMap, game: Optional[str] = None) -> Optional[str]:
        """The store's name of the map a trial runs on (records.map_ref)."""
        if game is not None and (lm.ref is None or lm.ref.startswith("app:")):
            return f"game:{game}"         # the game's own (a maze, a path in the ROM)
        return "app:edited" if self.map_edited and lm is self.current else lm.ref

    async def _begin_trial(self, mode: str, activity: str, map_ref, params: dict, exercise=None):
        """A trial in the store for the chosen patient, or None (said once on the page) if none is kept."""
        if not self.records.recording:
            why = (f"the store could not be opened ({self.records.problem})" if not self.records.available
                   else "no patient is chosen")
            self.note(f"{activity.replace('_', ' ')}: not recorded ({why})")
            return None
        trial = await self.records.begin_trial(mode, activity, map_ref, params, exercise)
        self.note(f"recording trial {trial.id} ({activity.replace('_', ' ')}) in session {trial.session_id}")
        return trial

    def _check_free(self) -> None:
        """Nothing else runs a trial: a new game, mode or ROM recording may start."""
        if self.run is not None and self.run.started:
            raise CommandError(f"{self.run.game.title} is running: stop it first")
        if self.rom_points is not None:
            raise CommandError("the ROM recording is running: stop it first")

    async def start_game(self, name: str, level=3, mode: Optional[str] = None, seed: int = 0,
                         adapt: bool = False, options: Optional[dict] = None, exercise: Optional[tuple] = None,
                         limit_s: Optional[float] = None) -> dict:
        if name not in GAMES:
            raise CommandError(f"no game {name!r}; games are {sorted(GAMES)}")
        self._check_free()
        if not self.homed:
            raise CommandError("home the device first")
        if self.device_state == "protective_stop":
            raise CommandError("the device is stopped: reset the fault first")
        if not isinstance(adapt, bool):
            raise CommandError(f"adapt {adapt!r}: true or false")
        ctx = Context(self.grid, self.rom or library.workspace(self.grid), self.path, self.current)
        try:
            seed = int(seed)
        except (TypeError, ValueError):
            raise CommandError(f"seed {seed!r}: a whole number") from None
        game = GAMES[name](ctx, level=check_level(level), seed=seed, mode=mode, **(options or {}))
        setup = await asyncio.to_thread(game.setup)
        await self._stop_mode_run("completed")
        await self.set_map(setup.map, upload=True)
        params = dict(setup.params)
        dev = self.link.dev

        async def prepare():
            if setup.zone_mm is not None:
                await self.dev_call(dev.set_params, zone_mm=setup.zone_mm)
            await self.dev_call(dev.set_params, **params)
            if setup.start_mm is not None:
                speed = min(80.0, self.status.get("limits", {}).get("max_speed_mm_s", 80.0))
                await self.move_to(*setup.start_mm, speed_mm_s=speed)
            await self.dev_call(dev.run, setup.mode)
        # what ran, for the store: the difficulty, the game's options, the device's parameters
        trial_params = {"level": game.level, "seed": seed, "adapt": adapt, **game.opts, **params}
        if setup.zone_mm is not None:
            trial_params["zone_mm"] = setup.zone_mm
        run = GameRun(game, setup, None, Staircase() if adapt else None, exercise, limit_s)
        self.run = run
        try:
            await prepare()
            run.trial = await self._begin_trial(setup.mode, name, self._map_ref(setup.map, name), trial_params,
                                                exercise)
        except GardError:
            self.run = None
            with contextlib.suppress(GardError):
                await self.stop_motion()
            await self.refresh()
            raise
        run.started = True
        self.note(f"{game.title} started ({setup.mode.replace('_', ' ')}, level {game.level})")
        await self.refresh()
        return {"game": name, "mode": setup.mode, "view": setup.view}

    async def stop_game(self) -> dict:
        run = self.run
        if run is None:
            raise CommandError("no game is running")
        fut = self._end_run({"stopped": "by the therapist", "score": run.score, "state": run.last_state},
                            "stopped")
        await self.stop_motion()
        self.run = None
        if fut is not None:
            await fut
        await self.refresh()
        return {"score": run.score}

    async def pause(self) -> dict:
        run = self.run
        if run is not None:
            run.paused = True
            self._trial_event(run, {"kind": "pause"})
        if self.mode_run is not None:
            self.mode_run.end_reason = "stopped"
        await self.stop_motion()
        self.note("paused")
        await self.refresh()
        return {"paused": True}

    async def resume(self) -> dict:
        run = self.run
        if run is None or not run.started:
            raise CommandError("nothing to resume: no game is running")
        if self.device_state == "protective_stop":
            raise CommandError("the device is stopped: the therapist resets the fault first")
        await self.dev_call(self.link.dev.run, run.setup.mode)
        run.paused = False
        self._trial_event(run, {"kind": "resume"})
        self.halted_for_presence = 0
        self.note("resumed")
        await self.refresh()
        return {"paused": False}

    # -- maps ---------------------------------------------------------------------------------------
    async def set_map(self, lm: LibraryMap, upload: bool = True) -> dict:
        if upload:
            try:
                await self.dev_call(self.link.dev.upload_map, lm.mrm)
            except GardDeviceError as e:
                if e.abort_code == 0x08000022:
                    raise CommandError("a new map is uploaded only while no mode runs (halt first); "
                                       "the drawing tools edit the map live") from None
                raise CommandError(f"map upload: {e}; the device keeps its map") from None
        # the mirror is a copy: live edits change it, never the ROM or the path it came from
        self.current = dataclasses.replace(lm, mrm=await asyncio.to_thread(_copy_map, lm.mrm))
        self.map_edited = False
        if lm.kind == "trajectory" and lm.path_mm is not None:
            self.path = lm
        await self._map_changed()
        self.note(f"map: {lm.name}")
        await self.refresh()
        return lm.describe()

    async def _map_changed(self) -> None:
        self.map_png = await asyncio.to_thread(library.view_png, self.current.mrm)
        self.map_version += 1
        self.broadcast(json.dumps({"type": "map", "version": self.map_version}))

    async def live_edits(self, edits, source: str = "console") -> dict:
        """Edits on the device (in any state: the paper's dynamic interaction)
        and on the local mirror, in order."""
        try:
            for e in edits:  # one device call each: an e-stop can pass between them
                await self.dev_call(e.send, self.link.dev)
                e.apply(self.current.mrm)  # the mirror follows what the device took
                self.map_edited = True
            gen = await self.dev_call(lambda: self.link.dev.map_info()["generation"])
        except GardError as e:
            self.note(f"map edit refused: {e}")
            await self._map_changed()
            raise
        await self._map_changed()
        self._schedule_refresh()
        return {"generation": gen, "edits": len(edits), "source": source}

    # -- ROM -------------------------------------------------------------------------------------------
    async def rom_start(self) -> dict:
        if not self.homed:
            raise CommandError("home the device first")
        self._check_free()
        await self._stop_mode_run("completed")
        await self.set_map(library.workspace(self.grid), upload=True)
        (x, y), lo, hi = self.latest.pos_mm, self.grid.lo_mm, self.grid.hi_mm
        if not (lo[0] < x < hi[0] and lo[1] < y < hi[1]):
            # at home the handle sits on the workspace's edge, where Transparent cannot take it
            # anywhere: into the workspace first (the recording starts there)
            m = ROM_START_MARGIN_MM
            await self.move_to(min(max(x, lo[0] + m), hi[0] - m), min(max(y, lo[1] + m), hi[1] - m), 40.0)
            await self.stop_motion()
        await self.dev_call(self.link.dev.run, "transparent")
        self.rom_trial = await self._begin_trial("transparent", "rom_recording", None, {})
        self.rom_points = []
        self.rom_preview = None
        self.rom_source = None
        self.note("ROM recording: move the handle round the largest comfortable path, then Stop")
        await self.refresh()
        return {"recording": True}

    async def rom_stop(self) -> dict:
        if self.rom_points is None:
            raise CommandError("no ROM recording is running")
        pts, self.rom_points = self.rom_points, None
        await self.stop_motion()
        trial = self.rom_trial
        fut = self._end_rom_trial("completed")
        if fut is not None:
            with contextlib.suppress(GardError):   # said on the page by _finish_trial
                await fut
            self.rom_source = trial.id
        if len(pts) < 10:
            await self.refresh()
            raise CommandError(f"the recording has {len(pts)} points 1 mm apart: move the handle round a path")
        self.rom_preview = await asyncio.to_thread(library.rom, self.grid, pts)
        self.rom_png = await asyncio.to_thread(library.view_png, self.rom_preview.mrm)
        desc = self.rom_preview.describe()
        self.note(f"ROM preview: {desc['permitted_mm2'] / 100:.0f} cm²" + (
            "" if self.rom_preview.closed else " (the path did not come back to its start: only a band along it; "
                                               "record again, ending where it began)"))
        await self.refresh()
        return desc

    async def rom_keep(self) -> dict:
        """The preview becomes the patient's ROM map in the store (rebuilt
        from the store's record: what the games use is what was kept)."""
        if self.rom_preview is None:
            raise CommandError("no ROM preview: record one first")
        p = self.records.require_patient()
        self.rom = await self.records.keep_rom(self.grid, self.rom_preview.path_mm, self.rom_source)
        self.rom_preview = None
        self.note(f"ROM {self.rom.ref[4:]} kept for {p.id} (games place their targets inside it)")
        await self.refresh()
        return dict(self.rom.describe(), ref=self.rom.ref)

    # -- commands -------------------------------------------------------------------------------------
    async def handle(self, c: Client, cmd: str, args: dict):
        if cmd == "alive":
            c.alive(args.get("n") if isinstance(args, dict) else None)
            return None
        c.last_alive = time.monotonic()
        if c.role != "therapist" and cmd not in PATIENT_COMMANDS:
            raise CommandError(f"the patient screen may not {cmd.replace('_', ' ')}: "
                               "modes, maps, limits, games and records are the therapist's")
        fn = getattr(self, f"cmd_{cmd}", None)
        if fn is None:
            raise CommandError(f"unknown command {cmd!r}")
        if not isinstance(args, dict):
            raise CommandError("args must be an object")
        try:
            return await fn(**args)
        except TypeError as e:
            raise CommandError(f"{cmd}: {e}") from None

    async def _device(self, what: str, fn, *a, urgent: bool = False, **kw):
        try:
            r = await self.dev_call(fn, *a, urgent=urgent, **kw)
        except GardDeviceError as e:
            await self.refresh()
            raise CommandError(f"{what}: {e}") from None
        await self.refresh()
        return r

    async def cmd_status(self):
        return json.loads(self.status_message())

    async def cmd_home(self):
        self.homing_requested = True
        await self._device("home", self.link.dev.home)
        return {"words": self.state_words()}

    async def cmd_estop(self):
        if self.run is not None:
            self.run.paused = True
            self._trial_event(self.run, {"kind": "estop"})
        if self.mode_run is not None:
            self.mode_run.end_reason = "stopped"
        if self.rom_points is not None:
            self.rom_points = None
            self._end_rom_trial("stopped")
        await self._device("e-stop", self.link.dev.estop, urgent=True)
        self.note("E-STOP pressed")
        return {"words": self.state_words()}

    async def cmd_reset(self):
        await self._device("fault reset", self.link.dev.reset_fault)
        return {"words": self.state_words()}

    async def cmd_halt(self):
        if self.run is not None:
            self.run.paused = True
        if self.mode_run is not None:
            self.mode_run.end_reason = "completed"   # the therapist's halt is a free run's end
        try:
            await self.stop_motion()
        except GardDeviceError as e:
            raise CommandError(f"halt: {e}") from None
        await self.refresh()
        return {"words": self.state_words()}

    async def cmd_tare(self):
        await self._device("tare", self.link.dev.tare)
        return {}

    async def cmd_move_to(self, x_mm, y_mm, speed_mm_s=50.0):
        try:
            await self.move_to(float(x_mm), float(y_mm), float(speed_mm_s))
        except GardDeviceError as e:
            raise CommandError(f"move: {e}") from None
        finally:
            await self.refresh()
        return {}

    async def cmd_run(self, mode: str, params: Optional[dict] = None):
        return await self.run_mode(mode, params)

    async def run_mode(self, mode: str, params: Optional[dict] = None, exercise: Optional[tuple] = None,
                       limit_s: Optional[float] = None):
        """Run a mode on the map on the device; it is one trial (for the
        chosen patient) until the device leaves RUNNING or ``limit_s``."""
        if mode not in MODE_PARAMS:
            raise CommandError(f"mode {mode!r}: one of {', '.join(MODE_PARAMS)}")
        self._check_free()
        params = params or {}
        if not isinstance(params, dict):
            raise CommandError("params must be an object of parameter names to numbers")
        allowed = set(MODE_PARAMS[mode])
        bad = set(params) - allowed
        if bad:
            raise CommandError(f"{mode} does not use {sorted(bad)}; it uses {sorted(allowed)}")
        await self._stop_mode_run("completed")
        await self.set_params(params)
        lm = self.current
        trial_params = {n: self.status.get("params", {}).get(n) for n in MODE_PARAMS[mode]}
        trial_params.update({k: float(v) for k, v in params.items()})
        trial = await self._begin_trial(mode, mode, self._map_ref(lm), trial_params, exercise)
        try:
            await self._device(f"run {mode}", self.link.dev.run, mode)
        except CommandError:
            if trial is not None:
                self.mode_run = ModeRun(mode, lm, trial)
                self._end_mode_run("error")
            raise
        self.mode_run = ModeRun(mode, lm, trial, exercise, limit_s)
        return {"words": self.state_words(), "trial": None if trial is None else trial.id}

    async def _stop_mode_run(self, end_reason: str) -> None:
        """End the mode run's trial (if one runs) and stop the device."""
        fut = self._end_mode_run(end_reason)
        await self.stop_motion()
        if fut is not None:
            with contextlib.suppress(GardError):   # said on the page by _finish_trial
                await fut

    async def cmd_params(self, params: dict):
        await self.set_params(params)   # acknowledged once the device took every value
        self._schedule_refresh()
        return {"params": {k: float(v) for k, v in params.items()}}

    async def set_params(self, params: dict) -> None:
        """Each value to the device; a refusal names the parameter, the value
        and why (the device's answer, with the clinician limit)."""
        running = self.device_state == "running"
        for name, value in params.items():
            if name not in PARAM_FORM:
                raise CommandError(f"unknown parameter {name!r}")
            label, unit = PARAM_FORM[name]
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise CommandError(f"{label}: {value!r} is not a number") from None
            if not math.isfinite(v):
                raise CommandError(f"{label}: {value!r} is not a finite number")
            if name in CONFIG_ONLY and running and abs(v - self.status["params"].get(name, v)) > 1e-6:
                raise CommandError(f"{label} changes only while no mode runs (it rebuilds the spring field): halt first")
            if name in CONFIG_ONLY and running:
                continue
            try:
                await self.dev_call(self.link.dev.set_params, **{name: v})
            except GardDeviceError as e:
                why = {0x06090031: "too high", 0x06090032: "too low", 0x06090030: "not a valid value",
                       0x08000022: "not allowed in this device state"}.get(e.abort_code, str(e))
                extra = ""
                if "speed" in name:
                    extra = f" (the clinician limit is {self.status['limits']['max_speed_mm_s']} mm/s)"
                raise CommandError(f"{label} {v:g} {unit} refused by the device: {why}{extra}; "
                                   "the value was not changed") from None

    async def cmd_limits(self, limits: dict):
        for name, value in limits.items():
            if name not in LIMIT_FORM:
                raise CommandError(f"unknown limit {name!r}")
            label, unit = LIMIT_FORM[name]
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise CommandError(f"{label}: {value!r} is not a number") from None
            try:
                await self.dev_call(self.link.dev.set_limits, **{name: v})
            except GardDeviceError as e:
                why = {0x06090031: "above the device's own limit", 0x06090032: "below the allowed minimum",
                       0x06090030: "not a valid value",
                       0x08000022: "limits change only while no mode runs (halt first)"}.get(e.abort_code, str(e))
                await self.refresh()
                raise CommandError(f"{label} {v:g} {unit} refused: {why}; the limit was not changed "
                                   f"(device limit {self.status['device_limits'][name]:g} {unit})") from None
        await self.dev_call(self._read_geometry)
        await self.refresh()
        return {"limits": self.status.get("limits")}

    async def cmd_map_load(self, source: str, **spec):
        g = self.grid
        if source == "bundled":
            lm = await asyncio.to_thread(library.bundled, g, spec.get("name"), float(spec.get("width_mm", 2.0)))
        elif source == "equation":
            lm = await asyncio.to_thread(library.equation, g, spec.get("text"), spec.get("kind", "curve"),
                                         spec.get("band_mm", 2.0))
        elif source == "trajectory":
            lm = await asyncio.to_thread(library.trajectory, g, spec.get("points"), spec.get("width_mm", 4.0),
                                         bool(spec.get("closed", False)))
        elif source == "rom":
            if self.rom is None:
                raise CommandError("no ROM kept yet: record one (ROM: Start, Stop, Keep)")
            lm = self.rom
        else:
            raise CommandError(f"map source {source!r}: bundled, equation, trajectory or rom")
        return await self.set_map(lm, upload=True)

    async def load_png(self, data: bytes, res_mm: float, origin_mm, invert: bool) -> dict:
        lm = await asyncio.to_thread(library.png, self.grid, data, res_mm, origin_mm, invert)
        return await self.set_map(lm, upload=True)

    async def cmd_edit(self, tool: str, points=None, width_mm: float = 6.0, rect=None):
        """Live edits from the drawing tools: a stroke painted (``trajectory``,
        ``paint``) or erased (``erase``) as a band, or a rectangle."""
        from .game import Edit, polyline_edits

        if tool in ("trajectory", "paint", "erase"):
            pts = library.points_checked(points, f"{tool} stroke", 1)
            w = library.width_checked(width_mm, f"{tool} width")
            edits = polyline_edits(pts.tolist(), w, permitted=tool != "erase")
        elif tool in ("rect_paint", "rect_erase"):
            try:
                x0, y0, x1, y1 = (float(v) for v in rect)
            except (TypeError, ValueError):
                raise CommandError("rect: [x0, y0, x1, y1] in mm") from None
            if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
                raise CommandError("rect: finite mm")
            edits = [Edit("rect", tool == "rect_paint", (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)))]
        else:
            raise CommandError(f"edit tool {tool!r}: trajectory, paint, erase, rect_paint or rect_erase")
        try:
            r = await self.live_edits(edits)
        except GardError as e:
            raise CommandError(f"edit: {e}") from None
        if tool == "trajectory":
            self.path = LibraryMap("drawn stroke", self.current.mrm, "trajectory", pts, False, w, ref="app:drawn")
        active = self._active_trial()
        if active is not None:
            self.records.event(active, {"kind": "map_edit", "tool": tool, "device_edits": r["edits"],
                                        "generation": r["generation"]})
        self.note(f"live edit: {tool} ({r['edits']} device edit{'s' if r['edits'] > 1 else ''}), "
                  f"map generation {r['generation']}")
        return r

    async def cmd_rom_start(self):
        return await self.rom_start()

    async def cmd_rom_stop(self):
        return await self.rom_stop()

    async def cmd_rom_keep(self):
        return await self.rom_keep()

    async def cmd_rom_discard(self):
        self.rom_preview = None
        await self.refresh()
        return {}

    async def cmd_game_start(self, name: str, level=3, mode=None, seed=0, adapt=False, options=None):
        return await self.start_game(name, level, mode, seed, adapt, options)

    async def cmd_game_stop(self):
        return await self.stop_game()

    async def cmd_game_level(self, level):
        if self.run is None:
            raise CommandError("no game is running")
        self.run.game.set_level(check_level(level))
        self.run.trial.event({"kind": "level_set", "to": self.run.game.level, "by": "therapist"})
        self.note(f"difficulty set to {self.run.game.level}")
        await self.refresh()
        return {"level": self.run.game.level}

    async def cmd_pause(self):
        return await self.pause()

    async def cmd_resume(self):
        return await self.resume()

    # -- records: patients, sessions, plans (the therapist's; docs/app.md "Records") ------------------
    def _check_no_trial(self, what: str) -> None:
        if self._active_trial() is not None or (self.run is not None and self.run.started):
            raise CommandError(f"stop what is running before {what} (a trial is being recorded)")

    async def choose_patient(self, patient_id: Optional[str]) -> dict:
        """The console's patient (None: nobody): its ROM from the store
        becomes the one games place their targets in."""
        self._check_no_trial("changing the patient")
        p = await self.records.choose(patient_id)
        self.rom = None if p is None else await self.records.latest_rom(self.grid)
        self.note(f"patient {p.id}" + (f", ROM {self.rom.ref[4:]}" if self.rom else ", no ROM kept yet")
                  if p else "no patient: nothing is recorded")
        await self.refresh()
        return {"patient": None if p is None else p.id, "rom": None if self.rom is None else self.rom.ref}

    async def cmd_records(self, patient: Optional[str] = None):
        """What the console's Records show: the patients (ids only) and one
        patient's sessions, trials and metrics, plans and maps."""
        r = self.records
        r.require()
        pid = patient or (r.patient.id if r.patient else None)
        return {"where": r.store.where, "status": r.status(), "patients": await r.patients(),
                "patient": None if pid is None else await r.history(pid),
                "sides": list(SIDES), "limbs": list(LIMBS)}

    async def cmd_patient_add(self, side, limb="arm"):
        self._check_no_trial("adding a patient")
        p = await self.records.add_patient(side, limb)
        self.note(f"patient {p['id']} added ({p['side']} {p['limb']})")
        return await self.choose_patient(p["id"])

    async def cmd_patient(self, id: Optional[str]):
        return await self.choose_patient(id or None)

    async def cmd_session_start(self):
        self._check_no_trial("starting a session")
        s = await self.records.start_session()
        self.note(f"session {s.id} started" + (f" (plan {s.prescription_id})" if s.prescription_id else ""))
        await self.refresh()
        return {"session": s.id, "prescription": s.prescription_id}

    async def cmd_session_end(self):
        self._check_no_trial("ending the session")
        s = await self.records.end_session("completed")
        self.note(f"session {s.id} ended")
        await self.refresh()
        return {"session": s.id}

    async def cmd_prescription_add(self, exercises, title: str = ""):
        rx = await self.records.add_prescription(title, exercises)
        self.note(f"plan {rx.id} ({len(rx.exercises)} exercise{'s' if len(rx.exercises) > 1 else ''}) is the "
                  f"patient's active plan")
        return {"prescription": rx.id, "exercises": [plan.describe(e) for e in rx.exercises]}

    async def cmd_exercise_run(self, prescription: str, position):
        """Run one exercise of the patient's plan (plan.py): a game or a mode,
        its parameters, its duration; a trial of a session following the plan."""
        rx, ex = await self.records.exercise(prescription, position)
        try:
            r = plan.run_of(ex)
        except GardInvalidArgument as e:
            raise CommandError(f"exercise {position + 1} of plan {rx.id} cannot run here: {e}") from None
        await self.records.session_for(rx.id)   # before anything moves: refused if the session follows another plan
        where = (rx.id, position)
        self.note(f"plan {rx.id}, exercise {position + 1}: {plan.describe(ex)}")
        if r.game is not None:
            p = r.params
            return await self.start_game(r.game, p.get("level", 3), r.mode, p.get("seed", 0), p.get("adapt", False),
                                         r.options, exercise=where, limit_s=r.duration_s)
        if not self.homed:
            raise CommandError("home the device first")
        self._check_free()
        await self._stop_mode_run("completed")
        if r.map_ref is None:
            lm = library.workspace(self.grid)
        elif r.map_ref.startswith("shape:"):
            lm = await asyncio.to_thread(library.bundled, self.grid, r.map_ref[6:], r.band_mm)
        else:
            lm = await self.records.map_of(self.grid, r.map_ref)
        await self.set_map(lm, upload=True)
        if lm.path_mm is not None:    # on a path, start on it (as a game starts at its start)
            speed = min(80.0, self.status.get("limits", {}).get("max_speed_mm_s", 80.0))
            try:
                await self.move_to(*map(float, lm.path_mm[0]), speed_mm_s=speed)
            except GardDeviceError as e:
                raise CommandError(f"move to the path's start: {e}") from None
        return await self.run_mode(r.mode, r.params, exercise=where, limit_s=r.duration_s)

    async def cmd_patient_erase(self, id: str, confirm=None):
        """Erase a patient (the right of erasure): ``confirm`` repeats the id."""
        counts = await self.records.erase(id, confirm)   # the store refuses while a trial of theirs records
        if self.records.patient is None:
            self.rom = None
        self.note(f"patient {counts['erased']} erased: {counts['sessions']} sessions, {counts['trials']} trials, "
                  f"{counts['telemetry_files']} telemetry files")
        await self.refresh()
        return counts

    def _hand(self):
        if self.link.hand is None:
            raise CommandError("this is a real device: the patient's own hand is on the handle")
        return self.link.hand

    async def cmd_hand(self, x, y):
        try:
            self._hand().move(float(x), float(y))
        except (TypeError, ValueError) as e:
            raise CommandError(f"hand: {e}") from None
        return None

    async def cmd_hand_release(self):
        self._hand().release()
        return None

    async def cmd_hand_spring(self, k_n_per_mm, max_force_n):
        lim = self.status.get("limits", {}).get("max_force_n", 80.0)
        if float(max_force_n) >= lim:
            raise CommandError(f"hand spring cap {max_force_n} N must stay below the clinician force limit "
                               f"{lim} N (above it the device stops with a force fault)")
        self._hand().configure(float(k_n_per_mm), float(max_force_n), self._hand().c)
        await self.refresh()
        return {}


def _copy_map(m):
    return type(m).from_mask(m.to_mask(), m.res_mm, m.origin_mm)


def is_error(e: BaseException) -> bool:
    """Errors a page is told about (anything else is a bug and is raised)."""
    return isinstance(e, (GardError, GardStateError, GardInvalidArgument, ValueError))
