"""The records side of the app's server, through Starlette's TestClient:
the console's commands on /ws and the reports and export under
/api/records, on the emulated device and a store in a temporary folder.

Oracles the app did not write: the store read back through its own API
and command line (`gard patients`), pypdf reading the PDFs, zipfile reading
the export, and an independent python-can listener on the device's virtual
CAN bus for what the device actually sent while a trial was recorded."""
import io
import json
import math
import struct
import threading
import time
import zipfile

import numpy as np
import pytest

from pygard.device import NODE_ID, STATES, TPDO5_COB
from pygard.store import Store


class Console:
    """A page's WebSocket: commands with acks, presence answered as a page does."""

    def __init__(self, ws):
        self.ws, self.n, self.telemetry, self.seen = ws, 0, 0, []
        self.every = 1   # until the status message says (alive_every)

    def pump_until(self, pred, timeout_s=60.0):
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            m = json.loads(self.ws.receive_text())
            if m["type"] == "t":
                self.telemetry += 1
                if self.telemetry % self.every == 0:
                    self.ws.send_text(json.dumps({"cmd": "alive", "args": {"n": self.telemetry}}))
            else:
                if m["type"] == "status":
                    self.every = m["alive_every"]
                self.seen.append(m)
            if pred(m):
                return m
        raise AssertionError(f"not within {timeout_s} s")

    def cmd(self, cmd, timeout_s=120.0, **args):
        self.n += 1
        n = self.n
        self.ws.send_text(json.dumps({"cmd": cmd, "id": n, "args": args}))
        m = self.pump_until(lambda m: m["type"] == "ack" and m["id"] == n, timeout_s)
        return m["result"] if m["ok"] else RuntimeError(m["error"])

    def ok(self, cmd, **args):
        r = self.cmd(cmd, **args)
        if isinstance(r, RuntimeError):
            raise AssertionError(f"{cmd}: {r}")
        return r


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from starlette.testclient import TestClient

    from pygard.app.cli import build

    data = tmp_path_factory.mktemp("store")
    asgi, service, access = build(data=str(data))
    with TestClient(asgi) as client:
        client.service, client.access, client.data = service, access, data
        yield client


@pytest.fixture(scope="module")
def console(app):
    with app.websocket_connect(f"/ws?role=therapist&token={app.access.therapist}") as ws:
        yield Console(ws)


def get(app, path, token="therapist"):
    tok = {"therapist": app.access.therapist, "patient": app.access.patient, None: ""}[token]
    return app.get(f"/api/records/{path}?token={tok}")


def seed_sessions(data, patient_id, sessions=2, seed=0):
    """Sessions of reaching trials written through the store's own API (not the app)."""
    rng = np.random.default_rng(seed)
    out = []
    with Store.open(data) as store:
        for k in range(sessions):
            s = store.start_session(patient_id, device="gard-2")
            for j in range(2):
                rec = store.start_trial(s.id, "transparent", activity="reaching", map_ref="game:reaching",
                                        target_mm=(360.0, 300.0))
                t = np.arange(220) / 100.0
                tau = np.clip((t - 0.3) / (1.5 - 0.3 * k), 0, 1)
                sm = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
                rec.append({"t_s": t, "x_mm": 300 + 60 * sm + rng.normal(0, 0.05, 220), "y_mm": 300 + 0 * sm,
                            "fx_n": rng.normal(2, 0.5, 220), "fy_n": rng.normal(0, 0.5, 220)})
                rec.event("outcome", {"success": bool(j)}, 1.0)
                out.append(rec.end(score=float(j + k), success=bool(j)))
            store.end_session(s.id)
    return out


def test_the_records_are_the_therapists_only(app, console):
    pid = console.ok("patient_add", side="left", limb="arm")["patient"]
    for path in (f"progress/{pid}.pdf", f"progress/{pid}.html", f"export/{pid}.zip", "session/S-000000000000.html"):
        assert get(app, path, "patient").status_code == 403
        assert get(app, path, None).status_code == 403
    assert get(app, f"progress/{pid}.docx").status_code == 404
    with app.websocket_connect(f"/ws?role=patient&token={app.access.patient}") as ws:
        patient = Console(ws)
        for cmd, args in (("records", {}), ("patient_add", {"side": "left"}), ("patient", {"id": pid}),
                          ("session_start", {}), ("session_end", {}), ("patient_erase", {"id": pid, "confirm": pid}),
                          ("prescription_add", {"exercises": [{"activity": "transparent", "duration_s": 5}]}),
                          ("exercise_run", {"prescription": "R-0000000000", "position": 0})):
            r = patient.cmd(cmd, **args)
            assert isinstance(r, RuntimeError) and str(r).startswith("the patient screen may not"), (cmd, r)
    with Store.open(app.data) as store:          # nothing the patient screen asked for happened
        assert [p.id for p in store.patients()] == [pid] and store.sessions(pid) == []
        assert store.prescriptions(pid) == []


