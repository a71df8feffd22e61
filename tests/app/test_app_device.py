"""`gard app` on the emulated device, driven in Debian's chromium as a
therapist and a patient would: read by role and label, click, drag.

The oracles are what the app did not write for itself: the firmware's own
state and map (the EmulatedDevice behind the CAN bus: its C state machine
and the map memory its control loop restricts motion with), and the device's
answers over CANopen. One server and one browser for the whole module, so
the tests run in order on one device (homed by the first)."""
import json
import math
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from pygard.app.games.maze import ZONE_MM, solve

from .pages import app_log, firmware, open_page, pointer_to, telemetry, wait_until


@pytest.fixture(scope="module")
def console(browser, app_server):
    page = open_page(browser, app_server, "console")
    yield page
    assert page.errors == [], page.errors


def test_console_shows_the_state_in_words_and_homes(app_server, console, shots):
    state = console.get_by_role("status", name="Device state")
    # the emulated device boots at real time (calibrating, configuring the drives: the page
    # says each); past its boot it asks for homing, or is homing already
    wait_until(lambda: state.inner_text() in ("not homed: press Home", "homing…"), 30,
               lambda: f"the state in words after the boot: {state.inner_text()!r}")
    console.get_by_role("button", name="Home").click()
    wait_until(lambda: firmware(app_server).state == "ready", 40, "the device homed")
    console.wait_for_function("window.gard.status.words === 'ready'", timeout=30000)
    assert state.inner_text() == "ready" and firmware(app_server).homed
    assert console.get_by_role("button", name="E-STOP").is_visible()
    console.screenshot(path=str(shots / "console-ready.png"))


@pytest.mark.parametrize("mode", ["transparent", "aan_hard", "aan_soft", "powered", "guided"])
def test_each_mode_runs_from_the_console(app_server, console, mode):
    if mode == "aan_hard":
        console.get_by_label("Bundled map").select_option("circle")
        console.get_by_label("Band width (mm)").fill("6")
        console.get_by_role("button", name="Load map").click()
        console.wait_for_function("window.gard.status.map.name === 'circle'", timeout=20000)
    console.get_by_label("Mode", exact=True).select_option(mode)
    console.get_by_role("button", name="Run mode").click()
    wait_until(lambda: firmware(app_server).state == "running"
               and int(firmware(app_server).telemetry.state) == 5, 10, f"{mode} runs")
    console.wait_for_function(f"window.gard.status.words === 'running {mode.replace('_', ' ')}'", timeout=30000)
    assert app_server.service.latest.mode == mode
    assert console.get_by_role("alert", name="Last error").inner_text() == ""
    console.get_by_role("button", name="Halt").click()
    wait_until(lambda: firmware(app_server).state == "ready", 30, "halted")


def test_a_refused_parameter_is_explained_and_changes_nothing(app_server, console):
    console.get_by_label("Mode", exact=True).select_option("transparent")
    before = app_server.service.status["params"]["mass_kg"]
    console.get_by_label("Virtual mass (kg)").fill("-3")
    console.get_by_role("button", name="Apply parameters").click()
    alert = console.get_by_role("alert", name="Last error")
    console.wait_for_function("document.getElementById('error').textContent !== ''", timeout=30000)
    assert "virtual mass -3 kg refused by the device: too low" in alert.inner_text()
    assert "not changed" in alert.inner_text()
    assert app_server.service.status["params"]["mass_kg"] == before
    console.get_by_label("Mode", exact=True).select_option("powered")
    limit = app_server.service.status["limits"]["max_speed_mm_s"]
    console.get_by_label("Path speed (mm/s)").fill(str(limit + 40))
    console.get_by_role("button", name="Apply parameters").click()
    console.wait_for_function("document.getElementById('error').textContent.includes('path speed')", timeout=30000)
    assert f"the clinician limit is {limit} mm/s" in alert.inner_text()
    assert f"{limit:g} mm/s" in console.locator("#limits-hint").inner_text()



