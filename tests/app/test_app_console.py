"""The console's features a therapist checks before a patient uses them,
driven in Debian's chromium on the emulated device: the clinician limits,
an equation and a PNG loaded from the page (and their refusals), freehand
paint and erase on the live view, center-out reaching inside the patient's
ROM with a scripted hand, automatic adaptation from the success rate, and
the patient screen's pause.

Oracles the app did not write for itself: the device's answers through the
device client (``pygard.device.GardDevice`` over CANopen: its state, its
limits, its map's generation and the CRC-32 of the map it committed), maps
built here from numpy functions and Pillow images (not the page's equation
parser or the app's library), the firmware's own map memory behind the bus
(CANopen has no object that reads a map back, so the cells an edit changed
are read there), the ROM circle the test itself gave, and the store read
back through a second handle. One server and one browser for the module
(conftest.py), the tests in order on one device (homed by the first)."""
import io
import math
import time
import zlib

import numpy as np
import pytest
from PIL import Image, ImageDraw

from pygard import maps
from pygard.device import encode_map
from pygard.store import Store

from .pages import app_log, firmware, open_page, pointer_to, stroke, telemetry, wait_until

ROM_CENTRE, ROM_R = (250.0, 240.0), 90.0     # the patient's ROM: a circle, kept in the store below
DISC = ((325.0, 275.0), 60.0)                  # the equation's area


@pytest.fixture(scope="module")
def console(browser, app_server):
    page = open_page(browser, app_server, "console", size=(1400, 900))
    yield page
    assert page.errors == [], page.errors


def device(srv, fn, *args):
    """Ask the device through the app's own device client (its worker thread,
    in turn with the app's calls: one SDO transfer at a time)."""
    dev = srv.service.link.dev
    return srv.service.link.call(lambda: fn(dev, *args)).result(timeout=20)


def error_text(page):
    return page.get_by_role("alert", name="Last error").inner_text()


def wait_error(page, part):
    page.wait_for_function(f"document.getElementById('error').textContent.includes({part!r})", timeout=30000)
    return error_text(page)


def crc_of(mrm):
    return zlib.crc32(encode_map(mrm))


def test_home(app_server, console):
    console.get_by_role("button", name="Home").click()
    wait_until(lambda: device(app_server, lambda d: d.state) == "ready", 60, "the device homed")
    console.wait_for_function("window.gard.status.words === 'ready'", timeout=30000)


def test_clinician_limits_refused_with_the_reason_and_accepted_on_the_device(app_server, console, shots):
    console.get_by_text("Clinician limits", exact=True).click()       # open its panel
    speed = console.get_by_label("Max speed (mm/s)")
    speed.wait_for(timeout=10000)
    before = device(app_server, lambda d: d.get_limit("max_speed_mm_s"))
    own = device(app_server, lambda d: d.device_limits()["max_speed_mm_s"])
    assert float(speed.input_value()) == pytest.approx(before)
    # above the device's own limit: refused, the reason shown, the device's limit not clamped to its maximum
    speed.fill(str(own + 50))
    console.get_by_role("button", name="Apply limits").click()
    msg = wait_error(console, "max speed")
    assert f"max speed {own + 50:g} mm/s refused: above the device's own limit" in msg, msg
    assert "the limit was not changed" in msg and f"device limit {own:g} mm/s" in msg, msg
    assert device(app_server, lambda d: d.get_limit("max_speed_mm_s")) == pytest.approx(before)
    # a negative force: refused too, nothing changed
    force = console.get_by_label("Max hand force (N)")
    force0 = device(app_server, lambda d: d.get_limit("max_force_n"))
    speed.fill(str(before))
    force.fill("-5")
    console.get_by_role("button", name="Apply limits").click()
    msg = wait_error(console, "max hand force")
    assert "max hand force -5 N refused" in msg and "not changed" in msg, msg
    assert device(app_server, lambda d: d.get_limit("max_force_n")) == pytest.approx(force0)
    # inside the limits: accepted and on the device, shown under the mode form
    inside = round(before * 0.6)
    force.fill(str(force0))
    speed.fill(str(inside))
    console.get_by_role("button", name="Apply limits").click()
    wait_until(lambda: device(app_server, lambda d: d.get_limit("max_speed_mm_s")) == pytest.approx(inside), 20,
               lambda: f"the device's max speed became {inside} (the page said {error_text(console)!r})")
    assert error_text(console) == ""
    console.wait_for_function(f"document.getElementById('limits-hint').textContent.includes('speed ≤ {inside} mm/s')",
                              timeout=20000)
    console.screenshot(path=str(shots / "console-limits.png"))
    # and a path speed above the new limit is refused with it (the mode form)
    console.get_by_label("Mode", exact=True).select_option("powered")
    console.get_by_label("Path speed (mm/s)").fill(str(inside + 10))
    console.get_by_role("button", name="Apply parameters").click()
    msg = wait_error(console, "path speed")
    assert f"the clinician limit is {inside}" in msg and "not changed" in msg, msg
    speed.fill(str(before))
    console.get_by_role("button", name="Apply limits").click()
    wait_until(lambda: device(app_server, lambda d: d.get_limit("max_speed_mm_s")) == pytest.approx(before), 20,
               "the limit restored")


