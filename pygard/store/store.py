"""The store: patients, maps, prescriptions, sessions, trials, metrics and
telemetry, on SQLite (default) or PostgreSQL, with its files beside it.

A data folder holds ``gard.sqlite`` (unless a database URL is given) and
``telemetry/``. With a PostgreSQL URL the several devices of a clinic share
one record; each keeps the telemetry of its trials in its data folder (a
folder the clinic shares, to read every device's telemetry everywhere).

Opening recovers from an unclean stop: a trial whose writer died is cut after
its last complete second, ended as ``interrupted`` and gets its metrics; a
trial ended just before its file was moved gets its file; an erasure cut short
finishes deleting its files.
"""
from __future__ import annotations

import datetime as dt
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np
import sqlalchemy as sa

from ..errors import GardError, GardInvalidArgument, GardIOError, GardStateError
from . import engine as E
from . import ids
from . import records as R
from . import schema as S
from . import telemetry as T


def default_data_dir() -> Path:
    """``$GARD_DATA``, else the user's data folder (platformdirs: on Linux
    ``~/.local/share/gard``)."""
    env = os.environ.get("GARD_DATA")
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_data_dir("gard", appauthor=False))


@dataclass
class Recorded:
    """A trial's telemetry read back: the rows and each column by meaning."""

    rows: np.ndarray

    def col(self, name: str) -> np.ndarray:
        return self.rows[:, T.NAMES.index(name)]

    @property
    def t_s(self):
        return self.col("t_s")

    @property
    def pos_mm(self):
        return self.rows[:, 1:3]

    @property
    def vel_mm_s(self):
        return self.rows[:, 3:5]

    @property
    def force_n(self):
        return self.rows[:, 5:7]

    @property
    def target_mm_s(self):
        return self.rows[:, 7:9]

    def __len__(self):
        return len(self.rows)


@dataclass(frozen=True)
class Geometry:
    """What a map reference gives the metrics: the map and the prescribed path."""

    mrm: object = None
    path_mm: Optional[np.ndarray] = None
    path_closed: bool = False


