"""The rights of access and erasure: everything held about one patient as a
ZIP of CSV and JSON files, and deleting a patient with every file of theirs.

The ZIP (``README.txt`` inside says the same): ``patient.json``,
``prescriptions.json``, ``maps.json``, ``sessions.csv``, ``trials.csv``,
``metrics.csv`` (one row per trial and metric, with unit and the reason of a
missing value), ``events.csv`` (each trial's events in order), ``telemetry/<trial id>.csv`` (the raw 100 Hz telemetry, the
columns of pygard.store.telemetry.COLUMNS) and ``manifest.json`` (each file's
SHA-256, and any problem met, e.g. a telemetry file that was missing).
"""
from __future__ import annotations

import csv
import datetime as dt
import hashlib
import io
import json
import os
import zipfile
from pathlib import Path

import sqlalchemy as sa

from ..errors import GardIOError, GardStateError
from . import engine as E
from . import schema as S
from . import telemetry as T

EXPORT_FORMAT = "gard-patient-export"


def _iso(t):
    return None if t is None else t.isoformat()


def _csv(header, rows) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in r])
    return buf.getvalue().encode("utf-8")


def _readme(patient_id: str) -> str:
    from ..metrics import CLINICAL_METRICS

    cols = "\n".join(f"  {n:16s} {u}" for n, u in T.COLUMNS)
    mets = "\n".join(f"  {m.name:30s} {m.unit:5s} {m.label}" for m in CLINICAL_METRICS)
    return f"""Everything the GARD store holds about patient {patient_id} (a pseudonym: the store
keeps no name; the clinic's key file, if any, says who it is).

patient.json        the patient record
prescriptions.json  plans: exercises (activity, mode, map, parameters, duration or repetitions)
maps.json           ROM recordings (closed paths) and prescribed paths, in mm
sessions.csv        sessions (times in UTC)
trials.csv          trials: times, activity, mode, map, parameters (JSON), target, score,
                    success, assistance level (0..1), end reason, telemetry file and SHA-256
metrics.csv         clinical kinematic metrics per trial; an empty value has a reason
events.csv          what happened during each trial, in order: kind, time on the telemetry's
                    clock (s), fields as JSON (a game's outcomes, difficulty changes, stops)
telemetry/*.csv     each trial's raw telemetry at the device's rate, columns:
{cols}
manifest.json       SHA-256 of every file here, and any problem met while exporting

Metrics (docs/metrics.md of the GARD project):
{mets}
"""


def export_patient(store, patient_id: str, out_path) -> list:
    """Write the patient's ZIP to ``out_path`` (atomically); the problems
    met (a missing or damaged telemetry file is listed, not fatal)."""
    from ..metrics import METRIC_INFO

    p = store.patient(patient_id)
    out = Path(out_path)
    problems, files = [], {}
    sessions = store.sessions(p.id)
    trials = [t for s in sessions for t in store.trials(s.id)]

    def put(z, name, data: bytes):
        z.writestr(name, data)
        files[name] = hashlib.sha256(data).hexdigest()

    tmp = out.with_name(out.name + ".part")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            put(z, "README.txt", _readme(p.id).encode())
            put(z, "patient.json", json.dumps({"id": p.id, "created_at": _iso(p.created_at),
                                               "affected_side": p.affected_side,
                                               "affected_limb": p.affected_limb}, indent=1).encode())
            put(z, "prescriptions.json", json.dumps([
                {"id": rx.id, "created_at": _iso(rx.created_at), "title": rx.title, "active": rx.active,
                 "exercises": [{"position": i, "activity": e.activity, "mode": e.mode, "map_ref": e.map_ref,
                                "params": e.params, "duration_s": e.duration_s, "repetitions": e.repetitions}
                               for i, e in enumerate(rx.exercises)]}
                for rx in store.prescriptions(p.id)], indent=1).encode())
            put(z, "maps.json", json.dumps([
                {"id": m.id, "kind": m.kind, "label": m.label, "created_at": _iso(m.created_at),
                 "points_mm": [list(q) for q in m.points_mm], "res_mm": m.res_mm, "extent_mm": list(m.extent_mm),
                 "band_mm": m.band_mm, "closed": m.closed, "source_trial_id": m.source_trial_id}
                for m in store.maps(p.id)], indent=1).encode())
            put(z, "sessions.csv", _csv(
                ["id", "started_at", "ended_at", "device", "prescription_id", "end_reason"],
                [[s.id, _iso(s.started_at), _iso(s.ended_at), s.device, s.prescription_id, s.end_reason]
                 for s in sessions]))
            put(z, "trials.csv", _csv(
                ["id", "session_id", "exercise", "started_at", "ended_at", "activity", "mode", "map_ref", "params",
                 "target_x_mm", "target_y_mm", "score", "success", "assistance_level", "end_reason", "rate_hz",
                 "telemetry_rows", "telemetry_sha256", "telemetry_file"],
                [[t.id, t.session_id, t.exercise, _iso(t.started_at), _iso(t.ended_at), t.activity, t.mode,
                  t.map_ref, json.dumps(t.params, sort_keys=True), *(t.target_mm or (None, None)), t.score,
                  t.success, t.assistance_level, t.end_reason, t.rate_hz, t.telemetry_rows, t.telemetry_sha256,
                  f"telemetry/{t.id}.csv" if t.telemetry_sha256 else None] for t in trials]))
            met_rows = []
            for t in trials:
                for name, m in store.metrics(t.id).items():
                    met_rows.append([t.id, t.session_id, name, m.value if m.ok else None, METRIC_INFO[name].unit,
                                     m.reason])
            put(z, "metrics.csv", _csv(["trial_id", "session_id", "metric", "value", "unit", "reason"], met_rows))
            put(z, "events.csv", _csv(["trial_id", "seq", "t_s", "kind", "data"],
                                      [[t.id, e.seq, e.t_s, e.kind, json.dumps(e.data, sort_keys=True)]
                                       for t in trials for e in store.events(t.id)]))
            for t in trials:
                if t.telemetry_sha256 is None:
                    problems.append(f"trial {t.id}: still recording, telemetry not exported")
                    continue
                try:
                    rows = T.read(store.telemetry_path(t), t.telemetry_sha256)
                except GardIOError as e:
                    problems.append(f"trial {t.id}: {e}")
                    continue
                put(z, f"telemetry/{t.id}.csv", T.HEADER.encode() + T.csv_rows(rows))
            put(z, "manifest.json", json.dumps({
                "format": EXPORT_FORMAT, "version": 1, "patient_id": p.id,
                "exported_at": dt.datetime.now(dt.timezone.utc).isoformat(), "schema_revision": E.head_revision(),
                "files": dict(sorted(files.items())), "problems": problems}, indent=1).encode())
        os.replace(tmp, out)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise GardIOError(f"{out}: cannot write the export ({e.strerror or e})") from None
    return problems


