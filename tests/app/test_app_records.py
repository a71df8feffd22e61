"""What a therapist keeps, done in Debian's chromium as a therapist does it:
add a patient, record the ROM, make a plan and run it (the game played on
the patient screen with the pointer), read the trial and its metrics on the
page, download the progress PDF and the export, delete the patient.

Oracles the app did not write: the store read back through its own API (a
second handle on the same files), pypdf for the PDF, zipfile for the
export, and the ROM map rebuilt by the store's MapRecord.build. One server
and one browser for the module (conftest.py), the tests in order."""
import io
import json
import math
import time
import zipfile

import numpy as np
import pytest

from pygard.store import Store

from .pages import app_log, open_page, pointer_to, telemetry, wait_until

CENTRE, ROM_R = (325.0, 275.0), 75.0


@pytest.fixture(scope="module")
def console(browser, app_server):
    page = open_page(browser, app_server, "console", size=(1400, 900))
    yield page
    assert page.errors == [], page.errors


def store_of(srv):
    """A second handle on the app's store (its own connection and file reads)."""
    return Store.open(srv.service.records.store.data_dir)


def drag_to(page, target, down=True):
    """Pull the handle to ``target`` with the pointer's spring and hold it there."""
    pointer_to(page, *target)
    if down:
        page.mouse.down()
    wait_until(lambda: math.dist(telemetry(page)["pos_mm"], target) < 4.0, 20,
               lambda: f"the handle reached {target} (it is at {telemetry(page)['pos_mm']})")
    time.sleep(0.2)
    if down:
        page.mouse.up()


def status(page, path):
    return page.evaluate(f"window.gard.status.{path}")


def test_a_patient_is_added_from_the_console(app_server, console, shots):
    console.get_by_label("Affected side").select_option("right")
    console.get_by_label("Affected limb").select_option("elbow")
    console.get_by_role("button", name="Add patient").click()
    console.wait_for_function("window.gard.status.records.patient !== null", timeout=20000)
    pid = status(console, "records.patient")
    row = console.get_by_role("table", name="Patients").get_by_role("row").filter(has_text=pid)
    row.wait_for(timeout=20000)
    assert "right" in row.inner_text() and "elbow" in row.inner_text()
    assert console.get_by_label("Patient", exact=True).input_value() == pid
    assert console.get_by_role("status", name="Store").inner_text() == f"patient {pid}: trials are kept"
    with store_of(app_server) as st:
        p = st.patient(pid)
    assert (p.affected_side, p.affected_limb) == ("right", "elbow")
    console.screenshot(path=str(shots / "console-patient-added.png"))


def test_the_recorded_rom_is_the_patients_rom_in_the_store(app_server, console):
    console.get_by_role("button", name="Home").click()
    console.wait_for_function("window.gard.status.words === 'ready'", timeout=60000)
    start = (CENTRE[0], CENTRE[1] - ROM_R)
    # the handle to where the path begins (the console's move command), then the patient traces
    console.evaluate("([x, y]) => window.gard.link.cmd('move_to', {x_mm: x, y_mm: y, speed_mm_s: 80})", list(start))
    # ROM: round the circle once and back to the start
    console.get_by_text("Range of motion", exact=True).click()      # open its panel
    console.get_by_role("button", name="Start ROM recording").click()
    console.wait_for_function("window.gard.status.rom.recording", timeout=30000)
    pointer_to(console, *telemetry(console)["pos_mm"])
    console.mouse.down()
    t_end = time.monotonic() + 60
    last = math.atan2(start[1] - CENTRE[1], start[0] - CENTRE[0])
    turned = 0.0
    while time.monotonic() < t_end and turned < 2 * math.pi - 0.5:
        p = telemetry(console)["pos_mm"]
        a = math.atan2(p[1] - CENTRE[1], p[0] - CENTRE[0])
        turned += (a - last + math.pi) % (2 * math.pi) - math.pi
        last = a
        pointer_to(console, CENTRE[0] + ROM_R * math.cos(a + 0.5), CENTRE[1] + ROM_R * math.sin(a + 0.5))
        time.sleep(0.03)
    drag_to(console, start, down=False)
    console.mouse.up()
    assert turned >= 2 * math.pi - 0.5, f"the handle went {turned:.1f} rad round; the app said: {app_log(app_server)}"
    console.get_by_role("button", name="Stop ROM recording").click()
    console.wait_for_function("window.gard.status.rom.preview", timeout=30000)
    console.get_by_role("button", name="Keep as patient's ROM").click()
    console.wait_for_function("window.gard.status.rom.kept", timeout=30000)
    ref = status(console, "rom.ref")
    pid = status(console, "records.patient")
    with store_of(app_server) as st:
        rec = st.map(ref[4:])
        source = st.trial(rec.source_trial_id)
        m = rec.build()
    assert rec.patient_id == pid and rec.kind == "rom" and source.activity == "rom_recording"
    assert source.end_reason == "completed" and source.telemetry_rows > 100
    # the traced circle's inside is the ROM, its outside is not
    assert m.permitted_at(*CENTRE) and m.permitted_at(CENTRE[0] + 0.6 * ROM_R, CENTRE[1])
    assert not m.permitted_at(CENTRE[0] + 2 * ROM_R, CENTRE[1])
    assert np.array_equal(m.to_mask(), app_server.service.rom.mrm.to_mask())   # what games use is what was kept