def test_an_equation_loaded_from_the_page_is_the_devices_map(app_server, console, shots):
    (cx, cy), r = DISC
    grid = app_server.service.grid
    gen0 = device(app_server, lambda d: d.map_info()["generation"])
    console.get_by_label("Equation", exact=True).fill(f"(x-{cx:g})**2 + (y-{cy:g})**2 - {r:g}**2")
    console.get_by_label("Equation is").select_option("area")
    console.get_by_role("button", name="Load equation").click()
    console.wait_for_function("window.gard.status.map.name.startsWith('area:')", timeout=30000)
    assert error_text(console) == ""
    assert console.get_by_role("status", name="Current map").inner_text().startswith("area: (x-325)")
    # the device committed exactly the disc numpy makes (its CRC through the device client)
    want = maps.from_area(lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 - r ** 2, grid.extent, grid.res_mm)
    info = device(app_server, lambda d: d.map_info())
    assert info["crc"] == crc_of(want) and info["generation"] > gen0
    console.screenshot(path=str(shots / "console-equation.png"))


@pytest.mark.parametrize("text, says", [
    ("x**2 + y**", "equation: column 10: syntax error"),                  # not an expression
    ("__import__('os').system('true')", "attribute access is not allowed"),  # code: never evaluated
    ("(x-2000)**2 + (y-2000)**2 - 10**2", "permits no cell"),  # nothing inside the workspace
])
def test_a_bad_equation_is_explained_and_the_device_keeps_its_map(app_server, console, text, says):
    info0 = device(app_server, lambda d: d.map_info())
    name0 = console.get_by_role("status", name="Current map").inner_text()
    console.get_by_label("Equation", exact=True).fill(text)
    console.get_by_label("Equation is").select_option("area")
    console.get_by_role("button", name="Load equation").click()
    msg = wait_error(console, says)
    assert msg.strip(), "no message on the page"
    assert device(app_server, lambda d: d.map_info()) == info0
    assert console.get_by_role("status", name="Current map").inner_text() == name0


def png_bytes(size_px, disc_px, fmt="PNG"):
    """A white image with a black disc (dark = permitted), made with Pillow."""
    im = Image.new("L", size_px, 255)
    (u, v), rad = disc_px
    ImageDraw.Draw(im).ellipse((u - rad, v - rad, u + rad, v + rad), fill=0)
    buf = io.BytesIO()
    im.save(buf, fmt)
    return buf.getvalue()