def live_view_frame(page):
    """The live view's frame on screen, as a Pillow image, with the telemetry
    set it drew and its scale (read in one go: the page may draw the next)."""
    import base64
    import io

    from PIL import Image

    f = page.evaluate("() => { const v = window.gard.view; return {t: v.drawn[0], s: v.s, ox: v.ox, oy: v.oy, "
                      "palette: v.palette, png: v.canvas.toDataURL('image/png')}; }")
    f["image"] = Image.open(io.BytesIO(base64.b64decode(f.pop("png").split(",", 1)[1]))).convert("RGB")
    return f


def drawn_near(frame, xy_px, colour, radius_px=3):
    """Is ``colour`` (#rrggbb) drawn within radius_px of the canvas pixel xy_px?"""
    want = tuple(int(colour[i:i + 2], 16) for i in (1, 3, 5))
    im, (u0, v0) = frame["image"], (int(round(xy_px[0])), int(round(xy_px[1])))
    for u in range(u0 - radius_px, u0 + radius_px + 1):
        for v in range(v0 - radius_px, v0 + radius_px + 1):
            if 0 <= u < im.width and 0 <= v < im.height and sum(abs(a - b) for a, b in zip(im.getpixel((u, v)), want)) < 60:
                return True
    return False


def pull(app_server, console, towards_mm, seconds):
    """Hold the pointer at towards_mm (the hand tool: a spring from it to the
    handle) for ``seconds``; the device's force magnitudes, and a frame of the
    live view taken while the handle was still on its way."""
    pointer_to(console, *towards_mm)
    console.mouse.down()
    forces, frame = [], None
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        s = app_server.service.latest
        forces.append(math.hypot(*s.force_n))
        if frame is None and 15.0 < math.dist(s.pos_mm, towards_mm) < 30.0:
            frame = live_view_frame(console)
        time.sleep(0.02)
    console.mouse.up()
    return forces, frame


def set_hand(console, k_n_per_mm, cap_n):
    console.get_by_label("Hand spring (N/mm)").fill(str(k_n_per_mm))
    console.get_by_label("Hand force cap (N)").fill(str(cap_n))
    console.get_by_role("button", name="Apply hand").click()
    console.wait_for_function(f"window.gard.status.hand.max_force_n === {cap_n} && "
                              f"window.gard.status.hand.k_n_per_mm === {k_n_per_mm}", timeout=20000)


def test_the_live_view_draws_the_trail_the_spring_and_the_force_and_the_hand_panel_caps_it(app_server, console, shots):
    """Transparent mode, the pointer pulling the handle: the frame on screen has
    the handle's trail behind it, the pointer's spring ahead of it and the force
    vector the device measured (2 mm per N) along the pull; the hand panel's
    cap (10 N) bounds the force the device's load cell measures, and the
    default (30 N) lets more through."""
    console.get_by_label("Bundled map").select_option("workspace")
    console.get_by_role("button", name="Load map").click()
    console.wait_for_function("window.gard.status.map.name === 'workspace'", timeout=20000)
    console.get_by_text("Hand (emulator)", exact=True).click()        # open its panel
    set_hand(console, 2, 10)
    console.get_by_label("Mode", exact=True).select_option("transparent")
    console.get_by_role("button", name="Run mode").click()
    wait_until(lambda: app_server.service.latest.mode == "transparent", 20, "transparent runs")
    console.get_by_label("hand (drag = patient's force)").check()
    x0, y0 = app_server.service.latest.pos_mm
    towards = (x0 + (60.0 if x0 < 325 else -60.0), y0)
    forces, frame = pull(app_server, console, towards, 2.5)
    assert frame is not None, "the handle was never on its way to the pointer"
    t, s, pal = frame["t"], frame["s"], frame["palette"]

    def px(x, y):
        return frame["ox"] + x * s, frame["oy"] - y * s
    hx, hy = px(*t["pos_mm"])
    qx, qy = px(*t["hand"]["pointer"])
    assert drawn_near(frame, (qx, qy), pal["spring"]), "the spring's end at the pointer"
    fx, fy = t["force_n"]
    assert math.hypot(fx, fy) > 5, t
    tip = (hx + 0.75 * fx * 2 * s, hy - 0.75 * fy * 2 * s)          # 3/4 along the force vector
    assert drawn_near(frame, tip, pal["force"]), f"the force vector {t['force_n']} N at {tip}"
    behind = px(x0 + 0.5 * (t["pos_mm"][0] - x0), y0)               # half-way along the way the handle came
    assert math.dist(behind, (hx, hy)) > 12, "the handle has not moved far enough to leave a trail"
    assert drawn_near(frame, behind, pal["trail"]), "the trail behind the handle"
    frame["image"].save(shots / "console-live-view.png")
    # the cap: what the load cell measured stays at the hand's 10 N (its noise aside)
    assert 8.0 < max(forces) < 11.5, f"max force {max(forces):.1f} N with a 10 N cap"
    set_hand(console, 0.4, 30)
    x1, y1 = app_server.service.latest.pos_mm
    forces, _ = pull(app_server, console, (x1 - (towards[0] - x0), y1), 1.5)
    assert max(forces) > 13.0, f"max force {max(forces):.1f} N with the 30 N cap at 60 mm"
    console.get_by_role("button", name="Halt").click()
    wait_until(lambda: firmware(app_server).state == "ready", 30, "halted")