def delete_patient(store, patient_id: str, key_file=None) -> dict:
    """Erase the patient: every row about them and every telemetry file of
    their trials (a file is deleted once no other trial refers to it), and
    their line in ``key_file`` if given. The files are listed in the same
    transaction that deletes the rows, so a crash midway is finished on the
    next open. What was erased, counted."""
    p = store.patient(patient_id)
    live = [rec for rec in store._live.values() if store.session(rec.trial.session_id).patient_id == p.id]
    if live:
        raise GardStateError(f"patient {p.id} has trial {live[0].id} recording; end it before erasing")
    now = dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)
    with store._eng.begin() as c:
        sids = [r[0] for r in c.execute(sa.select(S.sessions.c.id).where(S.sessions.c.patient_id == p.id))]
        trows = c.execute(sa.select(S.trials.c.id, S.trials.c.telemetry_sha256)
                          .where(S.trials.c.session_id.in_(sids))).all() if sids else []
        tids = [r[0] for r in trows]
        names = {T.final_name(sha) if sha else T.partial_name(tid) for tid, sha in trows}
        have = {r[0] for r in c.execute(sa.select(S.pending_deletions.c.file))}
        if names - have:
            c.execute(S.pending_deletions.insert(), [{"file": n, "requested_at": now} for n in sorted(names - have)])
        counts = {"trials": len(tids), "sessions": len(sids)}
        if tids:
            c.execute(S.trial_metrics.delete().where(S.trial_metrics.c.trial_id.in_(tids)))
            c.execute(S.trial_events.delete().where(S.trial_events.c.trial_id.in_(tids)))
            c.execute(S.trials.delete().where(S.trials.c.id.in_(tids)))
        c.execute(S.sessions.delete().where(S.sessions.c.patient_id == p.id))
        rx = [r[0] for r in c.execute(sa.select(S.prescriptions.c.id).where(S.prescriptions.c.patient_id == p.id))]
        if rx:
            c.execute(S.exercises.delete().where(S.exercises.c.prescription_id.in_(rx)))
        counts["prescriptions"] = c.execute(S.prescriptions.delete().where(S.prescriptions.c.patient_id == p.id)).rowcount
        counts["maps"] = c.execute(S.maps.delete().where(S.maps.c.patient_id == p.id)).rowcount
        c.execute(S.patients.delete().where(S.patients.c.id == p.id))
    store._finish_erasures()
    counts["telemetry_files"] = len(names)
    counts["key_file_entry"] = bool(key_file.remove(p.id)) if key_file is not None else False
    return counts