def test_a_png_loaded_from_the_page_is_the_devices_map(app_server, console, shots):
    # 300 x 250 px at 2 mm a pixel: the disc at pixel (100, 75) is at x = 200 mm, y = (250 - 75) * 2 = 350 mm
    data = png_bytes((300, 250), ((100, 75), 30))
    gen0 = device(app_server, lambda d: d.map_info()["generation"])
    console.get_by_label("PNG map").set_input_files(files=[{"name": "disc.png", "mimeType": "image/png",
                                                            "buffer": data}])
    console.get_by_label("PNG pixel size (mm)").fill("2")
    console.get_by_role("button", name="Load PNG").click()
    console.wait_for_function("window.gard.status.map.name === 'png'", timeout=30000)
    assert error_text(console) == ""
    info = device(app_server, lambda d: d.map_info())
    assert info["generation"] > gen0 and info["crc"] == crc_of(app_server.service.current.mrm)
    fw_map = firmware(app_server).controller.map
    assert fw_map.permitted_at(200.0, 350.0) and fw_map.permitted_at(200.0 + 50, 350.0)
    assert not fw_map.permitted_at(200.0 + 70, 350.0) and not fw_map.permitted_at(325.0, 275.0)
    console.screenshot(path=str(shots / "console-png.png"))


@pytest.mark.parametrize("name, data, says", [
    ("notes.png", b"these are not the pixels you are looking for", "not a PNG"),
    ("photo.png", None, "not a PNG"),          # a JPEG under a .png name
    ("empty.png", b"", "no data"),
])
def test_a_file_that_is_not_a_png_is_explained_and_the_device_keeps_its_map(app_server, console, name, data, says):
    if data is None:
        data = png_bytes((120, 120), ((60, 60), 30), fmt="JPEG")
    info0 = device(app_server, lambda d: d.map_info())
    console.get_by_label("PNG map").set_input_files(files=[{"name": name, "mimeType": "image/png", "buffer": data}])
    console.get_by_role("button", name="Load PNG").click()
    msg = wait_error(console, says)
    assert msg.startswith("PNG"), msg
    assert device(app_server, lambda d: d.map_info()) == info0
    assert console.get_by_role("status", name="Current map").inner_text() == "png"


def test_freehand_paint_and_erase_reach_the_device(app_server, console, shots):
    fw = firmware(app_server)
    svc = app_server.service
    # the equation's disc again: a map with both permitted and forbidden cells where the strokes go
    (cx, cy), r = DISC
    console.get_by_label("Equation", exact=True).fill(f"(x-{cx:g})**2 + (y-{cy:g})**2 - {r:g}**2")
    console.get_by_label("Equation is").select_option("area")
    console.get_by_role("button", name="Load equation").click()
    console.wait_for_function("window.gard.status.map.name.startsWith('area:')", timeout=30000)
    console.get_by_label("Stroke width (mm)").fill("8")
    # paint: a curved stroke outside the disc, in 20 pointer moves
    paint = [(430 + 40 * math.sin(k / 19 * math.pi), 180 + 6 * k) for k in range(20)]
    on_paint = [paint[5], paint[10], paint[15]]
    assert not any(fw.controller.map.permitted_at(*p) for p in on_paint)
    gen0 = device(app_server, lambda d: d.map_info()["generation"])
    console.get_by_label("paint area").check()
    stroke(console, paint)
    wait_until(lambda: all(fw.controller.map.permitted_at(*p) for p in on_paint), 30,
               lambda: f"the painted stroke reached the firmware's map; the app said: {app_log(app_server)}")
    gen1 = device(app_server, lambda d: d.map_info()["generation"])
    assert gen1 > gen0
    # its width: 8 mm, so 3 mm beside the stroke is painted, 7 mm beside it is not
    x, y = paint[10]
    assert fw.controller.map.permitted_at(x + 3, y) and not fw.controller.map.permitted_at(x + 7, y)
    # erase: a stroke across the disc's centre
    erase = [(cx - 50 + 5 * k, cy + 0.3 * k) for k in range(21)]
    console.get_by_label("erase area").check()
    stroke(console, erase)
    wait_until(lambda: not fw.controller.map.permitted_at(cx, cy + 3), 30,
               lambda: f"the erased stroke reached the firmware's map; the app said: {app_log(app_server)}")
    assert device(app_server, lambda d: d.map_info()["generation"]) > gen1
    assert fw.controller.map.permitted_at(cx, cy + 20) and fw.controller.map.permitted_at(*paint[10])
    # the app's mirror (what the page draws, what a trial keeps) is the firmware's map
    wait_until(lambda: np.array_equal(fw.controller.map.to_mask(), svc.current.mrm.to_mask()), 10,
               "the app's mirror equals the firmware's map")
    # a stroke begun while the last one's edit was on its way to the device: no error on the page
    assert console.errors == [], console.errors
    console.get_by_label("hand (drag = patient's force)").check()
    time.sleep(0.5)   # the map image redrawn
    console.screenshot(path=str(shots / "console-paint-erase.png"))