def test_a_patient_added_in_the_console_is_in_the_store_under_an_id(app, console, capsys):
    from pygard.cli import main

    bad = console.cmd("patient_add", side="up", limb="arm")
    assert isinstance(bad, RuntimeError) and "affected_side must be one of left, right, both" in str(bad)
    r = console.ok("patient_add", side="right", limb="wrist")
    assert app.service.records.patient.id == r["patient"]
    assert main(["patients", "--data", str(app.data)]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith(r["patient"]))
    assert line.split()[2:4] == ["right", "wrist"]
    rec = console.ok("records")
    assert rec["status"]["patient"] == r["patient"] and rec["patient"]["patient"]["limb"] == "wrist"
    assert {p["id"] for p in rec["patients"]} >= {r["patient"]}
    assert set(rec["patients"][0]) == {"id", "added", "side", "limb", "sessions", "last_session"}   # no names


def test_a_plan_is_refused_whole_or_kept_whole(app, console):
    pid = console.ok("patient_add", side="both", limb="arm")["patient"]
    bad = console.cmd("prescription_add", title="x", exercises=[
        {"activity": "maze", "duration_s": 60}, {"activity": "powered", "params": {"mass_kg": 2}, "duration_s": 5}])
    assert isinstance(bad, RuntimeError) and str(bad).startswith("exercise 2: powered does not use ['mass_kg']")
    ok = console.ok("prescription_add", title="week 1", exercises=[
        {"activity": "maze", "params": {"level": 2, "adapt": True}, "repetitions": 3},
        {"activity": "powered", "map_ref": "shape:circle", "params": {"path_speed_mm_s": 40}, "duration_s": 60}])
    with Store.open(app.data) as store:
        rxs = store.prescriptions(pid)
    assert [rx.id for rx in rxs] == [ok["prescription"]] and rxs[0].title == "week 1" and rxs[0].active
    assert [(e.activity, e.mode, e.map_ref, e.params, e.duration_s, e.repetitions) for e in rxs[0].exercises] == [
        ("maze", "aan_soft", "game:maze", {"level": 2, "adapt": True}, None, 3),
        ("powered", "powered", "shape:circle", {"path_speed_mm_s": 40}, 60.0, None)]


def test_reports_and_the_export_of_a_patients_sessions(app, console):
    from pypdf import PdfReader

    pid = console.ok("patient_add", side="left", limb="elbow")["patient"]
    trials = seed_sessions(app.data, pid)
    sid = trials[0].session_id
    r = get(app, f"session/{sid}.html")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "default-src 'none'" in r.headers["content-security-policy"]
    assert f"Session report, patient {pid}" in r.text and sid in r.text and "reaching" in r.text
    pdf = get(app, f"progress/{pid}.pdf")
    assert pdf.status_code == 200 and pdf.headers["content-disposition"] == f'attachment; filename="progress-{pid}.pdf"'
    text = "".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf.content)).pages)
    assert f"Progress report, patient {pid}" in text and "baseline" in text.lower()
    text = PdfReader(io.BytesIO(get(app, f"session/{sid}.pdf").content)).pages[0].extract_text()
    flat = text.replace(" ", "")
    assert sid in flat and "0/1" in flat and "1/1" in flat     # the attempts that succeeded, from the events
    z = get(app, f"export/{pid}.zip")
    assert z.headers["content-disposition"] == f'attachment; filename="{pid}.zip"'
    with zipfile.ZipFile(io.BytesIO(z.content)) as zf, Store.open(app.data) as store:
        names = set(zf.namelist())
        assert {f"telemetry/{t.id}.csv" for t in trials} <= names and "events.csv" in names
        assert json.loads(zf.read("patient.json"))["id"] == pid
        for t in trials:
            rows = np.loadtxt(io.BytesIO(zf.read(f"telemetry/{t.id}.csv")), delimiter=",", skiprows=1)
            assert np.array_equal(rows, store.telemetry(t.id).rows, equal_nan=True)
    # mistakes get a reason, not a trace
    for path, code, why in ((f"session/{sid[:-1]}.html", 400, "not a session id"),
                            ("progress/P-00000000.pdf", 400, "no patient P-00000000"),
                            (f"export/{pid[:-2]}.zip", 400, "not a patient id")):
        r = get(app, path)
        assert r.status_code == code and why in r.text, (path, r.text)


