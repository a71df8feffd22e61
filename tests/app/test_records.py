"""The app's records without a device: what the app keeps goes into the
store exactly (read back through the store's own API and files), plans the
app could not run are refused with the reason, a store that cannot be opened
leaves the app running and saying why."""
import asyncio

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pygard.app import plan
from pygard.app.games import GAMES
from pygard.app.games.breakout import Breakout
from pygard.app.games.maze import Maze
from pygard.app.library import BUNDLED, Grid
from pygard.app.modes import MODE_PARAMS
from pygard.app.records import Records, row_of
from pygard.app.telemetry import STATUS_FLAGS, sample
from pygard.device import STATES
from pygard.errors import GardInvalidArgument, GardStateError
from pygard.store import COLUMNS, Store

GRID = Grid(2600, 2200, 0.25)


def run(coro):
    return asyncio.run(coro)


@pytest.fixture
def records(tmp_path):
    r = Records.open(tmp_path / "data")
    yield r
    r.close()


def test_a_store_that_cannot_be_opened_leaves_the_app_without_recording(tmp_path):
    d = tmp_path / "data"
    d.mkdir()
    (d / "gard.sqlite").write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 64)   # damaged
    r = Records.open(d)
    try:
        assert not r.available and not r.recording and "damaged" in r.problem
        assert r.status() == {"available": False, "problem": r.problem, "patient": None, "session": None}
        with pytest.raises(GardStateError, match="could not be opened, nothing is recorded: .*damaged"):
            run(r.patients())
        with pytest.raises(GardStateError, match="could not be opened"):
            run(r.report("progress", "P-00000000", "pdf"))
    finally:
        r.close()
    with pytest.raises(GardInvalidArgument, match="not supported"):   # a mistake in the command line is not a store problem
        Records.open(tmp_path / "x", "mysql://host/db")


@pytest.mark.parametrize("ex, why", [
    ({"activity": "pong"}, "activity 'pong': a game"),
    ({"activity": "breakout", "mode": "powered", "duration_s": 5}, "runs in transparent"),
    ({"activity": "breakout", "params": {"level": 11}, "duration_s": 5}, "level 11"),
    ({"activity": "breakout", "params": {"lives": "three"}, "duration_s": 5}, "lives"),
    ({"activity": "breakout", "params": {"path_speed_mm_s": 3}, "duration_s": 5}, "no parameter"),
    ({"activity": "breakout", "map_ref": "shape:circle", "duration_s": 5}, "places its own map"),
    ({"activity": "maze", "params": {"adapt": 1}, "repetitions": 2}, "adapt 1"),
    ({"activity": "powered", "params": {"mass_kg": 3}, "duration_s": 5}, "does not use"),
    ({"activity": "powered", "params": {"path_speed_mm_s": float("nan")}, "duration_s": 5}, "finite"),
    ({"activity": "powered", "map_ref": "shape:spiral", "duration_s": 5}, "bundled shapes"),
    ({"activity": "powered", "map_ref": "app:drawn", "duration_s": 5}, "not kept"),
    ({"activity": "guided", "duration_s": 5, "repetitions": 2}, "exactly one"),
    ({"activity": "guided"}, "exactly one"),
    ({"activity": "transparent", "duration_s": -1}, "duration"),
    ({"activity": "transparent", "repetitions": 0}, "repetitions"),
    ({"activity": "transparent", "duration_s": 5, "speed": 3}, "unknown exercise field"),
    ("breakout", "an exercise is an object"),
])
def test_plans_the_app_cannot_run_are_refused_with_the_reason(records, ex, why):
    p = run(records.add_patient("left", "arm"))
    run(records.choose(p["id"]))
    with pytest.raises(GardInvalidArgument, match=why):
        run(records.add_prescription("plan", [{"activity": "transparent", "duration_s": 60}, ex]))
    assert records.store.prescriptions(p["id"]) == []      # nothing of it was kept


game_ex = st.sampled_from(sorted(GAMES)).flatmap(lambda g: st.fixed_dictionaries({
    "activity": st.just(g), "mode": st.sampled_from(GAMES[g].modes),
    "params": st.fixed_dictionaries({}, optional={"level": st.integers(1, 10), "seed": st.integers(0, 1000),
                                                   "adapt": st.booleans()})}))
mode_ex = st.sampled_from(sorted(MODE_PARAMS)).flatmap(lambda m: st.fixed_dictionaries({
    "activity": st.just(m),
    "map_ref": st.sampled_from([None] + [f"shape:{n}" for n in BUNDLED if n != "workspace"]),
    "params": st.dictionaries(st.sampled_from(MODE_PARAMS[m]), st.floats(0.1, 50), max_size=3)}))
amount = st.one_of(st.fixed_dictionaries({"duration_s": st.floats(1, 600)}),
                   st.fixed_dictionaries({"repetitions": st.integers(1, 20)}))
exercises = st.lists(st.tuples(st.one_of(game_ex, mode_ex), amount).map(lambda t: {**t[0], **t[1]}),
                     min_size=1, max_size=5)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(exs=exercises)