def store_of(srv):
    return Store.open(srv.service.records.store.data_dir)


def test_a_patient_with_a_rom(app_server, console):
    """A patient added on the page whose ROM (a circle) is in the store: the
    console loads it when the patient is chosen."""
    console.get_by_label("Affected side").select_option("left")
    console.get_by_role("button", name="Add patient").click()
    console.wait_for_function("window.gard.status.records.patient !== null", timeout=20000)
    pid = console.evaluate("window.gard.status.records.patient")
    grid = app_server.service.grid
    a = np.linspace(0, 2 * math.pi, 73)
    ring = np.c_[ROM_CENTRE[0] + ROM_R * np.cos(a), ROM_CENTRE[1] + ROM_R * np.sin(a)]
    with store_of(app_server) as st:
        st.add_map(pid, "rom", ring, res_mm=grid.res_mm, extent_mm=list(grid.extent), label="test circle")
    sel = console.get_by_label("Patient", exact=True)
    sel.select_option("")
    console.wait_for_function("window.gard.status.records.patient === null", timeout=20000)
    sel.select_option(pid)
    console.wait_for_function("window.gard.status.rom.kept", timeout=20000)


def start_game(console, name, level, adapt, options=(), mode=None):
    console.get_by_label("Game", exact=True).select_option(name)
    if mode is not None:
        console.get_by_label("Game mode").select_option(mode)
    console.get_by_label("Difficulty (1-10)").fill(str(level))
    console.get_by_label("Adapt difficulty automatically").set_checked(adapt)
    for label, value in options:
        console.get_by_label(label).fill(str(value))
    console.get_by_role("button", name="Start game").click()
    console.wait_for_function("(window.gard.status.game && window.gard.status.game.started) "
                              "|| document.getElementById('error').textContent", timeout=60000)
    assert error_text(console) == ""
    return console.evaluate("window.gard.status.recording.trial")


def events_of(srv, trial):
    with store_of(srv) as st:
        return st.events(trial)


def stop_game(app_server, console):
    console.get_by_role("button", name="Stop game").click()
    wait_until(lambda: device(app_server, lambda d: d.state) == "ready", 30, "the game stopped")
    console.wait_for_function("window.gard.status.recording === null", timeout=30000)


