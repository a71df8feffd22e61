"""What the app keeps, through the store (pygard.store, docs/store.md), its
one recorder: patients under pseudonymous ids, sessions, prescriptions,
every game and exercise as a trial with its telemetry at the device's 100 Hz
and its events, the patient's ROM maps, and the reports, export and erasure
the therapist console offers.

If the store cannot be opened (a damaged database, a server that is down),
the app still drives the device, records nothing and says so on the page
(:attr:`Records.problem`); every record-keeping command then refuses with
that reason.

Threads: the store's calls block (SQL, fsync, matplotlib), so none runs on
the server's event loop. Record-keeping runs in order on one store thread;
a trial's telemetry and events on a recording thread of their own, so that
the second-by-second writes "nothing lost" rests on never wait behind a
report or an export, which run on a third.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import datetime as dt
import functools
import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..core import MODES
from ..device import STATES
from ..errors import GardError, GardInvalidArgument, GardStateError
from ..metrics import METRIC_INFO
from .library import Grid, LibraryMap, stored
from .telemetry import Sample

# The metrics the console's trial tables show (the reports show them all),
# each with the table's short heading (the metric's full label is its
# tooltip): a session's table of 17 columns must fit a 1024 px window.
SHOWN_METRICS = {"movement_time_s": "movement time", "peak_speed_mm_s": "peak speed",
                 "path_length_ratio": "path ratio", "sparc": "SPARC", "ldlj": "LDLJ",
                 "tracking_error_mm": "tracking error", "mean_force_n": "mean force"}
assert set(SHOWN_METRICS) <= set(METRIC_INFO)


def row_of(s: Sample) -> tuple:
    """One telemetry set as a row of the store's columns
    (pygard.store.telemetry.COLUMNS): device time, position, velocity,
    force, desired velocity, state and mode as numbers, the status flags
    (0x2503), as pygard.device.Telemetry records them."""
    return (s.t_s, *s.pos_mm, *s.vel_mm_s, *s.force_n, *s.target_mm_s,
            STATES.index(s.state) if s.state in STATES else -1, MODES.get(s.mode, -1), s.flags)


def plain(value):
    """A game's event as JSON values only (numpy numbers, tuples)."""
    return json.loads(json.dumps(value, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def _iso(t: Optional[dt.datetime]) -> Optional[str]:
    return None if t is None else t.isoformat(timespec="seconds")


@dataclass
class TrialRun:
    """A trial being recorded: rows and events go to the recording thread
    in the order they came."""

    rec: object                        # pygard.store.TrialRecorder
    id: str
    session_id: str
    rows: int = 0
    last_t_s: Optional[float] = None
    outcomes: list = field(default_factory=list)
    problem: Optional[str] = None      # the first write that failed (said on the page)


class Records:
    """The store as the app uses it (module docstring)."""

    def __init__(self, store, problem: Optional[str], device_label: str = "emulator"):
        self.store = store
        self.problem = problem
        self.device_label = device_label
        self.patient = None                 # pygard.store.Patient chosen in the console
        self.session = None                 # its open session (pygard.store.Session)
        self.on_problem: Callable[[str], None] = lambda text: None   # set by the service (thread-safe)
        self.on_change: Callable[[], None] = lambda: None
        self._db = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="gard-store")
        self._rec = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="gard-recording")
        self._rep = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="gard-reports")

    @classmethod
    def open(cls, data_dir=None, url: Optional[str] = None, device_label: str = "emulator") -> "Records":
        """The store in ``data_dir`` (or on ``url``). A bad argument (a URL
        that is not one) raises; a store that cannot be opened is kept as
        the :attr:`problem`, and the app runs without recording."""
        from ..store import Store

        try:
            store = Store.open(data_dir, url)
        except GardInvalidArgument:
            raise
        except GardError as e:
            return cls(None, str(e), device_label)
        return cls(store, None, device_label)

    @property
    def available(self) -> bool:
        return self.store is not None

    @property
    def recording(self) -> bool:
        """A trial started now is kept: a store and a patient."""
        return self.store is not None and self.patient is not None

    def require(self) -> None:
        if self.store is None:
            raise GardStateError(f"the store could not be opened, nothing is recorded: {self.problem}")

    def require_patient(self):
        self.require()
        if self.patient is None:
            raise GardStateError("choose a patient first (Records: the patient list, or Add patient)")
        return self.patient

    async def _call(self, pool, fn, *a, **kw):
        return await asyncio.get_running_loop().run_in_executor(pool, functools.partial(fn, *a, **kw))

    async def db(self, fn, *a, **kw):
        """``fn`` on the store thread (after every earlier store call)."""
        self.require()
        return await self._call(self._db, fn, *a, **kw)

    def status(self) -> dict:
        """For every page: whether trials are kept, for whom (ids only)."""
        return {"available": self.available, "problem": self.problem,
                "patient": None if self.patient is None else self.patient.id,
                "session": None if self.session is None else self.session.id}

    def close(self) -> None:
        for pool in (self._rec, self._db, self._rep):
            pool.shutdown(wait=True)
        if self.store is not None:
            self.store.close()

    # -- patients -------------------------------------------------------------------
    def _patients(self) -> list:
        out = []
        for p in self.store.patients():
            ss = self.store.sessions(p.id)
            out.append({"id": p.id, "added": _iso(p.created_at), "side": p.affected_side, "limb": p.affected_limb,
                        "sessions": len(ss), "last_session": _iso(ss[-1].started_at) if ss else None})
        return out

    async def patients(self) -> list:
        return await self.db(self._patients)

    async def add_patient(self, side, limb) -> dict:
        p = await self.db(self.store.add_patient, side, limb)
        self.on_change()
        return {"id": p.id, "side": p.affected_side, "limb": p.affected_limb}

    async def choose(self, patient_id: Optional[str]):
        """Make ``patient_id`` the console's patient (None: nobody); the
        previous patient's open session ends."""
        self.require()
        p = None if patient_id is None else await self.db(self.store.patient, patient_id)
        if self.session is not None and (p is None or p.id != self.patient.id):
            await self.end_session("completed")
        self.patient = p
        self.on_change()
        return p

    # -- sessions -------------------------------------------------------------------
    async def start_session(self):
        p = self.require_patient()
        if self.session is not None:
            raise GardStateError(f"session {self.session.id} is open: end it first")
        rx = await self.db(self.store.active_prescription, p.id)
        self.session = await self.db(self.store.start_session, p.id, None if rx is None else rx.id,
                                     device=self.device_label)
        self.on_change()
        return self.session

    async def end_session(self, reason: str = "completed"):
        if self.session is None:
            raise GardStateError("no session is open")
        s, self.session = self.session, None
        try:
            return await self.db(self.store.end_session, s.id, end_reason=reason)
        finally:
            self.on_change()

    async def session_for(self, prescription_id: Optional[str]):
        """The open session, or a new one following the patient's active
        plan; one following ``prescription_id`` when an exercise of it runs."""
        if self.session is None:
            await self.start_session()
        if prescription_id is not None and self.session.prescription_id != prescription_id:
            raise GardStateError(f"session {self.session.id} follows "
                                 f"{'plan ' + self.session.prescription_id if self.session.prescription_id else 'no plan'}"
                                 f": end the session and start a new one to follow plan {prescription_id}")
        return self.session

    # -- trials ---------------------------------------------------------------------
    async def begin_trial(self, mode: str, activity: str, map_ref: Optional[str], params: dict,
                          exercise: Optional[tuple] = None) -> TrialRun:
        """A trial of the open session (opened if none is): ``exercise`` is
        (prescription id, position) when it runs a plan's exercise."""
        self.require_patient()
        s = await self.session_for(exercise[0] if exercise else None)
        rec = await self._call(self._rec, self.store.start_trial, s.id, mode, activity=activity, map_ref=map_ref,
                               params=plain(params), exercise=exercise[1] if exercise else None)
        return TrialRun(rec, rec.id, s.id)

    def sample(self, run: TrialRun, s: Sample) -> None:
        """Queue one telemetry set (never blocks the caller)."""
        run.rows += 1
        run.last_t_s = s.t_s
        self._rec.submit(self._write, run, run.rec.append, [row_of(s)])

    def event(self, run: TrialRun, e: dict) -> None:
        """Queue an event: ``e`` a game's event dict (its ``kind`` and fields;
        the game's own time ``t_s`` is kept as ``game_t_s``), stamped with the
        telemetry time of the last set."""
        e = plain(e)
        kind = e.pop("kind", "event")
        if "t_s" in e:
            e["game_t_s"] = e.pop("t_s")
        if kind == "outcome":
            run.outcomes.append(bool(e.get("success")))
        self._rec.submit(self._write, run, run.rec.event, kind, e, run.last_t_s)

    def _write(self, run: TrialRun, fn, *a) -> None:
        try:
            fn(*a)
        except (GardError, OSError) as e:
            if run.problem is None:   # said once; the trial keeps what was written
                run.problem = str(e)
                self.on_problem(f"trial {run.id}: recording failed: {e}")

    def end_trial(self, run: TrialRun, *, score=None, success=None, assistance_level=None,
                  end_reason: str = "completed", path_mm=None, path_closed=None, mrm=None) -> asyncio.Future:
        """End the trial after everything queued for it (queued now, so a
        trial begun next is ended after this one): its outcome, then the store
        hashes its telemetry and computes its metrics. ``mrm`` a map or a
        function making it (built on the recording thread). An awaitable of
        the stored pygard.store.Trial."""
        def end():
            return run.rec.end(score=None if score is None else float(score), success=success,
                               assistance_level=assistance_level, end_reason=end_reason, path_mm=path_mm,
                               path_closed=path_closed, mrm=mrm() if callable(mrm) else mrm)
        fut = asyncio.wrap_future(self._rec.submit(end))
        fut.add_done_callback(lambda f: self.on_change())
        return fut

    # -- what the console shows ---------------------------------------------------------
    def _trial_dict(self, t) -> dict:
        m = self.store.metrics(t.id)
        ev = self.store.events(t.id)
        outs = [e.data.get("success") for e in ev if e.kind == "outcome"]
        return {"id": t.id, "activity": t.activity, "mode": t.mode, "map_ref": t.map_ref, "exercise": t.exercise,
                "started": _iso(t.started_at), "duration_s": t.duration_s, "score": t.score, "success": t.success,
                "assistance_level": t.assistance_level, "end_reason": t.end_reason, "rows": t.telemetry_rows,
                "attempts": [sum(bool(o) for o in outs), len(outs)], "events": len(ev),
                "metrics": {n: {"value": v.value if v.ok and math.isfinite(v.value) else None, "reason": v.reason}
                            for n, v in m.items()}}

    def _history(self, patient_id: str) -> dict:
        from . import plan

        st = self.store
        p = st.patient(patient_id)
        sessions = []
        for s in st.sessions(p.id):
            sessions.append({"id": s.id, "started": _iso(s.started_at), "ended": _iso(s.ended_at),
                             "device": s.device, "prescription": s.prescription_id, "end_reason": s.end_reason,
                             "trials": [self._trial_dict(t) for t in st.trials(s.id)]})
        rxs = []
        for rx in st.prescriptions(p.id):
            rxs.append({"id": rx.id, "title": rx.title, "active": rx.active, "created": _iso(rx.created_at),
                        "exercises": [{"position": i, "text": plan.describe(e), "activity": e.activity,
                                       "mode": e.mode, "map_ref": e.map_ref, "params": e.params,
                                       "duration_s": e.duration_s, "repetitions": e.repetitions}
                                      for i, e in enumerate(rx.exercises)]})
        maps = [{"id": m.id, "kind": m.kind, "label": m.label, "created": _iso(m.created_at),
                 "source_trial": m.source_trial_id} for m in st.maps(p.id)]
        return {"patient": {"id": p.id, "added": _iso(p.created_at), "side": p.affected_side,
                            "limb": p.affected_limb},
                "sessions": sessions, "prescriptions": rxs, "maps": maps,
                "open_session": None if self.session is None or self.session.patient_id != p.id else self.session.id,
                "shown_metrics": [{"name": n, "label": METRIC_INFO[n].label, "short": short,
                                   "unit": METRIC_INFO[n].unit} for n, short in SHOWN_METRICS.items()]}

    async def history(self, patient_id: Optional[str] = None) -> dict:
        """The patient's sessions with their trials and metrics, plans and maps."""
        pid = patient_id if patient_id is not None else self.require_patient().id
        return await self.db(self._history, pid)

    # -- prescriptions ------------------------------------------------------------------
    async def add_prescription(self, title: str, exercises: list):
        from . import plan

        p = self.require_patient()
        if not isinstance(exercises, list) or not exercises:
            raise GardInvalidArgument("a prescription needs at least one exercise")
        checked = []
        for i, e in enumerate(exercises, 1):
            try:
                checked.append(plan.check(e))
            except GardInvalidArgument as err:
                raise GardInvalidArgument(f"exercise {i}: {err}") from None
        rx = await self.db(self.store.add_prescription, p.id, checked, title=title or "")
        self.on_change()
        return rx

    async def exercise(self, prescription_id: str, position):
        """(prescription, exercise) of the chosen patient's plan."""
        p = self.require_patient()
        rx = await self.db(self.store.prescription, prescription_id)
        if rx.patient_id != p.id:
            raise GardInvalidArgument(f"prescription {rx.id} belongs to another patient")
        if isinstance(position, bool) or not isinstance(position, int) or not 0 <= position < len(rx.exercises):
            raise GardInvalidArgument(f"exercise {position!r}: the plan has exercises 0..{len(rx.exercises) - 1}")
        return rx, rx.exercises[position]

    # -- maps -----------------------------------------------------------------------------
    async def keep_rom(self, grid: Grid, points, source_trial_id: Optional[str] = None) -> LibraryMap:
        """Keep a recorded path as the patient's ROM map (on the device's
        grid, so that the map rebuilt from the store is the device's)."""
        p = self.require_patient()
        rec = await self.db(self.store.add_map, p.id, "rom", np.asarray(points, dtype=np.float64),
                            res_mm=grid.res_mm, extent_mm=list(grid.extent), label="recorded in the console",
                            source_trial_id=source_trial_id)
        lm = await asyncio.to_thread(stored, grid, rec)
        self.on_change()
        return lm

    async def latest_rom(self, grid: Grid) -> Optional[LibraryMap]:
        p = self.require_patient()
        roms = [m for m in await self.db(self.store.maps, p.id) if m.kind == "rom"]
        return None if not roms else await asyncio.to_thread(stored, grid, roms[-1])

    async def map_of(self, grid: Grid, ref: str) -> LibraryMap:
        """One of the chosen patient's maps (``map:M-...``) on the device's grid."""
        p = self.require_patient()
        rec = await self.db(self.store.map, ref.partition(":")[2])
        if rec.patient_id != p.id:
            raise GardInvalidArgument(f"map {rec.id} belongs to another patient")
        return await asyncio.to_thread(stored, grid, rec)

    # -- reports, export, erasure -----------------------------------------------------------
    async def report(self, kind: str, key: str, fmt: str) -> bytes:
        """A session (``key`` S-...) or progress (``key`` P-...) report as
        ``html`` or ``pdf`` bytes (pygard.progress)."""
        from .. import progress

        self.require()
        if fmt not in ("html", "pdf"):
            raise GardInvalidArgument(f"a report is html or pdf, not {fmt!r}")

        def build() -> bytes:
            rep = (progress.session_report if kind == "session" else progress.progress_report)(self.store, key)
            if fmt == "html":
                return rep.html().encode("utf-8")
            with tempfile.TemporaryDirectory(prefix="gard-report-") as d:
                path = Path(d) / "report.pdf"
                rep.pdf(path)
                return path.read_bytes()
        return await self._call(self._rep, build)

    async def export(self, patient_id: str) -> tuple:
        """(ZIP bytes, problems): everything held about the patient (pygard.store.export)."""
        from ..store.export import export_patient

        self.require()

        def build():
            pid = self.store.patient(patient_id).id
            with tempfile.TemporaryDirectory(prefix="gard-export-") as d:
                path = Path(d) / f"{pid}.zip"
                problems = export_patient(self.store, pid, path)
                return pid, path.read_bytes(), problems
        return await self._call(self._rep, build)

    async def erase(self, patient_id: str, confirm) -> dict:
        """Erase a patient: ``confirm`` must repeat the id (the console's
        confirmation step, checked here whatever the page sends)."""
        from ..store import ids
        from ..store.export import delete_patient

        self.require()
        pid = ids.normalize(patient_id, "P")
        if not isinstance(confirm, str) or not ids.looks_like(confirm, "P") or ids.normalize(confirm, "P") != pid:
            raise GardInvalidArgument(f"erasing {pid} cannot be undone: confirm it by typing the patient's id")
        counts = await self.db(delete_patient, self.store, pid)   # refused while a trial of theirs records
        if self.patient is not None and self.patient.id == pid:
            self.patient = self.session = None                  # their open session went with them
        self.on_change()
        return {"erased": pid, **counts}