def test_a_plan_made_in_the_console_runs_and_its_trial_shows(app_server, browser, console, shots):
    console.get_by_label("Activity").select_option("breakout")
    console.get_by_label("Exercise level (1-10)").fill("1")
    console.get_by_label("Duration (s)").fill("8")
    console.get_by_role("button", name="Add exercise").click()
    console.get_by_label("Plan title").fill("week 1")
    console.get_by_role("button", name="Save plan").click()
    run = console.get_by_role("button", name="Run exercise 1")
    run.wait_for(timeout=20000)
    # the patient's screen first (opening a page is slow on a loaded machine: the game must not wait)
    patient = open_page(browser, app_server, "patient", size=(1200, 800))
    # the ROM was recorded in a session that follows no plan: the plan's exercises are a new session
    console.get_by_role("button", name="End session").click()
    console.wait_for_function("window.gard.status.records.session === null", timeout=20000)
    run.click()
    console.wait_for_function("(window.gard.status.game && window.gard.status.game.started) "
                              "|| document.getElementById('error').textContent", timeout=60000)
    assert console.get_by_role("alert", name="Last error").inner_text() == ""
    svc = app_server.service
    field = svc.run.setup.view["field"]
    x0, y0, w, h = field
    rom = svc.rom.mrm
    assert all(rom.permitted_at(x, y) for x in (x0, x0 + w) for y in (y0, y0 + h))   # the game inside the ROM
    trial = status(console, "recording.trial")
    patient.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    pointer_to(patient, *telemetry(patient)["pos_mm"])
    patient.mouse.down()
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and status(console, "recording") is not None:
        t = telemetry(patient)
        g = t["game"] or {}
        x = g["ball"][0] if g.get("ball") else (g.get("paddle") or t["pos_mm"])[0]
        pointer_to(patient, x, t["pos_mm"][1])
        time.sleep(0.03)
    patient.mouse.up()
    patient.close()
    table = console.get_by_role("table", name=f"Session {svc.records.session.id}")
    row = table.locator(f"tr[data-trial='{trial}']")
    row.wait_for(timeout=30000)
    cells = row.get_by_role("cell").all_inner_texts()
    head = table.get_by_role("columnheader").all_inner_texts()
    col = dict(zip(head, cells))
    assert col["activity"] == "breakout" and col["end"] == "completed" and col["map"].startswith("map:M-")
    assert col["peak speed (mm/s)"] != "—" and float(col["peak speed (mm/s)"]) > 5
    assert col["duration"] != "—" and col["assistance"] == "0"
    with store_of(app_server) as st:
        t = st.trial(trial)
        ev = st.events(trial)
    assert (t.exercise, t.activity, t.map_ref, t.end_reason) == (0, "breakout", svc.rom.ref, "completed")
    assert t.params["level"] == 1 and 790 <= t.telemetry_rows <= 1000   # 8 s of play at 100 Hz (and the pauses)
    assert ev[-1].kind == "duration_reached"
    outs = [e.data["success"] for e in ev if e.kind == "outcome"]
    assert col["attempts"] == (f"{sum(outs)}/{len(outs)}" if outs else "—")
    console.wait_for_function("document.getElementById('plan').textContent.includes('(1 done)')", timeout=20000)
    console.locator("#records").scroll_into_view_if_needed()
    console.screenshot(path=str(shots / "console-records.png"), full_page=True)