def test_center_out_reaching_inside_the_rom_with_a_scripted_hand(app_server, browser, console, shots):
    trial = start_game(console, "reaching", level=1, adapt=True)
    patient = open_page(browser, app_server, "patient", size=(1200, 800))
    patient.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    g = telemetry(patient)["game"]
    # every target, at its size, is inside the ROM circle the patient was given, and not all at one place
    for tx, ty in g["targets"]:
        assert math.dist((tx, ty), ROM_CENTRE) + g["target_r_mm"] <= ROM_R + 0.5, (tx, ty)
        assert app_server.service.rom.mrm.permitted_at(tx, ty)
    assert len(g["targets"]) == 8 and len({(round(x), round(y)) for x, y in g["targets"]}) == 8
    assert math.dist(g["centre"], ROM_CENTRE) < 5
    # the hand: the pointer on whatever the game shows (centre, target, centre...), until 6 reaches
    pointer_to(patient, *telemetry(patient)["pos_mm"])
    patient.mouse.down()
    t_end = time.monotonic() + 120
    shot = False
    while time.monotonic() < t_end and g["done_targets"] < 6:
        g = telemetry(patient)["game"]
        pointer_to(patient, *g["goal"])
        if not shot and g["phase"] == "reach" and g["holding"]:
            patient.screenshot(path=str(shots / "patient-reaching.png"))
            shot = True
        time.sleep(0.05)
    patient.mouse.up()
    assert g["done_targets"] >= 6, f"{g['done_targets']} reaches in 2 minutes; the app said: {app_log(app_server)}"
    assert g["score"] >= 5 and int(patient.get_by_label("Score").inner_text()) >= 5
    # 6 reaches, at least 80 % of them held: one level harder, the targets smaller, logged in the trial
    console.wait_for_function("document.getElementById('game-state').textContent.includes('level 2')", timeout=20000)
    assert "(adapting)" in console.get_by_role("status", name="Game status").inner_text()
    console.screenshot(path=str(shots / "console-reaching.png"))
    patient.close()
    stop_game(app_server, console)
    ev = events_of(app_server, trial)
    reaches = [e for e in ev if e.kind == "outcome"]
    adapt = [e for e in ev if e.kind == "adapt"]
    assert len(reaches) >= 6 and sum(e.data["success"] for e in reaches[:6]) >= 5
    assert adapt and (adapt[0].data["from"], adapt[0].data["to"]) == (1, 2), [(e.kind, e.data) for e in ev]
    assert adapt[0].data["success_rate"] >= 0.8
    assert adapt[0].t_s >= reaches[5].t_s       # after the 6th outcome, not before
    assert all(e.data["movement_time_s"] > 0 and e.data["path_ratio"] > 0.5 for e in reaches[:6] if e.data["success"])



def test_reaching_in_aan_soft_keeps_the_hand_inside_the_rom(app_server, browser, console):
    """Reaching in AAN soft: the patient's ROM is the wall. The pointer aims
    at each target and, once, far outside the ROM: the targets are reached,
    the handle enters the ROM's spring zone and never crosses it (the
    device's positions against the ROM circle the test gave)."""
    trial = start_game(console, "reaching", level=1, adapt=False, mode="aan_soft")
    wait_until(lambda: app_server.service.latest.mode == "aan_soft", 20, "the game runs in AAN soft")
    patient = open_page(browser, app_server, "patient", size=(1200, 800))
    patient.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    pointer_to(patient, *telemetry(patient)["pos_mm"])
    patient.mouse.down()
    worst = 0.0
    g = telemetry(patient)["game"]
    t_end = time.monotonic() + 90
    overshoot_done = False
    while time.monotonic() < t_end and g["done_targets"] < 3:
        g = telemetry(patient)["game"]
        goal = g["goal"]
        if not overshoot_done and g["phase"] == "reach":
            # aim 60 mm beyond the target, out of the ROM: the wall holds the hand in
            far = (ROM_CENTRE[0] + (goal[0] - ROM_CENTRE[0]) * 2.2, ROM_CENTRE[1] + (goal[1] - ROM_CENTRE[1]) * 2.2)
            pointer_to(patient, *far)
            t_far = time.monotonic() + 3
            while time.monotonic() < t_far:
                worst = max(worst, math.dist(app_server.service.latest.pos_mm, ROM_CENTRE))
                time.sleep(0.02)
            overshoot_done = True
        pointer_to(patient, *goal)
        worst = max(worst, math.dist(app_server.service.latest.pos_mm, ROM_CENTRE))
        time.sleep(0.05)
    patient.mouse.up()
    patient.close()
    assert g["done_targets"] >= 3, f"{g['done_targets']} reaches in 90 s; the app said: {app_log(app_server)}"
    # AAN soft: the ROM's wall is its spring zone (the device's zone width), pushed into, never crossed
    zone = device(app_server, lambda d: d.get_param("zone_mm"))
    assert worst <= ROM_R + zone + 0.5, f"the handle was {worst - ROM_R:.1f} mm outside the ROM ({zone:g} mm zone)"
    assert worst > ROM_R, "the pull out of the ROM never reached its wall"
    stop_game(app_server, console)
    with store_of(app_server) as st:
        assert st.trial(trial).mode == "aan_soft"