class Store:
    """Open with :meth:`open`; use as a context manager or :meth:`close`."""

    def __init__(self, data_dir: Path, url: sa.URL, eng: sa.Engine):
        self.data_dir = data_dir
        self.url = url
        self.telemetry_dir = data_dir / "telemetry"
        self._eng = eng
        self._live: dict = {}  # trial id -> TrialRecorder of this process

    # -- opening ---------------------------------------------------------------
    @classmethod
    def open(cls, data_dir=None, url: Optional[str] = None, recover: bool = True) -> "Store":
        """The store in ``data_dir`` (default :func:`default_data_dir`), on
        the SQLite file there or on the database ``url``; migrated to this
        pygard's schema and, unless ``recover=False``, recovered."""
        d = Path(data_dir).expanduser() if data_dir is not None else default_data_dir()
        try:
            d.mkdir(parents=True, exist_ok=True, mode=0o700)
            (d / "telemetry").mkdir(exist_ok=True, mode=0o700)
        except OSError as e:
            raise GardIOError(f"{d}: cannot use it as the data folder ({e.strerror})") from None
        u = E.url_for(d, url)
        eng = E.create(u)
        try:
            E.migrate(eng)
        except GardError:
            eng.dispose()
            raise
        store = cls(d, u, eng)
        if recover:
            store.recover()
        return store

    def close(self) -> None:
        for rec in list(self._live.values()):
            rec.abandon()
        if self.url.get_backend_name() == "sqlite":
            # Fold the WAL back into the file: a closed store is one file to copy or back up.
            try:
                with self._eng.connect() as c:
                    c.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
            except sa.exc.DBAPIError:
                pass  # another process holds it open: its close will checkpoint
        self._eng.dispose()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def where(self) -> str:
        return E.where(self.url)

    def _one(self, table, key: str, kind: str):
        with self._eng.connect() as c:
            row = c.execute(sa.select(table).where(table.c.id == key)).mappings().first()
        if row is None:
            raise GardInvalidArgument(f"no {kind} {key} in the store at {self.where}")
        return row

    # -- patients --------------------------------------------------------------
    def add_patient(self, affected_side: str, affected_limb: str = "arm",
                    at: Optional[dt.datetime] = None) -> R.Patient:
        """A new patient under a new random id (no name: see pygard.store.ids)."""
        row = {"created_at": R.utc(at, "created_at"), "affected_side": R.choice(affected_side, R.SIDES, "affected_side"),
               "affected_limb": R.choice(affected_limb, R.LIMBS, "affected_limb")}
        pid = self._insert_new_id(S.patients, "P", row)
        return self.patient(pid)

    def _insert_new_id(self, table, kind: str, row: dict, conn=None) -> str:
        for _ in range(8):  # a collision of random ids is astronomically rare; retry rather than assume
            new = ids.new_id(kind)
            try:
                if conn is not None:
                    with conn.begin_nested():
                        conn.execute(table.insert().values(id=new, **row))
                else:
                    with self._eng.begin() as c:
                        c.execute(table.insert().values(id=new, **row))
                return new
            except sa.exc.IntegrityError:
                continue
        raise GardStateError(f"could not draw an unused {ids.KINDS[kind]} id")

    def patient(self, patient_id: str) -> R.Patient:
        pid = ids.normalize(patient_id, "P")
        r = self._one(S.patients, pid, "patient")
        return R.Patient(r["id"], R.aware(r["created_at"]), r["affected_side"], r["affected_limb"])

    def patients(self) -> list:
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.patients).order_by(S.patients.c.created_at, S.patients.c.id)).mappings()
            return [R.Patient(r["id"], R.aware(r["created_at"]), r["affected_side"], r["affected_limb"]) for r in rows]

    # -- maps ------------------------------------------------------------------
    def add_map(self, patient_id: str, kind: str, points_mm, *, res_mm: float = 0.5, extent_mm=None,
                band_mm: Optional[float] = None, closed: Optional[bool] = None, label: str = "",
                source_trial_id: Optional[str] = None, at: Optional[dt.datetime] = None) -> R.MapRecord:
        """Keep a map of the patient: ``kind="rom"``, the closed path traced
        to record a range of motion (the map is its fan fill, paper §6.3), or
        ``kind="path"``, a prescribed path (a band of ``band_mm`` around the
        polyline). ``extent_mm`` (x0, x1, y0, y1) defaults to the points'
        bounds and 10 mm around."""
        pid = self.patient(patient_id).id
        R.choice(kind, R.MAP_KINDS, "map kind")
        pts = np.asarray(points_mm, dtype=np.float64)
        need = 3 if kind == "rom" else 2
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < need or not np.all(np.isfinite(pts)):
            raise GardInvalidArgument(f"a {kind} map needs (n >= {need}, 2) finite points in mm, got shape {pts.shape}")
        if len(pts) > 100000:
            raise GardInvalidArgument(f"a map of at most 100000 points, got {len(pts)}")
        res = R.number(res_mm, "res_mm", 0.05, 10.0, optional=False)
        if kind == "path":
            band = R.number(band_mm, "band_mm", res, 200.0, optional=False)
            closed = bool(closed)
        else:
            if band_mm is not None:
                raise GardInvalidArgument("a ROM map has no band_mm (its area is the traced path's fan)")
            band, closed = None, True
        if extent_mm is None:
            lo, hi = pts.min(axis=0) - 10.0, pts.max(axis=0) + 10.0
            ext = [float(np.floor(lo[0] / res) * res), float(np.ceil(hi[0] / res) * res),
                   float(np.floor(lo[1] / res) * res), float(np.ceil(hi[1] / res) * res)]
        else:
            ext = [R.number(v, "extent_mm", optional=False) for v in extent_mm]
            if len(ext) != 4 or not (ext[0] < ext[1] and ext[2] < ext[3]):
                raise GardInvalidArgument(f"extent_mm must be (x0, x1, y0, y1) with x0 < x1, y0 < y1; got {extent_mm!r}")
        cells = (ext[1] - ext[0]) / res * (ext[3] - ext[2]) / res
        if cells > 64e6:
            raise GardInvalidArgument(f"the map would have {cells:.3g} cells; at most 64e6 (coarser res_mm?)")
        src = None if source_trial_id is None else self.trial(source_trial_id).id
        row = {"patient_id": pid, "created_at": R.utc(at), "kind": kind, "label": R.label(label),
               "points_mm": pts.tolist(), "res_mm": res, "extent_mm": ext, "band_mm": band, "closed": closed,
               "source_trial_id": src}
        return self.map(self._insert_new_id(S.maps, "M", row))

    @staticmethod
    def _map(r) -> R.MapRecord:
        return R.MapRecord(r["id"], r["patient_id"], R.aware(r["created_at"]), r["kind"], r["label"],
                           tuple(tuple(p) for p in r["points_mm"]), r["res_mm"], tuple(r["extent_mm"]),
                           r["band_mm"], bool(r["closed"]), r["source_trial_id"])

    def map(self, map_id: str) -> R.MapRecord:
        return self._map(self._one(S.maps, ids.normalize(map_id, "M"), "map"))

    def maps(self, patient_id: str) -> list:
        pid = self.patient(patient_id).id
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.maps).where(S.maps.c.patient_id == pid)
                             .order_by(S.maps.c.created_at, S.maps.c.id)).mappings()
            return [self._map(r) for r in rows]

    def geometry(self, map_ref: Optional[str], patient_id: Optional[str] = None) -> Geometry:
        """The map and path a reference stands for (a game's map: nothing
        the store can build)."""
        ref = R.map_ref(map_ref)
        if ref is None or ref.startswith("game:"):
            return Geometry()
        kind, _, name = ref.partition(":")
        if kind == "shape":
            sh = R.shape(name)
            return Geometry(sh.mrm, np.asarray(sh.ideal_pts), name != "hand_line")
        rec = self.map(name)
        if patient_id is not None and rec.patient_id != patient_id:
            raise GardInvalidArgument(f"map {rec.id} belongs to another patient")
        pts = np.asarray(rec.points_mm)
        return Geometry(rec.build(), pts if rec.kind == "path" else None, rec.closed)

    # -- prescriptions ---------------------------------------------------------
    def add_prescription(self, patient_id: str, exercises, title: str = "", active: bool = True,
                         at: Optional[dt.datetime] = None) -> R.Prescription:
        """A plan of exercises (Exercise or dicts of its fields); an active
        plan replaces the patient's earlier active one."""
        pid = self.patient(patient_id).id
        if not isinstance(exercises, (list, tuple)) or not exercises:
            raise GardInvalidArgument("a prescription needs a list of at least one exercise")
        checked = []
        for i, e in enumerate(exercises):
            if isinstance(e, dict):
                try:
                    e = R.Exercise(**e)
                except TypeError as err:
                    raise GardInvalidArgument(f"exercise {i}: {err}") from None
            if not isinstance(e, R.Exercise):
                raise GardInvalidArgument(f"exercise {i} must be an Exercise or a dict, got {type(e).__name__}")
            try:
                checked.append(e.checked())
            except GardInvalidArgument as err:
                raise GardInvalidArgument(f"exercise {i}: {err}") from None
            if checked[-1].map_ref and checked[-1].map_ref.startswith("map:"):
                if self.map(checked[-1].map_ref[4:]).patient_id != pid:
                    raise GardInvalidArgument(f"exercise {i}: map {checked[-1].map_ref} belongs to another patient")
        row = {"patient_id": pid, "created_at": R.utc(at), "title": R.label(title, "title"),
               "active": bool(active)}
        with self._eng.begin() as c:
            if active:
                c.execute(S.prescriptions.update().where(S.prescriptions.c.patient_id == pid).values(active=False))
            rid = self._insert_new_id(S.prescriptions, "R", row, conn=c)
            c.execute(S.exercises.insert(), [
                {"prescription_id": rid, "position": i, "activity": e.activity, "mode": e.mode,
                 "map_ref": e.map_ref, "params": e.params, "duration_s": e.duration_s, "repetitions": e.repetitions}
                for i, e in enumerate(checked)])
        return self.prescription(rid)

    def _prescription(self, c, r) -> R.Prescription:
        ex = c.execute(sa.select(S.exercises).where(S.exercises.c.prescription_id == r["id"])
                       .order_by(S.exercises.c.position)).mappings()
        return R.Prescription(r["id"], r["patient_id"], R.aware(r["created_at"]), r["title"], bool(r["active"]),
                              tuple(R.Exercise(e["mode"], e["activity"], e["map_ref"], dict(e["params"]),
                                               e["duration_s"], e["repetitions"]) for e in ex))

    def prescription(self, prescription_id: str) -> R.Prescription:
        r = self._one(S.prescriptions, ids.normalize(prescription_id, "R"), "prescription")
        with self._eng.connect() as c:
            return self._prescription(c, r)

    def prescriptions(self, patient_id: str) -> list:
        pid = self.patient(patient_id).id
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.prescriptions).where(S.prescriptions.c.patient_id == pid)
                             .order_by(S.prescriptions.c.created_at, S.prescriptions.c.id)).mappings().all()
            return [self._prescription(c, r) for r in rows]

    def active_prescription(self, patient_id: str) -> Optional[R.Prescription]:
        act = [p for p in self.prescriptions(patient_id) if p.active]
        return act[-1] if act else None

    # -- sessions --------------------------------------------------------------
    def start_session(self, patient_id: str, prescription_id: Optional[str] = None, device: str = "",
                      at: Optional[dt.datetime] = None) -> R.Session:
        """A session of the patient on ``device`` (a short label of the
        machine, not of a person), following a prescription of theirs."""
        pid = self.patient(patient_id).id
        rid = None
        if prescription_id is not None:
            rx = self.prescription(prescription_id)
            if rx.patient_id != pid:
                raise GardInvalidArgument(f"prescription {rx.id} belongs to another patient")
            rid = rx.id
        row = {"patient_id": pid, "prescription_id": rid, "started_at": R.utc(at, "started_at"),
               "device": R.label(device, "device"), "ended_at": None, "end_reason": None}
        return self.session(self._insert_new_id(S.sessions, "S", row))

    def end_session(self, session_id: str, at: Optional[dt.datetime] = None,
                    end_reason: str = "completed") -> R.Session:
        s = self.session(session_id)
        if s.ended_at is not None:
            raise GardStateError(f"session {s.id} has already ended")
        live = [t for t in self.trials(s.id) if t.ended_at is None]
        if live:
            raise GardStateError(f"session {s.id} still records trial {live[0].id}; end it first")
        end = R.utc(at, "ended_at")
        if end < s.started_at.replace(tzinfo=None):
            raise GardInvalidArgument("a session cannot end before it started")
        with self._eng.begin() as c:
            c.execute(S.sessions.update().where(S.sessions.c.id == s.id)
                      .values(ended_at=end, end_reason=R.choice(end_reason, R.END_REASONS, "end_reason")))
        return self.session(s.id)

    @staticmethod
    def _session(r) -> R.Session:
        return R.Session(r["id"], r["patient_id"], r["prescription_id"], R.aware(r["started_at"]),
                         R.aware(r["ended_at"]), r["device"], r["end_reason"])

    def session(self, session_id: str) -> R.Session:
        return self._session(self._one(S.sessions, ids.normalize(session_id, "S"), "session"))

    def sessions(self, patient_id: str) -> list:
        pid = self.patient(patient_id).id
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.sessions).where(S.sessions.c.patient_id == pid)
                             .order_by(S.sessions.c.started_at, S.sessions.c.id)).mappings()
            return [self._session(r) for r in rows]

    # -- trials ----------------------------------------------------------------
    def start_trial(self, session_id: str, mode: str, *, activity: Optional[str] = None,
                    map_ref: Optional[str] = None, params: Optional[dict] = None, exercise: Optional[int] = None,
                    target_mm=None, rate_hz: float = T.RATE_HZ, at: Optional[dt.datetime] = None) -> "TrialRecorder":
        """Begin a trial of an open session; append its telemetry to the
        recorder this returns, then end it (see TrialRecorder)."""
        s = self.session(session_id)
        if s.ended_at is not None:
            raise GardStateError(f"session {s.id} has ended; start a new session")
        m = R.mode(mode)
        ref = R.map_ref(map_ref)
        if ref and ref.startswith("map:") and self.map(ref[4:]).patient_id != s.patient_id:
            raise GardInvalidArgument(f"map {ref[4:]} belongs to another patient")
        if exercise is not None:
            if s.prescription_id is None:
                raise GardInvalidArgument("exercise given, but the session follows no prescription")
            n = len(self.prescription(s.prescription_id).exercises)
            if isinstance(exercise, bool) or not isinstance(exercise, int) or not 0 <= exercise < n:
                raise GardInvalidArgument(f"exercise must be a position 0..{n - 1} in the prescription, got {exercise!r}")
        tx = ty = None
        if target_mm is not None:
            if len(tuple(target_mm)) != 2:
                raise GardInvalidArgument(f"target_mm must be (x, y) in mm, got {target_mm!r}")
            tx, ty = (R.number(v, "target_mm", optional=False) for v in target_mm)
        row = {"session_id": s.id, "exercise": exercise, "started_at": R.utc(at, "started_at"), "ended_at": None,
               "activity": R.token(activity if activity is not None else m, "activity"), "mode": m, "map_ref": ref,
               "params": R.params(params), "target_x_mm": tx, "target_y_mm": ty,
               "rate_hz": R.number(rate_hz, "rate_hz", 1.0, 10000.0, optional=False)}
        tid = self._insert_new_id(S.trials, "T", row)
        try:
            writer = T.TelemetryWriter(self.telemetry_dir, tid, rate_hz=row["rate_hz"])
        except BaseException:
            with self._eng.begin() as c:
                c.execute(S.trials.delete().where(S.trials.c.id == tid))
            raise
        rec = TrialRecorder(self, self.trial(tid), writer)
        self._live[tid] = rec
        return rec

    @staticmethod
    def _trial(r) -> R.Trial:
        tgt = None if r["target_x_mm"] is None else (r["target_x_mm"], r["target_y_mm"])
        return R.Trial(r["id"], r["session_id"], r["exercise"], R.aware(r["started_at"]), R.aware(r["ended_at"]),
                       r["activity"], r["mode"], r["map_ref"], dict(r["params"]), tgt, r["score"],
                       None if r["success"] is None else bool(r["success"]), r["assistance_level"], r["end_reason"],
                       r["rate_hz"], r["telemetry_sha256"], r["telemetry_rows"], r["telemetry_bytes"],
                       None if r["metrics_params"] is None else dict(r["metrics_params"]))

    def trial(self, trial_id: str) -> R.Trial:
        return self._trial(self._one(S.trials, ids.normalize(trial_id, "T"), "trial"))

    def trials(self, session_id: str) -> list:
        sid = ids.normalize(session_id, "S")
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.trials).where(S.trials.c.session_id == sid)
                             .order_by(S.trials.c.started_at, S.trials.c.id)).mappings()
            return [self._trial(r) for r in rows]

    def telemetry_path(self, trial: R.Trial) -> Path:
        if trial.telemetry_sha256 is None:
            return self.telemetry_dir / T.partial_name(trial.id)
        return self.telemetry_dir / T.final_name(trial.telemetry_sha256)

    def telemetry(self, trial_id: str) -> Recorded:
        """A finished trial's telemetry, checked against its hash; a missing
        or damaged file raises GardIOError naming the trial (its record and
        metrics stay readable)."""
        t = self.trial(trial_id)
        if t.telemetry_sha256 is None:
            raise GardStateError(f"trial {t.id} is still recording (or was interrupted and not yet recovered)")
        try:
            return Recorded(T.read(self.telemetry_path(t), t.telemetry_sha256))
        except GardIOError as e:
            raise GardIOError(f"trial {t.id}: {e}; its record and metrics are kept") from None

    def events(self, trial_id: str) -> list:
        """The trial's events (pygard.store.records.Event) in the order they happened."""
        tid = ids.normalize(trial_id, "T")
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.trial_events).where(S.trial_events.c.trial_id == tid)
                             .order_by(S.trial_events.c.seq)).mappings()
            return [R.Event(r["seq"], r["t_s"], r["kind"], dict(r["data"])) for r in rows]

    def metrics(self, trial_id: str) -> dict:
        """The stored metrics of a trial, in pygard.metrics.METRIC_INFO's order."""
        from ..metrics import METRIC_INFO, Metric

        tid = ids.normalize(trial_id, "T")
        with self._eng.connect() as c:
            rows = {r["name"]: r for r in c.execute(sa.select(S.trial_metrics)
                                                   .where(S.trial_metrics.c.trial_id == tid)).mappings()}
        return {n: Metric(float("nan") if rows[n]["value"] is None else rows[n]["value"], rows[n]["reason"])
                for n in METRIC_INFO if n in rows}

    def compute_metrics(self, trial_id: str, *, rows: Optional[np.ndarray] = None, path_mm=None,
                        path_closed: Optional[bool] = None, mrm=None, **kw):
        """Compute (pygard.metrics.clinical) and store a finished trial's
        metrics; returns the TrialKinematics. The map and path come from the
        trial's map reference unless given (a game's own map); ``kw`` go to
        ``clinical`` (threshold_mm_s, cutoff_hz, go_s, ...)."""
        from .. import metrics as M

        t = self.trial(trial_id)
        if rows is None:
            rows = self.telemetry(t.id).rows
        rec = Recorded(rows)
        try:
            geo = self.geometry(t.map_ref)
        except GardError as e:  # e.g. a stored map erased meanwhile: the rest still computes
            geo, note = Geometry(), str(e)
        else:
            note = None
        path = geo.path_mm if path_mm is None else path_mm
        closed = geo.path_closed if path_closed is None else path_closed
        kin = M.clinical(rec.t_s, rec.pos_mm, rec.force_n if np.any(np.isfinite(rec.force_n)) else None,
                         target_mm=t.target_mm, path_mm=path, path_closed=closed,
                         mrm=geo.mrm if mrm is None else mrm, **kw)
        if note:
            for k in ("tracking_error_mm", "paper_mae_mm"):
                if not kin.values[k].ok:
                    kin.values[k] = M.Metric(float("nan"), note[:200])
        with self._eng.begin() as c:
            c.execute(S.trial_metrics.delete().where(S.trial_metrics.c.trial_id == t.id))
            c.execute(S.trial_metrics.insert(), [
                {"trial_id": t.id, "name": n, "value": (m.value if m.ok and np.isfinite(m.value) else None),
                 "reason": None if m.ok and np.isfinite(m.value) else (m.reason or "not finite")[:200]}
                for n, m in kin.values.items()])
            c.execute(S.trials.update().where(S.trials.c.id == t.id).values(metrics_params=kin.params))
        return kin

    def _finish_trial(self, trial: R.Trial, done: T.Finished, partial: Path, values: dict) -> None:
        # The database learns the hash first, then the file moves to it: a
        # crash in between leaves a partial file whose hash the database
        # knows, which recover() moves.
        with self._eng.begin() as c:
            n = c.execute(S.trials.update().where(S.trials.c.id == trial.id).values(
                telemetry_sha256=done.sha256, telemetry_rows=done.rows, telemetry_bytes=done.bytes, **values)).rowcount
        self._live.pop(trial.id, None)
        if n == 0:  # the patient was erased while this trial recorded: so is its telemetry
            partial.unlink(missing_ok=True)
            raise GardStateError(f"trial {trial.id} was erased while recording; its telemetry is deleted")
        T.publish(self.telemetry_dir, partial, done.sha256)

    # -- after an unclean stop ---------------------------------------------------
    def recover(self) -> list:
        """Finish what an unclean stop left (module docstring); the ids of
        the trials recovered."""
        self._finish_erasures()
        done = []
        with self._eng.connect() as c:
            rows = c.execute(sa.select(S.trials).where(S.trials.c.telemetry_sha256.is_(None))).mappings().all()
            moved = c.execute(sa.select(S.trials).where(S.trials.c.telemetry_sha256.is_not(None))).mappings().all()
        for r in moved:  # ended, but the file had not moved yet
            t = self._trial(r)
            part = self.telemetry_dir / T.partial_name(t.id)
            if part.exists() and not self.telemetry_path(t).exists() and T.sha256_of(part) == t.telemetry_sha256:
                T.publish(self.telemetry_dir, part, t.telemetry_sha256)
        for r in rows:
            t = self._trial(r)
            part = self.telemetry_dir / T.partial_name(t.id)
            if t.id in self._live or not part.exists():
                continue  # recording here, or on another device of a shared store
            f = T.try_lock(part)
            if f is None:
                continue  # a live writer in another process
            try:
                n, size = T.salvage(f)
                sha = T.sha256_of(part)
                end = dt.datetime.fromtimestamp(part.stat().st_mtime, dt.timezone.utc).replace(tzinfo=None)
                end = max(end, t.started_at.replace(tzinfo=None))
                values = {"ended_at": end, "end_reason": "interrupted"}
                self._finish_trial(t, T.Finished(sha, n, size), part, values)
            finally:
                f.close()
            with self._eng.begin() as c:  # the app that ran it died with it
                c.execute(S.sessions.update().where(S.sessions.c.id == t.session_id, S.sessions.c.ended_at.is_(None))
                          .values(ended_at=end, end_reason="interrupted"))
            self.compute_metrics(t.id)
            done.append(t.id)
        return done

    def _finish_erasures(self) -> None:
        with self._eng.connect() as c:
            files = [r[0] for r in c.execute(sa.select(S.pending_deletions.c.file))]
        for name in files:
            sha = Path(name).name[:-len(T.SUFFIX)] if not name.startswith(T.PARTIAL) else None
            with self._eng.connect() as c:
                used = sha is not None and c.execute(
                    sa.select(sa.func.count()).select_from(S.trials).where(S.trials.c.telemetry_sha256 == sha)
                ).scalar_one() > 0
            if not used:
                try:
                    (self.telemetry_dir / name).unlink()
                except FileNotFoundError:
                    pass
            with self._eng.begin() as c:
                c.execute(S.pending_deletions.delete().where(S.pending_deletions.c.file == name))

    def check(self) -> list:
        """Problems found, one line each (empty: all is well): the database's
        integrity (SQLite), every finished trial's file and hash, trials
        still open, files no trial refers to."""
        problems = []
        with self._eng.connect() as c:
            if c.dialect.name == "sqlite":
                problems += [f"database: {r[0]}" for r in c.exec_driver_sql("PRAGMA integrity_check") if r[0] != "ok"]
            rows = c.execute(sa.select(S.trials)).mappings().all()
        known = set()
        for r in rows:
            t = self._trial(r)
            if t.telemetry_sha256 is None:
                known.add(T.partial_name(t.id))
                if t.id not in self._live:
                    problems.append(f"trial {t.id}: open (recording on another device, or its writer died "
                                    "and its file is not in this data folder)")
                continue
            known.add(T.final_name(t.telemetry_sha256))
            try:
                T.read(self.telemetry_path(t), t.telemetry_sha256)
            except GardIOError as e:
                problems.append(f"trial {t.id}: {e}")
        for p in sorted(self.telemetry_dir.rglob("*" + T.SUFFIX)):
            rel = p.relative_to(self.telemetry_dir).as_posix()
            if rel not in known:
                problems.append(f"telemetry file {rel}: no trial refers to it")
        return problems


