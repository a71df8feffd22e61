"""A trial's events (a game's outcomes, difficulty changes, stops) on both
engines: kept in order as they happen, refused when bad, in the export,
gone with an erasure; a store made before them migrates and keeps its data."""
import csv
import io
import json
import zipfile

import numpy as np
import pytest
import sqlalchemy as sa
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pygard.errors import GardInvalidArgument, GardStateError
from pygard.store import Store
from pygard.store import engine as E
from pygard.store import schema as S
from pygard.store.export import delete_patient, export_patient

# event data as a game sends it: names to numbers, booleans, short text, lists of numbers
names = st.from_regex(r"[a-z][a-z0-9_]{0,12}", fullmatch=True)
values = st.one_of(st.integers(-10 ** 6, 10 ** 6), st.floats(allow_nan=False, allow_infinity=False, width=64),
                   st.booleans(), st.text(max_size=30), st.lists(st.floats(-1e3, 1e3), max_size=4))
events = st.lists(st.tuples(st.sampled_from(["outcome", "adapt", "level", "device_stopped", "map_edit"]),
                            st.dictionaries(names, values, max_size=4),
                            st.one_of(st.none(), st.floats(0, 1e4))), max_size=12)


def one_trial(store):
    p = store.add_patient("left")
    s = store.start_session(p.id, device="test")
    return p, s, store.start_trial(s.id, "transparent", activity="breakout", map_ref="game:breakout")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(evs=events)
def test_events_come_back_in_order_exactly(store, evs):
    _, _, rec = one_trial(store)
    for kind, data, t in evs:
        rec.event(kind, data, t)
    rec.append({"t_s": np.arange(5) / 100.0, "x_mm": np.zeros(5), "y_mm": np.zeros(5)})
    trial = rec.end()
    back = store.events(trial.id)
    assert [(e.seq, e.kind, e.data, e.t_s) for e in back] == [(i, k, d, t) for i, (k, d, t) in enumerate(evs)]


def test_bad_events_are_refused_and_keep_nothing(store):
    _, _, rec = one_trial(store)
    for kind, data, t, what in (("Outcome", {}, None, "event kind"), ("1st", {}, None, "event kind"),
                                ("outcome", {"Bad Name": 1}, None, "event data name"),
                                ("outcome", {"x": float("nan")}, None, "not a finite"),
                                ("outcome", {"x": {"nested": 1}}, None, "cannot be stored"),
                                ("outcome", [1, 2], None, "mapping"), ("outcome", {}, float("inf"), "event t_s")):
        with pytest.raises(GardInvalidArgument, match=what):
            rec.event(kind, data, t)
    rec.event("outcome", {"success": True}, 1.5)
    trial = rec.end()
    assert [(e.seq, e.kind) for e in store.events(trial.id)] == [(0, "outcome")]
    with pytest.raises(GardStateError, match="has ended"):
        rec.event("outcome", {"success": False})
    assert len(store.events(trial.id)) == 1


def test_events_are_exported_and_erased_with_the_patient(store, tmp_path):
    p, s, rec = one_trial(store)
    rec.event("outcome", {"success": True, "what": "paddle"}, 0.5)
    rec.event("adapt", {"from": 3, "to": 4, "success_rate": 0.83}, 0.9)
    rec.append({"t_s": np.arange(10) / 100.0, "x_mm": np.arange(10.0), "y_mm": np.zeros(10)})
    trial = rec.end(score=10)
    other, _, rec2 = one_trial(store)
    rec2.event("outcome", {"success": False}, 0.1)
    rec2.end()
    export_patient(store, p.id, tmp_path / "e.zip")
    with zipfile.ZipFile(tmp_path / "e.zip") as z:
        rows = list(csv.DictReader(io.StringIO(z.read("events.csv").decode())))
        assert "events.csv" in json.loads(z.read("manifest.json"))["files"]
        assert "events.csv" in z.read("README.txt").decode()
    assert [(r["trial_id"], r["kind"], json.loads(r["data"])) for r in rows] == [
        (trial.id, "outcome", {"success": True, "what": "paddle"}),
        (trial.id, "adapt", {"from": 3, "to": 4, "success_rate": 0.83})]
    assert float(rows[1]["t_s"]) == 0.9
    delete_patient(store, p.id)
    with store._eng.connect() as c:
        left = c.execute(sa.select(S.trial_events.c.trial_id)).scalars().all()
    assert left == [rec2.id]      # the other patient's event stays


def test_a_store_made_before_events_migrates_and_keeps_its_data(location):
    """Revision 0001 (no events) with a patient and a trial in it: opening it
    with this pygard upgrades it to the head in place, data kept."""
    from alembic import command

    data, url = location
    data.mkdir(parents=True)
    eng = E.create(E.url_for(data, url))
    cfg = E._alembic_config()
    with eng.begin() as c:
        cfg.attributes["connection"] = c
        command.upgrade(cfg, "0001")
    with eng.begin() as c:   # a patient written while the schema was 0001
        assert "trial_events" not in sa.inspect(c).get_table_names()
        c.execute(sa.text("INSERT INTO patients (id, created_at, affected_side, affected_limb) "
                          "VALUES ('P-00007K30', '2026-01-02 03:04:05', 'right', 'hand')"))
    eng.dispose()
    with Store.open(data, url) as store:   # migrates 0001 -> head
        with store._eng.connect() as c:
            from alembic.runtime.migration import MigrationContext

            assert MigrationContext.configure(c).get_current_revision() == E.head_revision() == "0002"
        old = store.patient("P-00007K30")
        assert (old.affected_side, old.affected_limb) == ("right", "hand")
        _, _, rec = one_trial(store)
        rec.event("outcome", {"success": True})
        assert [e.kind for e in store.events(rec.end().id)] == ["outcome"]