def test_the_progress_pdf_and_the_session_report_open(app_server, console, tmp_path, shots):
    from pypdf import PdfReader

    pid = status(console, "records.patient")
    with console.expect_download(timeout=120000) as dl:
        console.get_by_role("link", name="Progress report (PDF)").click()
    path = tmp_path / "progress.pdf"
    dl.value.save_as(path)
    assert dl.value.suggested_filename == f"progress-{pid}.pdf"
    text = "".join(p.extract_text() for p in PdfReader(path).pages)
    assert f"Progress report, patient {pid}" in text and "breakout" in text
    with console.context.expect_page(timeout=60000) as new:
        console.get_by_role("link", name="Session report").first.click()
    report = new.value
    report.wait_for_load_state()
    assert report.get_by_role("heading", level=1).inner_text() == f"Session report, patient {pid}"
    assert report.get_by_role("img").count() >= 2          # the paths and the speed profiles
    report.screenshot(path=str(shots / "session-report.png"), full_page=True)
    report.close()


def test_the_export_holds_the_patients_trials(app_server, console, tmp_path):
    pid = status(console, "records.patient")
    with console.expect_download(timeout=120000) as dl:
        console.get_by_role("link", name="Export (ZIP)").click()
    path = tmp_path / "export.zip"
    dl.value.save_as(path)
    with zipfile.ZipFile(path) as z, store_of(app_server) as st:
        trials = [t for s in st.sessions(pid) for t in st.trials(s.id)]
        assert json.loads(z.read("patient.json"))["id"] == pid
        assert sorted(t.activity for t in trials) == ["breakout", "rom_recording"]
        for t in trials:
            rows = np.loadtxt(io.BytesIO(z.read(f"telemetry/{t.id}.csv")), delimiter=",", skiprows=1, ndmin=2)
            assert len(rows) == t.telemetry_rows
        maps = json.loads(z.read("maps.json"))
        assert [m["kind"] for m in maps] == ["rom"] and json.loads(z.read("prescriptions.json"))[0]["title"] == "week 1"
        assert "duration_reached" in z.read("events.csv").decode()


def test_deleting_a_patient_asks_for_the_id_first(app_server, console, shots):
    pid = status(console, "records.patient")
    console.get_by_role("button", name="Delete patient…").click()
    confirm = console.get_by_role("group", name="Confirm deletion")
    assert confirm.is_visible()
    confirm.get_by_label("Type the patient id to confirm").fill("P-00000000")
    confirm.get_by_role("button", name="Erase patient").click()
    alert = console.get_by_role("alert", name="Last error")
    console.wait_for_function("document.getElementById('error').textContent.includes('confirm it by typing')",
                              timeout=20000)
    with store_of(app_server) as st:
        assert pid in [p.id for p in st.patients()]
    console.screenshot(path=str(shots / "console-delete-confirm.png"))
    confirm.get_by_label("Type the patient id to confirm").fill(pid)
    confirm.get_by_role("button", name="Erase patient").click()
    console.wait_for_function("window.gard.status.records.patient === null", timeout=30000)
    patients = console.get_by_role("table", name="Patients")
    console.wait_for_function(f"!document.getElementById('patients').textContent.includes('{pid}')", timeout=20000)
    assert pid not in patients.inner_text() and alert.inner_text() == ""
    with store_of(app_server) as st:
        assert pid not in [p.id for p in st.patients()] and st.check() == []