def start_game(console, name, level=1, options=()):
    """Start a game from the console; ``options`` (label, value) pairs of the game's own options."""
    console.get_by_label("Game", exact=True).select_option(name)
    console.get_by_label("Difficulty (1-10)").fill(str(level))
    for label, value in options:
        console.get_by_label(label).fill(str(value))
    console.get_by_role("button", name="Start game").click()
    console.wait_for_function("window.gard.status.game && window.gard.status.game.started", timeout=40000)


def test_breakout_played_with_the_pointer_scores(app_server, browser, console, shots):
    # the next tests edit the map and press the e-stop while this game runs: on a loaded machine
    # they may come a minute later, so the game must not end by itself (lost balls, its length)
    start_game(console, "breakout", level=1,
               options=[("balls before the game ends", 1000), ("game length, device seconds", 3600)])
    patient = open_page(browser, app_server, "patient", size=(1200, 800))
    patient.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    t = telemetry(patient)
    pointer_to(patient, *t["pos_mm"])
    patient.mouse.down()
    t_end = time.monotonic() + 60
    g = t["game"]
    while time.monotonic() < t_end and not (g["hits"] >= 1 and g["score"] > 0):
        t = telemetry(patient)
        g = t["game"]
        x = g["ball"][0] if g["ball"] else g["paddle"][0]
        pointer_to(patient, x, t["pos_mm"][1])
        time.sleep(0.03)
    patient.screenshot(path=str(shots / "patient-breakout.png"))
    patient.mouse.up()
    assert g["hits"] >= 1, f"the paddle never met the ball: {g['hits']} hits, {g['misses']} misses"
    assert g["score"] > 0 and int(patient.get_by_label("Score").inner_text()) > 0
    assert patient.get_by_role("button").all_inner_texts() == ["Pause"]
    console.screenshot(path=str(shots / "console-breakout.png"))
    patient.close()


def test_a_map_edit_during_play_reaches_the_device(app_server, console):
    """Erase a rectangle on the console's live view while Breakout runs: the
    firmware's map (its control loop's memory) loses it, the game goes on."""
    fw = firmware(app_server)
    assert fw.state == "running", (fw.faults, app_log(app_server))
    gen0 = app_server.service.status["map"]["generation"]
    x0, y0, w, h = app_server.service.run.setup.view["field"]
    a, b = (x0 + 0.05 * w, y0 + 0.6 * h), (x0 + 0.2 * w, y0 + 0.75 * h)
    centre = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    assert fw.controller.map.permitted_at(*centre)
    console.get_by_label("erase rectangle").check()
    pointer_to(console, *a)
    console.mouse.down()
    pointer_to(console, *b)
    console.mouse.up()
    wait_until(lambda: not fw.controller.map.permitted_at(*centre), 30, "the erased rectangle reached the firmware")
    console.get_by_label("hand (drag = patient's force)").check()
    wait_until(lambda: app_server.service.status["map"]["generation"] > gen0, 5, "map generation advanced")
    assert fw.state == "running" and app_server.service.run.started, app_log(app_server)
    assert not app_server.service.current.mrm.permitted_at(*centre)  # the app's mirror agrees


