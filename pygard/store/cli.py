"""``gard patients``, ``gard sessions``, ``gard session``, ``gard progress``,
``gard export``, ``gard delete``, ``gard train``, ``gard store-check``: the
store from the shell (docs/store.md).

Every command takes ``--data DIR`` (default ``$GARD_DATA``, else the user's
data folder) and ``--db URL`` (default ``$GARD_DB_URL``, else the SQLite file
in the data folder). A patient is given by id (``P-7K3Q9XM2``) or, with
``--key-file``, by the identity the key file holds for them.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys

from ..errors import GardInvalidArgument


def store_options(p, key_file: bool = False, nested: bool = False) -> None:
    """``--data`` and ``--db`` (and ``--key-file``) on a command (``gard app`` uses them too)."""
    # nested: a sub-subcommand repeats the options without overwriting the
    # parent's values with its defaults (argparse would)
    d = argparse.SUPPRESS if nested else None
    p.add_argument("--data", default=d, help="data folder (default $GARD_DATA or the user's data folder)")
    p.add_argument("--db", default=d, help="database URL, e.g. postgresql://host/gard (default $GARD_DB_URL, "
                                           "else SQLite in the data folder)")
    if key_file:
        p.add_argument("--key-file", default=d,
                       help="the key file of patient ids and identities (kept apart from the data folder)")


def add_parser(sub) -> None:
    pa = sub.add_parser("patients", help="list the store's patients, or add one")
    store_options(pa, key_file=True)
    pas = pa.add_subparsers(dest="patients_cmd")
    add = pas.add_parser("add", help="add a patient under a new pseudonymous id (printed)")
    store_options(add, key_file=True, nested=True)
    add.add_argument("--side", required=True, choices=["left", "right", "both"], help="affected side")
    add.add_argument("--limb", default="arm", choices=["arm", "shoulder", "elbow", "wrist", "hand"],
                     help="affected limb (default arm)")
    add.add_argument("--identity", default=None,
                     help="who it is, written only to --key-file (never to the store)")
    pa.set_defaults(func=_patients)

    se = sub.add_parser("sessions", help="list a patient's sessions and their trials")
    se.add_argument("patient", help="patient id (or identity, with --key-file)")
    store_options(se, key_file=True)
    se.add_argument("--json", action="store_true", help="one JSON document")
    se.set_defaults(func=_sessions)

    sr = sub.add_parser("session", help="a session's report (HTML or PDF)")
    sr.add_argument("session", help="session id (S-...)")
    sr.add_argument("-o", "--out", required=True, help="report.html or report.pdf")
    store_options(sr)
    sr.set_defaults(func=_session_report)

    pr = sub.add_parser("progress", help="a patient's progress across sessions (HTML or PDF)")
    pr.add_argument("patient", help="patient id (or identity, with --key-file)")
    pr.add_argument("-o", "--out", required=True, help="report.pdf or report.html")
    store_options(pr, key_file=True)
    pr.set_defaults(func=_progress)

    ex = sub.add_parser("export", help="everything held about a patient: a ZIP of CSV and JSON")
    ex.add_argument("patient", help="patient id (or identity, with --key-file)")
    ex.add_argument("-o", "--out", default=None, help="ZIP file (default PATIENT-ID.zip)")
    store_options(ex, key_file=True)
    ex.set_defaults(func=_export)

    de = sub.add_parser("delete", help="erase a patient: records, telemetry files, key-file entry")
    de.add_argument("patient", help="patient id (or identity, with --key-file)")
    de.add_argument("--yes", action="store_true", help="really erase (it cannot be undone)")
    store_options(de, key_file=True)
    de.set_defaults(func=_delete)

    tr = sub.add_parser("train", help="run scenario files on the emulated device as one recorded session")
    tr.add_argument("patient", help="patient id (or identity, with --key-file)")
    tr.add_argument("scenarios", nargs="+", help="scenario files (.toml), one trial each")
    tr.add_argument("--via", choices=["hil", "device"], default="hil",
                    help="hil: drive the firmware directly (default); device: over CANopen")
    tr.add_argument("--device", default="emulator", help="the device's label in the session")
    store_options(tr, key_file=True)
    tr.set_defaults(func=_train)

    ck = sub.add_parser("store-check", help="check the database and every telemetry file")
    store_options(ck)
    ck.set_defaults(func=_check)


def location(a) -> tuple:
    """(data folder or None, database URL or None) from ``--data``/``--db`` and ``$GARD_DB_URL``."""
    return a.data, a.db or os.environ.get("GARD_DB_URL") or None


def _open(a):
    from .store import Store

    return Store.open(*location(a))


def _key_file(a, store):
    from .ids import KeyFile

    path = getattr(a, "key_file", None)
    return None if path is None else KeyFile(path, store.data_dir)


def _patient_id(store, text: str, keys) -> str:
    from . import ids

    if ids.looks_like(text, "P"):
        return store.patient(text).id
    if keys is None:
        raise GardInvalidArgument(f"{text[:40]!r} is not a patient id (like P-7K3Q9XM2); to find a patient by "
                                  "identity give --key-file")
    found = keys.find(text)
    if not found:
        raise GardInvalidArgument("no patient with that identity in the key file")
    if len(found) > 1:
        raise GardInvalidArgument(f"that identity is in the key file {len(found)} times ({', '.join(found)}): "
                                  "give the id")
    return store.patient(found[0]).id


def _patients(a) -> int:
    with _open(a) as store:
        keys = _key_file(a, store)
        if a.patients_cmd == "add":
            if a.identity is not None and keys is None:
                raise GardInvalidArgument("--identity goes only into a key file: give --key-file too")
            p = store.add_patient(a.side, a.limb)
            if a.identity is not None:
                keys.add(p.id, a.identity)
            print(p.id)
            return 0
        rows = []
        for p in store.patients():
            ss = store.sessions(p.id)
            rows.append([p.id, f"{p.created_at:%Y-%m-%d}", p.affected_side, p.affected_limb, str(len(ss)),
                         f"{ss[-1].started_at:%Y-%m-%d %H:%M}" if ss else "—"]
                        + ([keys.identity(p.id) or "—"] if keys else []))
        header = ["patient", "added", "side", "limb", "sessions", "last session"] + (["identity"] if keys else [])
        _print_table(header, rows)
    return 0


def _print_table(header, rows) -> None:
    w = [max(len(str(x)) for x in col) for col in zip(header, *rows)] if rows else [len(h) for h in header]
    print("  ".join(h.ljust(n) for h, n in zip(header, w)))
    for r in rows:
        print("  ".join(str(x).ljust(n) for x, n in zip(r, w)))
    if not rows:
        print("(none)")


def _sessions(a) -> int:
    from ..progress import fmt

    with _open(a) as store:
        pid = _patient_id(store, a.patient, _key_file(a, store))
        out = []
        for s in store.sessions(pid):
            trials = store.trials(s.id)
            out.append({"id": s.id, "started_at": s.started_at.isoformat(),
                        "ended_at": s.ended_at.isoformat() if s.ended_at else None, "device": s.device,
                        "prescription_id": s.prescription_id, "end_reason": s.end_reason,
                        "trials": [{"id": t.id, "activity": t.activity, "mode": t.mode, "map_ref": t.map_ref,
                                    "duration_s": t.duration_s, "score": t.score, "success": t.success,
                                    "end_reason": t.end_reason,
                                    "metrics": {k: (m.value if m.ok else None)
                                                for k, m in store.metrics(t.id).items()}} for t in trials]})
        if a.json:
            print(json.dumps({"patient": pid, "sessions": out}, indent=1))
            return 0
        rows = []
        for s in out:
            mt = [t["metrics"].get("movement_time_s") for t in s["trials"]]
            sp = [t["metrics"].get("sparc") for t in s["trials"]]
            rows.append([s["id"], s["started_at"][:16].replace("T", " "), s["device"] or "—", str(len(s["trials"])),
                         fmt(_mean(mt), "s"), fmt(_mean(sp)), s["end_reason"] or "open"])
        print(f"patient {pid}")
        _print_table(["session", "started (UTC)", "device", "trials", "movement time", "SPARC", "end"], rows)
    return 0


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def _session_report(a) -> int:
    from .. import progress

    with _open(a) as store:
        path = progress.session_report(store, a.session).save(a.out)
    print(path)
    return 0


def _progress(a) -> int:
    from .. import progress

    with _open(a) as store:
        pid = _patient_id(store, a.patient, _key_file(a, store))
        rep = progress.progress_report(store, pid)
        path = rep.save(a.out)
    for p in rep.problems:
        print(f"gard: warning: {p}", file=sys.stderr)
    print(path)
    return 0


def _export(a) -> int:
    from .export import export_patient

    with _open(a) as store:
        pid = _patient_id(store, a.patient, _key_file(a, store))
        out = a.out or f"{pid}.zip"
        problems = export_patient(store, pid, out)
    for p in problems:
        print(f"gard: warning: {p}", file=sys.stderr)
    print(out)
    return 0


def _delete(a) -> int:
    from .export import delete_patient

    with _open(a) as store:
        keys = _key_file(a, store)
        pid = _patient_id(store, a.patient, keys)
        if not a.yes:
            raise GardInvalidArgument(f"erasing {pid} cannot be undone: add --yes (export it first with "
                                      f"'gard export {pid}' if it is to be kept)")
        counts = delete_patient(store, pid, keys)
    print(json.dumps({"erased": pid, **counts}))
    return 0


def _check(a) -> int:
    with _open(a) as store:
        problems = store.check()
        for p in problems:
            print(p)
        print(f"{store.where}: {'no problems' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0


def _train(a) -> int:
    """Each scenario a trial of one session; the telemetry at the device's
    100 Hz (per-tick HIL telemetry is decimated to it)."""
    import numpy as np

    from ..sim import scenario
    from .telemetry import RATE_HZ, as_rows

    scs = [scenario.load(p) for p in a.scenarios]  # all checked before anything runs
    with _open(a) as store:
        pid = _patient_id(store, a.patient, _key_file(a, store))
        s = store.start_session(pid, device=a.device)
        for path, sc in zip(a.scenarios, scs):
            built = scenario.build(sc)
            ref = f"shape:{sc['map']['shape']}" if "shape" in sc["map"] else None
            activity = re.sub(r"[^a-z0-9_]", "_", os.path.splitext(os.path.basename(path))[0].lower())
            activity = activity if re.match(r"[a-z]", activity) else "scenario_" + activity
            rec = store.start_trial(s.id, sc["mode"]["name"], activity=activity[:40], map_ref=ref,
                                    params=dict(sc.get("params", {})))
            res = scenario.run(sc, None, via=a.via)
            tel = res["_telemetry"]
            t = np.asarray(tel.t_s, dtype=np.float64)
            step = max(1, int(round((1.0 / RATE_HZ) / float(np.median(np.diff(t)))))) if len(t) > 1 else 1
            rows = as_rows(tel)[::step]
            for i in range(0, len(rows), int(RATE_HZ)):  # as a device streams it: a second at a time
                rec.append(rows[i:i + int(RATE_HZ)])
            trial = rec.end(mrm=None if ref else built.mrm)  # a shape's map and path come from its reference
            m = store.metrics(trial.id)
            print(json.dumps({"trial": trial.id, "scenario": sc["name"], "rows": trial.telemetry_rows,
                              **{k: (v.value if v.ok else None) for k, v in m.items()
                                 if k in ("movement_time_s", "peak_speed_mm_s", "sparc", "ldlj",
                                          "tracking_error_mm", "paper_mae_mm")}}))
        store.end_session(s.id)
    print(s.id)
    return 0