def test_a_plan_is_kept_as_made_and_runs_what_it_says(records, exs):
    p = run(records.add_patient("right", "elbow"))
    run(records.choose(p["id"]))
    rx = run(records.add_prescription("week 1", exs))
    with Store.open(records.store.data_dir) as other:       # another reader of the same store
        back = other.active_prescription(p["id"])
    assert back.id == rx.id and len(back.exercises) == len(exs)
    for e, stored in zip(exs, back.exercises):
        r = plan.run_of(stored)
        assert r.activity == e["activity"] and (r.duration_s, r.repetitions) == (e.get("duration_s"),
                                                                                e.get("repetitions"))
        if e["activity"] in GAMES:
            assert r.game == e["activity"] and r.mode == e["mode"] and r.map_ref == f"game:{r.game}"
            assert r.params == e["params"]
        else:
            assert r.game is None and r.mode == e["activity"] and r.map_ref == e["map_ref"]
            assert r.params == e["params"]
        assert plan.describe(stored)


def telemetry_sets(n, seed):
    rng = np.random.default_rng(seed)
    flags = list(STATUS_FLAGS.values())
    out = []
    for i in range(n):
        out.append(sample(i, 0.01 * (i + 17), 1.0e9 + 0.01 * i, tuple(rng.uniform(0, 600, 2)),
                          tuple(rng.normal(0, 30, 2)), tuple(rng.normal(0, 5, 2)), tuple(rng.normal(0, 30, 2)),
                          state=STATES[int(rng.integers(len(STATES)))], mode="aan_soft",
                          flags=int(sum(f for f in flags if rng.random() < 0.3))))
    return out


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 450), seed=st.integers(0, 2 ** 31), every=st.integers(3, 60))
def test_a_trial_keeps_every_set_and_event_in_order(records, n, seed, every):
    """Telemetry handed to the recorder one set at a time comes back from the
    store's file (hash-checked) as the very rows; events in order, each
    stamped with the time of the set before it."""
    p = run(records.add_patient("both", "arm"))
    run(records.choose(p["id"]))
    sets = telemetry_sets(n, seed)

    async def record():
        trial = await records.begin_trial("aan_soft", "maze", "game:maze", {"level": 3, "levels": "generated"})
        stamps = []
        for i, s in enumerate(sets):
            records.sample(trial, s)
            if i % every == 0:
                records.event(trial, {"kind": "outcome", "success": i % 2 == 0, "t_s": i * 0.01,
                                      "cell": [np.int64(i), 2]})
                stamps.append((s.t_s, i * 0.01))
        return await records.end_trial(trial, score=n, success=True, assistance_level=0.5), stamps
    t, stamps = run(record())
    got = records.store.telemetry(t.id).rows
    assert got.shape == (n, len(COLUMNS)) and np.array_equal(got, np.array([row_of(s) for s in sets]))
    ev = records.store.events(t.id)
    assert [(e.kind, e.t_s, e.data["game_t_s"]) for e in ev] == [("outcome", a, b) for a, b in stamps]
    assert [e.data["success"] for e in ev] == [i % 2 == 0 for i in range(0, n, every)]
    assert (t.activity, t.mode, t.map_ref, t.score, t.success, t.params["levels"]) == \
        ("maze", "aan_soft", "game:maze", float(n), True, "generated")
    assert records.store.session(t.session_id).patient_id == p["id"]


def test_trials_need_a_patient_and_a_session_follows_one_plan(records):
    with pytest.raises(GardStateError, match="choose a patient first"):
        run(records.begin_trial("transparent", "transparent", None, {}))
    p = run(records.add_patient("left", "wrist"))
    run(records.choose(p["id"]))
    s = run(records.start_session())
    with pytest.raises(GardStateError, match="is open"):
        run(records.start_session())
    rx = run(records.add_prescription("", [{"activity": "transparent", "duration_s": 30}]))
    with pytest.raises(GardStateError, match="end the session and start a new one"):
        run(records.session_for(rx.id))
    run(records.end_session())
    s2 = run(records.session_for(rx.id))      # a new session follows the active plan
    assert s2.id != s.id and s2.prescription_id == rx.id and records.store.session(s.id).end_reason == "completed"
    other = run(records.add_patient("right", "arm"))
    run(records.choose(other["id"]))          # the previous patient's open session ends
    assert records.store.session(s2.id).ended_at is not None and records.session is None


def test_erasing_needs_the_id_typed_again(records):
    p = run(records.add_patient("left", "arm"))
    run(records.choose(p["id"]))
    run(records.start_session())
    for wrong in (None, "", "yes", "P-00000000", p["id"][:-1]):
        with pytest.raises(GardInvalidArgument, match="confirm it by typing"):
            run(records.erase(p["id"], wrong))
    assert [q.id for q in records.store.patients()] == [p["id"]]
    counts = run(records.erase(p["id"], p["id"].lower()))    # typed as forgivingly as ids are
    assert counts["erased"] == p["id"] and counts["sessions"] == 1
    assert records.store.patients() == [] and records.patient is None and records.session is None


def test_a_games_success_and_assistance():
    assert Breakout.trial_success([]) is None
    assert Breakout.trial_success([True, False]) is True and Breakout.trial_success([False, False, True]) is False
    from pygard.app.game import Context
    from pygard.app import library

    ctx = Context(GRID, library.workspace(GRID))
    assert Breakout(ctx, level=7).assistance_level(7) == 0.0         # Transparent: the device only follows
    maze = Maze(ctx, level=1)
    assert maze.assistance_level(1) == 1.0 and maze.assistance_level(10) == 0.0
    assert maze.assistance_level(4) == pytest.approx(2 / 3)