def test_the_e_stop_on_the_page_stops_the_device(app_server, console, shots):
    fw = firmware(app_server)
    assert fw.state == "running", (fw.faults, app_log(app_server))
    console.get_by_role("button", name="E-STOP").click()
    wait_until(lambda: fw.state == "protective_stop", 5, "protective stop")
    assert "external" in fw.faults
    console.wait_for_function("window.gard.status.words.startsWith('stopped')", timeout=15000)
    assert "e-stop" in console.get_by_role("status", name="Device state").inner_text()
    console.screenshot(path=str(shots / "console-estop.png"))
    p0 = app_server.service.latest.pos_mm
    time.sleep(0.5)
    assert np.allclose(app_server.service.latest.pos_mm, p0, atol=0.05)  # nothing moves until reset
    console.get_by_role("button", name="Stop game").click()
    console.get_by_role("button", name="Reset fault").click()
    wait_until(lambda: fw.state == "ready", 30, "reset to ready")


def test_the_patient_screen_cannot_change_modes_maps_limits_or_games(app_server, browser):
    patient = open_page(browser, app_server, "patient")
    fw = firmware(app_server)
    state0, gen0 = fw.state, app_server.service.status["map"]["generation"]
    for cmd, args in (("run", {"mode": "powered"}), ("map_load", {"source": "bundled", "name": "circle"}),
                      ("limits", {"limits": {"max_speed_mm_s": 10}}), ("game_start", {"name": "maze"}),
                      ("params", {"params": {"mass_kg": 1}}), ("estop", {}), ("home", {})):
        err = patient.evaluate("([c, a]) => window.gard.link.cmd(c, a).then(() => 'accepted', e => e.message)",
                               [cmd, args])
        assert err.startswith("the patient screen may not"), (cmd, err)
    assert fw.state == state0 and app_server.service.status["map"]["generation"] == gen0
    assert app_server.service.status["limits"]["max_speed_mm_s"] != 10
    patient.close()
    # the pages and the stream need the right token
    url = app_server.url
    for path, code in ((f"/console?token={app_server.access.patient}", 403), ("/console", 403),
                       ("/patient?token=wrong", 403), (f"/api/map.png?token={app_server.access.patient}", 200),
                       (f"/api/rom.png?token={app_server.access.patient}", 403)):
        try:
            got = urllib.request.urlopen(url + path).status
        except urllib.error.HTTPError as e:
            got = e.code
        assert got == code, path
    import websockets.sync.client as wsc
    from websockets.exceptions import InvalidStatus

    ws_url = url.replace("http", "ws")
    for q, headers in ((f"role=therapist&token={app_server.access.patient}", {}),
                       (f"role=therapist&token={app_server.access.therapist}", {"Origin": "http://evil.example"})):
        with pytest.raises(InvalidStatus):
            wsc.connect(f"{ws_url}/ws?{q}", additional_headers=headers).close()


def test_a_png_that_is_not_an_image_is_refused_and_the_map_kept(app_server):
    gen0 = app_server.service.status["map"]["generation"]
    req = urllib.request.Request(f"{app_server.url}/api/map/png?token={app_server.access.therapist}&res_mm=1",
                                 data=b"not a png", method="POST")
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req)
    body = json.loads(e.value.read())
    assert e.value.code == 400 and "the file is not a PNG" in body["error"]
    assert app_server.service.status["map"]["generation"] == gen0