def test_a_run_of_misses_makes_the_game_easier_and_is_logged(app_server, console):
    """Level 10 (2 s to reach a target) with nobody's hand on the handle:
    every reach times out; after 6 misses the game is one level easier."""
    trial = start_game(console, "reaching", level=10, adapt=True)
    console.wait_for_function("document.getElementById('game-state').textContent.includes('level 9')", timeout=90000)
    assert "(adapting)" in console.get_by_role("status", name="Game status").inner_text()
    assert any("difficulty 10 → 9" in t for t in console.locator("#log li").all_inner_texts())
    stop_game(app_server, console)
    ev = events_of(app_server, trial)
    misses = [e for e in ev if e.kind == "outcome"]
    adapt = [e for e in ev if e.kind == "adapt"]
    assert len(misses) >= 6 and not any(e.data["success"] for e in misses[:6])
    assert (adapt[0].data["from"], adapt[0].data["to"], adapt[0].data["success_rate"]) == (10, 9, 0.0)
    with store_of(app_server) as st:
        assert st.trial(trial).params["adapt"] is True


def test_the_patient_screens_pause_halts_the_device_and_changes_nothing_else(app_server, browser, console, shots):
    start_game(console, "breakout", level=1, adapt=False,
               options=[("balls before the game ends", 1000), ("game length, device seconds", 3600)])
    wait_until(lambda: device(app_server, lambda d: d.state) == "running", 20, "the game runs")
    gen0 = device(app_server, lambda d: d.map_info()["generation"])
    patient = open_page(browser, app_server, "patient", size=(1200, 800))
    patient.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    patient.get_by_role("button", name="Pause").click()
    wait_until(lambda: device(app_server, lambda d: d.state) == "ready", 15, "the device halted on Pause")
    assert device(app_server, lambda d: d.faults) == []                   # a halt, not a fault
    patient.wait_for_function("document.getElementById('message').textContent === 'Paused'", timeout=15000)
    assert patient.get_by_role("button").all_inner_texts() == ["Resume"]
    console.wait_for_function("document.getElementById('game-state').textContent.endsWith('paused')", timeout=15000)
    patient.screenshot(path=str(shots / "patient-paused.png"))
    # paused, the patient screen still may not run a mode, load a map or start another game
    for cmd, args in (("run", {"mode": "powered"}), ("map_load", {"source": "bundled", "name": "circle"}),
                      ("game_start", {"name": "maze"}), ("limits", {"limits": {"max_speed_mm_s": 10}})):
        err = patient.evaluate("([c, a]) => window.gard.link.cmd(c, a).then(() => 'accepted', e => e.message)",
                               [cmd, args])
        assert err.startswith("the patient screen may not"), (cmd, err)
    assert device(app_server, lambda d: d.state) == "ready"
    assert device(app_server, lambda d: d.map_info()["generation"]) == gen0
    assert console.evaluate("window.gard.status.game.name") == "breakout"
    # Resume on the patient screen: the same game, running again
    patient.get_by_role("button", name="Resume").click()
    wait_until(lambda: device(app_server, lambda d: d.state) == "running", 20, "the device runs again on Resume")
    patient.wait_for_function("document.getElementById('message').textContent === 'Breakout'", timeout=15000)
    patient.close()
    stop_game(app_server, console)