class TrialRecorder:
    """A trial being recorded: :meth:`append` telemetry as it arrives, then
    :meth:`end` it. As a context manager it ends the trial on leaving (as
    ``error`` if an exception escaped)."""

    def __init__(self, store: Store, trial: R.Trial, writer: T.TelemetryWriter):
        self.store = store
        self.trial = trial
        self._w = writer
        self._events = 0

    @property
    def id(self) -> str:
        return self.trial.id

    @property
    def rows(self) -> int:
        return self._w.rows

    def append(self, data) -> int:
        """Telemetry rows (pygard.store.telemetry.as_rows); the rows so far."""
        return self._w.append(data)

    def flush(self) -> None:
        self._w.flush()

    def event(self, kind: str, data: Optional[dict] = None, t_s: Optional[float] = None) -> R.Event:
        """Record what just happened (a game's outcome, a difficulty change,
        the device stopping): written at once, so a crash keeps it. ``kind``
        a token, ``data`` names to numbers, booleans, short text or lists of
        them, ``t_s`` on the telemetry's clock."""
        ev = R.Event(self._events, R.number(t_s, "event t_s"), R.token(kind, "event kind"),
                     R.params(data, "event data"))
        if self._w._f is None:
            raise GardStateError(f"trial {self.trial.id} has ended; no more events")
        try:
            with self.store._eng.begin() as c:
                c.execute(S.trial_events.insert().values(trial_id=self.trial.id, seq=ev.seq, t_s=ev.t_s,
                                                         kind=ev.kind, data=ev.data))
        except sa.exc.IntegrityError:  # the patient was erased meanwhile (the foreign key is gone)
            raise GardStateError(f"trial {self.trial.id} is no longer in the store (its patient was erased?)") \
                from None
        self._events += 1
        return ev

    def end(self, *, score: Optional[float] = None, success: Optional[bool] = None,
            assistance_level: Optional[float] = None, end_reason: str = "completed", path_mm=None,
            path_closed: Optional[bool] = None, mrm=None, at: Optional[dt.datetime] = None) -> R.Trial:
        """End the trial: its outcome (score, success, assistance level 0..1),
        then the telemetry file is closed and hashed and the metrics computed
        (``path_mm``/``mrm``: a game's own path or map)."""
        values = {"score": R.number(score, "score"),
                  "assistance_level": R.number(assistance_level, "assistance_level", 0.0, 1.0),
                  "end_reason": R.choice(end_reason, R.END_REASONS, "end_reason"),
                  "ended_at": R.utc(at, "ended_at")}
        if success is not None and not isinstance(success, (bool, np.bool_)):
            raise GardInvalidArgument(f"success must be true, false or None, got {success!r}")
        values["success"] = None if success is None else bool(success)
        if values["ended_at"] < self.trial.started_at.replace(tzinfo=None):
            raise GardInvalidArgument("a trial cannot end before it started")
        try:
            done = self._w.finish()
        except FileNotFoundError:  # the erasure of its patient removed the file meanwhile
            self.store._live.pop(self.trial.id, None)
            raise GardStateError(f"trial {self.trial.id} was erased while recording; its telemetry is deleted") \
                from None
        self.store._finish_trial(self.trial, done, self._w.path, values)
        self.store.compute_metrics(self.trial.id, path_mm=path_mm, path_closed=path_closed, mrm=mrm)
        self.trial = self.store.trial(self.trial.id)
        return self.trial

    def abandon(self) -> None:
        """Stop writing without ending (the trial is recovered as
        ``interrupted`` the next time a store opens)."""
        self._w.abandon()
        self.store._live.pop(self.trial.id, None)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self._w._f is not None:
            self.end(end_reason="error" if exc_type else "completed")