def test_maze_is_completed_with_the_pointer_and_the_wall_holds(app_server, browser, console, shots):
    start_game(console, "maze", level=1)
    fw = firmware(app_server)
    patient = open_page(browser, app_server, "patient", size=(1200, 800))
    patient.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    g = telemetry(patient)["game"]
    pitch = g["pitch_mm"]
    x0, y0 = g["origin"]
    cx, cy = x0 + g["corridor_mm"] / 2, y0 + g["corridor_mm"] / 2   # the start cell (0, 0)
    pointer_to(patient, *telemetry(patient)["pos_mm"])
    patient.mouse.down()
    # push hard through the outer wall, left of the start cell, for 1.5 s
    pointer_to(patient, cx - 60, cy)
    t_end = time.monotonic() + 1.5
    worst = 0.0
    while time.monotonic() < t_end:
        worst = max(worst, x0 - telemetry(patient)["pos_mm"][0])
        time.sleep(0.02)
    assert telemetry(patient)["force_n"][0] < -5       # the hand did push
    assert worst <= ZONE_MM + 0.5, f"{worst:.2f} mm into the wall"
    links = [((a, b), (c, d)) for a, b, c, d in g["links"]]
    cells = solve(links, tuple(g["start"]), tuple(g["goal"]))
    for c, r in cells[1:]:
        wx, wy = x0 + c * pitch + g["corridor_mm"] / 2, y0 + r * pitch + g["corridor_mm"] / 2
        pointer_to(patient, wx, wy)
        wait_until(lambda: math.dist(telemetry(patient)["pos_mm"], (wx, wy)) < 5
                   or telemetry(patient)["game"]["levels_done"] >= 1, 15,
                   lambda: f"the handle reached cell {(c, r)}; the app said: {app_log(app_server)}")
    patient.wait_for_function("window.gard.telemetry.game.levels_done >= 1", timeout=15000)
    patient.screenshot(path=str(shots / "patient-maze.png"))
    patient.mouse.up()
    g = telemetry(patient)["game"]
    assert g["max_breach_mm"] <= ZONE_MM + 0.5 and g["goal"] != list(cells[-1])   # a new level, a new goal
    # the level change went to the device as live edits: its map is the app's
    wait_until(lambda: np.array_equal(fw.controller.map.to_mask(), app_server.service.current.mrm.to_mask()),
               10, "the firmware's map equals the next level")
    assert fw.state == "running"
    patient.close()
    console.get_by_role("button", name="Stop game").click()
    wait_until(lambda: fw.state == "ready", 30, "stopped")


def test_closing_the_last_tab_halts_the_device(app_server, browser, console):
    fw = firmware(app_server)
    console.get_by_label("Mode", exact=True).select_option("transparent")
    console.get_by_role("button", name="Run mode").click()
    wait_until(lambda: fw.state == "running", 30, "running")
    console.close()
    wait_until(lambda: fw.state == "ready", 10, "the device halted when the page closed")
    assert fw.faults == []          # a halt, not a fault


def test_a_lost_network_halts_the_device(app_server, browser):
    fw = firmware(app_server)
    ctx = browser.new_context()
    page = ctx.new_page()
    page.goto(f"{app_server.url}/console?token={app_server.access.therapist}")
    page.wait_for_function("window.gard && window.gard.status !== null", timeout=20000)
    page.get_by_label("Mode", exact=True).select_option("transparent")
    page.get_by_role("button", name="Run mode").click()
    wait_until(lambda: fw.state == "running", 30, "running")
    ctx.set_offline(True)
    wait_until(lambda: fw.state == "ready", 10, "the device halted when the page went offline")
    ctx.close()


def test_a_killed_server_stops_the_device(app_server, browser):
    """What the device sees of a killed app: the PC heartbeat and every frame
    stop, no command comes. The firmware's heartbeat watch (0x1016, set by the
    app) ends the running mode in a protective stop."""
    fw = firmware(app_server)
    page = open_page(browser, app_server, "console")
    page.get_by_label("Mode", exact=True).select_option("transparent")
    page.get_by_role("button", name="Run mode").click()
    wait_until(lambda: fw.state == "running", 30, "running")
    svc = app_server.service
    svc.loop.call_soon_threadsafe(svc._watch_task.cancel)   # the whole process is gone:
    svc.link.abandon()                                       # no presence halt, no heartbeat
    wait_until(lambda: fw.state == "protective_stop", 15, "protective stop on the lost heartbeat")
    assert "host_link" in fw.faults
    page.close()
