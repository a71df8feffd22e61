"""The store on both engines (SQLite and PostgreSQL): what goes in comes back
exactly, bad input is refused and changes nothing, ids say nothing."""
import datetime as dt
import math
import re

import numpy as np
import pytest
import sqlalchemy as sa
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pygard.errors import GardInvalidArgument, GardStateError
from pygard.store import Exercise, KeyFile, Store
from pygard.store import telemetry as T
from pygard.store.records import LIMBS, SIDES, TRAINING_MODES

UTC = dt.timezone.utc


def reach(n=300, fs=100.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    tau = np.clip((t - 0.5) / 1.5, 0, 1)
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    pos = np.array([300.0, 200.0]) + np.outer(s, [100.0, 40.0])
    force = rng.normal(0, 1.0, (n, 2))
    return {"t_s": t, "x_mm": pos[:, 0], "y_mm": pos[:, 1], "fx_n": force[:, 0], "fy_n": force[:, 1]}


def test_a_session_of_trials_round_trips_with_telemetry_and_metrics(store):
    p = store.add_patient("right", "wrist")
    assert re.fullmatch(r"P-[0-9A-HJKMNP-TV-Z]{8}", p.id)
    m = store.add_map(p.id, "rom", [[300, 200], [420, 200], [420, 300], [300, 300]], label="ROM week 1")
    rx = store.add_prescription(p.id, [Exercise("transparent", "center_out", f"map:{m.id}", {"targets": 8},
                                                repetitions=24),
                                       {"mode": "powered", "map_ref": "shape:circle", "duration_s": 60.0}],
                                title="week 1")
    s = store.start_session(p.id, rx.id, device="gard-01")
    rec = store.start_trial(s.id, "transparent", activity="center_out", map_ref=f"map:{m.id}", exercise=0,
                            params={"targets": 8, "k": 0.5}, target_mm=(400.0, 240.0))
    data = reach()
    for i in range(0, 300, 25):
        rec.append({k: v[i:i + 25] for k, v in data.items()})
    tr = rec.end(score=7.5, success=True, assistance_level=0.25)
    store.end_session(s.id)

    back = store.trial(tr.id)
    assert (back.activity, back.mode, back.map_ref, back.exercise) == ("center_out", "transparent", f"map:{m.id}", 0)
    assert back.params == {"targets": 8, "k": 0.5} and back.target_mm == (400.0, 240.0)
    assert (back.score, back.success, back.assistance_level, back.end_reason) == (7.5, True, 0.25, "completed")
    assert back.telemetry_rows == 300 and back.metrics_params["threshold_mm_s"] == 5.0
    got = store.telemetry(tr.id)
    assert np.array_equal(got.t_s, data["t_s"]) and np.array_equal(got.pos_mm[:, 0], data["x_mm"])
    assert np.all(np.isnan(got.col("state")))
    met = store.metrics(tr.id)
    assert met["peak_speed_mm_s"].value == pytest.approx(1.875 * math.hypot(100, 40) / 1.5, rel=3e-3)
    assert met["endpoint_error_mm"].ok and not met["tracking_error_mm"].ok  # a ROM map is an area, not a path
    assert met["paper_mae_mm"].value == 0.0  # the reach stays inside the recorded ROM
    assert store.sessions(p.id)[0].end_reason == "completed"
    assert store.prescriptions(p.id)[0].exercises[0] == Exercise("transparent", "center_out", f"map:{m.id}",
                                                                  {"targets": 8}, None, 24)
    assert store.check() == []


def test_the_database_holds_no_telemetry_rows_only_its_hash(store):
    p = store.add_patient("left")
    s = store.start_session(p.id)
    rec = store.start_trial(s.id, "powered", map_ref="shape:circle")
    t = np.arange(6000) / 100.0  # a minute
    a = 2 * np.pi * t / 20
    rec.append({"t_s": t, "x_mm": 325 + 100 * np.cos(a), "y_mm": 275 + 100 * np.sin(a)})
    tr = rec.end()
    path = store.telemetry_path(tr)
    assert path.name == f"{tr.telemetry_sha256}.csv.gz" and T.sha256_of(path) == tr.telemetry_sha256
    assert tr.telemetry_bytes == path.stat().st_size
    with store._eng.connect() as c:
        cells = sum(len(str(v)) for table in ("trials", "trial_metrics")
                    for row in c.execute(sa.text(f"SELECT * FROM {table}")) for v in row)
    assert cells < 4000  # the minute of telemetry (6000 rows) is in the file


def test_ids_are_random_and_never_from_the_person(store, tmp_path):
    ids = {store.add_patient("left").id for _ in range(40)}
    assert len(ids) == 40
    keys = KeyFile(tmp_path / "keys" / "k.json", store.data_dir)
    pid = next(iter(ids))
    keys.add(pid, "Jane  Doe, MRN 4711")
    assert KeyFile(tmp_path / "keys" / "k.json").find("jane doe, mrn 4711") == [pid]
    assert (tmp_path / "keys" / "k.json").stat().st_mode & 0o077 == 0
    with pytest.raises(GardInvalidArgument, match="apart"):
        KeyFile(store.data_dir / "k.json", store.data_dir)
    # nothing in the data folder holds the identity
    for f in store.data_dir.rglob("*"):
        if f.is_file():
            assert b"Doe" not in f.read_bytes()
            assert "Doe" not in f.name


def test_typed_ids_are_forgiving_about_case_and_look_alikes(store):
    p = store.add_patient("both", "hand")
    typed = p.id.lower().replace("-", "").replace("0", "o").replace("1", "l")
    assert store.patient(typed).id == p.id


@pytest.mark.parametrize("call, match", [
    (lambda s, p: s.add_patient("up"), "affected_side"),
    (lambda s, p: s.add_patient("left", "knee"), "affected_limb"),
    (lambda s, p: s.add_map(p, "rom", [[0, 0], [1, 1]]), "points"),
    (lambda s, p: s.add_map(p, "path", [[0, 0], [100, 0]]), "band_mm"),
    (lambda s, p: s.add_map(p, "lake", [[0, 0], [100, 0], [0, 100]]), "kind"),
    (lambda s, p: s.add_prescription(p, []), "at least one"),
    (lambda s, p: s.add_prescription(p, [{"mode": "powered"}]), "exactly one of duration_s and repetitions"),
    (lambda s, p: s.add_prescription(p, [{"mode": "flying", "duration_s": 5}]), "mode"),
    (lambda s, p: s.add_prescription(p, [{"mode": "powered", "duration_s": 5, "map_ref": "shape:square"}]),
     "unknown shape"),
    (lambda s, p: s.add_prescription(p, [{"mode": "powered", "duration_s": 5, "params": {"k": float("nan")}}]),
     "finite"),
    (lambda s, p: s.add_prescription(p, [{"mode": "powered", "duration_s": 5, "speed": 3}]), "exercise 0"),
    (lambda s, p: s.start_session(p, at=dt.datetime(2026, 1, 1)), "timezone-aware"),
    (lambda s, p: s.patient("P-12345678"), "no patient"),
    (lambda s, p: s.patient("Jane Doe"), "not a patient id"),
])
def test_bad_input_is_refused_with_a_clear_message_and_nothing_is_written(store, call, match):
    p = store.add_patient("left").id
    before = _counts(store)
    with pytest.raises(GardInvalidArgument, match=match):
        call(store, p)
    assert _counts(store) == before


def _counts(store):
    with store._eng.connect() as c:
        return {t: c.execute(sa.text(f"SELECT COUNT(*) FROM {t}")).scalar() for t in
                ("patients", "maps", "prescriptions", "exercises", "sessions", "trials", "trial_metrics")}


def test_bad_telemetry_chunk_is_refused_and_loses_nothing(store):
    p = store.add_patient("left")
    rec = store.start_trial(store.start_session(p.id).id, "transparent")
    rec.append({"t_s": [0.0, 0.01], "x_mm": [1.0, 2.0], "y_mm": [3.0, 4.0]})
    for bad, match in [({"t_s": [0.005], "x_mm": [1.0], "y_mm": [1.0]}, "increase"),
                       ({"t_s": [0.02, float("nan")], "x_mm": [1.0, 1.0], "y_mm": [1.0, 1.0]}, "finite"),
                       ({"t_s": [0.02], "x_mm": [1.0, 2.0], "y_mm": [1.0]}, "length"),
                       ({"t_s": [0.02], "x_mm": [1.0], "y_mm": [1.0], "z_mm": [0.0]}, "unknown"),
                       ({"t_s": [0.02], "x_mm": [1.0]}, "y_mm"),
                       (np.zeros((3, 5)), "columns")]:
        with pytest.raises(GardInvalidArgument, match=match):
            rec.append(bad)
    rec.append({"t_s": [0.02], "x_mm": [5.0], "y_mm": [6.0]})
    tr = rec.end()
    assert store.telemetry(tr.id).pos_mm.tolist() == [[1.0, 3.0], [2.0, 4.0], [5.0, 6.0]]


def test_session_and_trial_rules(store):
    p = store.add_patient("left")
    other = store.add_patient("right")
    om = store.add_map(other.id, "path", [[0, 0], [100, 0]], band_mm=2.0)
    s = store.start_session(p.id)
    with pytest.raises(GardInvalidArgument, match="another patient"):
        store.start_trial(s.id, "powered", map_ref=f"map:{om.id}")
    with pytest.raises(GardInvalidArgument, match="no prescription"):
        store.start_trial(s.id, "powered", exercise=0)
    rec = store.start_trial(s.id, "powered")
    with pytest.raises(GardStateError, match="still records"):
        store.end_session(s.id)
    rec.end(end_reason="stopped")
    store.end_session(s.id)
    with pytest.raises(GardStateError, match="ended"):
        store.start_trial(s.id, "powered")
    with pytest.raises(GardStateError, match="already ended"):
        store.end_session(s.id)


def test_a_new_active_prescription_replaces_the_old(store):
    p = store.add_patient("left")
    a = store.add_prescription(p.id, [{"mode": "powered", "duration_s": 60}], title="A")
    b = store.add_prescription(p.id, [{"mode": "transparent", "repetitions": 10}], title="B")
    assert store.active_prescription(p.id).id == b.id
    assert [x.active for x in store.prescriptions(p.id)] == [False, True] and a.id != b.id


def test_a_trial_recorder_as_context_manager_ends_the_trial(store):
    p = store.add_patient("left")
    s = store.start_session(p.id)
    with pytest.raises(RuntimeError):
        with store.start_trial(s.id, "aan_soft") as rec:
            rec.append(reach(50))
            raise RuntimeError("the game crashed")
    t = store.trial(rec.id)
    assert t.end_reason == "error" and t.telemetry_rows == 50


def test_the_store_shared_by_two_devices(location):
    """Two stores on one database (a clinic's server, or one SQLite file for
    the app and the CLI): each sees what the other wrote."""
    with Store.open(*location) as a, Store.open(*location) as b:
        p = a.add_patient("left")
        s = b.start_session(p.id, device="gard-02")
        rec = b.start_trial(s.id, "transparent")
        rec.append(reach(120))
        assert a.recover() == []  # b is recording it: a must not touch it
        tr = rec.end()
        assert a.trial(tr.id).telemetry_rows == 120
        assert [x.id for x in a.sessions(p.id)] == [s.id]


# -- random records round-trip -----------------------------------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
times = st.datetimes(min_value=dt.datetime(2000, 1, 1), max_value=dt.datetime(2100, 1, 1),
                     timezones=st.just(UTC))
names = st.from_regex(r"[a-z][a-z0-9_]{0,15}", fullmatch=True)
values = st.one_of(st.booleans(), st.integers(-2 ** 53, 2 ** 53), finite,
                   st.text(max_size=30), st.lists(finite, max_size=5))
param_dicts = st.dictionaries(names, values, max_size=5)


@st.composite
def telemetry_rows(draw):
    n = draw(st.integers(0, 120))
    t = np.cumsum(draw(st.lists(st.floats(1e-4, 0.1), min_size=n, max_size=n)))
    rest = np.array(draw(st.lists(st.lists(any_float, min_size=len(T.COLUMNS) - 1, max_size=len(T.COLUMNS) - 1),
                                  min_size=n, max_size=n)), dtype=float).reshape(n, len(T.COLUMNS) - 1)
    return np.column_stack([t, rest])


trial_spec = st.fixed_dictionaries({
    "mode": st.sampled_from(TRAINING_MODES), "activity": st.one_of(st.none(), names),
    "map_ref": st.sampled_from([None, "shape:circle", "shape:hand_line", "game:maze_3"]),
    "params": param_dicts, "target_mm": st.one_of(st.none(), st.tuples(finite, finite)),
    "score": st.one_of(st.none(), finite), "success": st.one_of(st.none(), st.booleans()),
    "assistance_level": st.one_of(st.none(), st.floats(0, 1)),
    "end_reason": st.sampled_from(["completed", "stopped", "error"]),
    "rows": telemetry_rows(), "chunk": st.integers(1, 50)})

patient_spec = st.fixed_dictionaries({
    "side": st.sampled_from(SIDES), "limb": st.sampled_from(LIMBS), "created": times,
    "sessions": st.lists(st.tuples(times, st.text(max_size=20).filter(lambda x: all(ord(c) >= 32 for c in x)),
                                   st.lists(trial_spec, max_size=3)), max_size=2),
    "rx": st.lists(st.fixed_dictionaries({"mode": st.sampled_from(TRAINING_MODES), "params": param_dicts,
                                          "duration_s": st.floats(0.1, 3600)}), min_size=1, max_size=3)})


@settings(max_examples=20, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                                  HealthCheck.data_too_large], deadline=None)
@given(spec=patient_spec)
def test_random_patients_sessions_and_trials_round_trip(store, spec):
    p = store.add_patient(spec["side"], spec["limb"], at=spec["created"])
    assert store.patient(p.id) == p and p.created_at == spec["created"]
    rx = store.add_prescription(p.id, spec["rx"])
    assert [(e.mode, e.params, e.duration_s) for e in store.prescription(rx.id).exercises] == \
        [(e["mode"], e["params"], e["duration_s"]) for e in spec["rx"]]
    for started, device, trials in spec["sessions"]:
        s = store.start_session(p.id, rx.id, device=device, at=started)
        assert store.session(s.id) == s and s.started_at == started and s.device == device
        ids_here = []
        for k, ts in enumerate(trials):
            at = started + dt.timedelta(seconds=k)
            rec = store.start_trial(s.id, ts["mode"], activity=ts["activity"], map_ref=ts["map_ref"],
                                    params=ts["params"], target_mm=ts["target_mm"], at=at)
            rows = ts["rows"]
            for i in range(0, len(rows), ts["chunk"]):
                rec.append(rows[i:i + ts["chunk"]])
            with np.errstate(all="ignore"):
                tr = rec.end(score=ts["score"], success=ts["success"], assistance_level=ts["assistance_level"],
                             end_reason=ts["end_reason"], at=at + dt.timedelta(seconds=0.5))
            ids_here.append(tr.id)
            back = store.trial(tr.id)
            assert back == tr
            assert (back.mode, back.activity or back.mode, back.map_ref, back.params, back.score, back.success,
                    back.assistance_level, back.end_reason, back.started_at) == \
                (ts["mode"], ts["activity"] or ts["mode"], ts["map_ref"], ts["params"], ts["score"], ts["success"],
                 ts["assistance_level"], ts["end_reason"], at)
            assert back.target_mm == (None if ts["target_mm"] is None else tuple(ts["target_mm"]))
            got = store.telemetry(tr.id).rows
            assert got.shape == rows.shape and np.array_equal(got, rows, equal_nan=True)
            num = ~np.isnan(rows)
            assert np.array_equal(np.signbit(got[num]), np.signbit(rows[num]))  # -0.0 stays -0.0
            met = store.metrics(tr.id)
            assert all((m.reason is None) == (not math.isnan(m.value)) for m in met.values())
        assert sorted(t.id for t in store.trials(s.id)) == sorted(ids_here)
    assert len(store.sessions(p.id)) == len(spec["sessions"])


def test_device_telemetry_objects_are_stored_column_by_column(store):
    from pygard.device import Telemetry

    n = 50
    t = np.arange(n) / 100.0
    tel = Telemetry(t_s=t, pos_mm=np.column_stack([t, 2 * t]), vel_mm_s=np.column_stack([3 * t, 4 * t]),
                    force_n=np.column_stack([5 * t, 6 * t]), state=np.full(n, 4), mode=np.full(n, 2),
                    first_fault=np.zeros(n, int), flags=np.arange(n), desired_mm_s=np.column_stack([7 * t, 8 * t]))
    rec = store.start_trial(store.start_session(store.add_patient("left").id).id, "transparent")
    rec.append(tel)
    got = store.telemetry(rec.end().id)
    for name, want in [("x_mm", t), ("y_mm", 2 * t), ("vx_mm_s", 3 * t), ("fy_n", 6 * t), ("target_vx_mm_s", 7 * t),
                       ("state", np.full(n, 4.0)), ("mode", np.full(n, 2.0)), ("flags", np.arange(n))]:
        assert np.array_equal(got.col(name), want), name