def test_erasing_from_the_console_needs_the_id_and_leaves_nothing(app, console):
    pid = console.ok("patient_add", side="right", limb="arm")["patient"]
    trials = seed_sessions(app.data, pid, sessions=1, seed=3)
    with Store.open(app.data) as store:
        files = [store.telemetry_path(store.trial(t.id)) for t in trials]
    assert all(f.exists() for f in files)
    for confirm in ("", "yes", "P-00000000"):
        r = console.cmd("patient_erase", id=pid, confirm=confirm)
        assert isinstance(r, RuntimeError) and "confirm it by typing" in str(r)
    assert all(f.exists() for f in files)
    r = console.ok("patient_erase", id=pid, confirm=pid)
    assert r["erased"] == pid and r["trials"] == 2 and r["telemetry_files"] == 2
    assert not any(f.exists() for f in files)
    with Store.open(app.data) as store:
        assert pid not in [p.id for p in store.patients()]
    assert app.service.records.patient is None and get(app, f"progress/{pid}.pdf").status_code == 400


class BusListener:
    """The device's telemetry as any CAN tool sees it: TPDO1 (position) of
    each set, a set closed by TPDO5."""

    def __init__(self, channel):
        import can

        self.bus = can.Bus(interface="virtual", channel=channel)
        self.sets, self.pos, self.stop = [], None, False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop:
            m = self.bus.recv(0.1)
            if m is None:
                continue
            if m.arbitration_id == 0x180 + NODE_ID:
                self.pos = struct.unpack("<ff", bytes(m.data[:8]))
            elif m.arbitration_id == TPDO5_COB and self.pos is not None:
                self.sets.append(self.pos)

    def close(self):
        self.stop = True
        self.thread.join(5)
        self.bus.shutdown()


def test_an_exercise_is_recorded_as_the_bus_carried_it(app, console):
    """A plan's Powered exercise on the circle for 3 s: one trial of a session
    following the plan, whose telemetry is, set for set, what the device put
    on the CAN bus, and whose metrics see the prescribed speed and path."""
    pid = console.ok("patient_add", side="left", limb="arm")["patient"]
    rx = console.ok("prescription_add", title="powered", exercises=[
        {"activity": "powered", "map_ref": "shape:circle", "params": {"path_speed_mm_s": 30, "band_mm": 4},
         "duration_s": 3}])["prescription"]
    if not app.service.homed:
        console.ok("home")
        console.pump_until(lambda m: m["type"] == "status" and m["words"] == "ready", 90)
    listener = BusListener(app.service.link.bench.channel)
    try:
        r = console.ok("exercise_run", prescription=rx, position=0)
        kept = console.pump_until(lambda m: m["type"] == "log" and m["text"].startswith(f"trial {r['trial']} kept"),
                                  60)
    finally:
        listener.close()
    assert "completed" in kept["text"]
    with Store.open(app.data) as store:
        t = store.trial(r["trial"])
        s = store.session(t.session_id)
        rows = store.telemetry(t.id)
        m = store.metrics(t.id)
        events = store.events(t.id)
    assert (s.patient_id, s.prescription_id, t.exercise, t.activity, t.map_ref) == (pid, rx, 0, "powered",
                                                                                  "shape:circle")
    assert t.params["path_speed_mm_s"] == 30 and t.assistance_level == 1.0 and t.end_reason == "completed"
    assert [e.kind for e in events] == ["duration_reached"]
    # set for set what the bus carried: a contiguous run of the listener's sets
    got = [tuple(p) for p in rows.pos_mm]
    bus = listener.sets
    start = bus.index(got[0])
    assert bus[start:start + len(got)] == got
    running = rows.col("state") == STATES.index("running")
    assert 3.0 / 0.01 - 2 <= int(running.sum()) <= 3.0 / 0.01 + 2      # the exercise's 3 s of running time
    assert m["peak_speed_mm_s"].value == pytest.approx(30, rel=0.15)
    assert m["tracking_error_mm"].ok and m["tracking_error_mm"].value < 2.0
    assert all(math.isfinite(v) for v in rows.t_s) and np.all(np.diff(rows.t_s) > 0)
