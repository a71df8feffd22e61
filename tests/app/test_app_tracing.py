"""A trajectory drawn with the mouse on the console's live view, in Debian's
chromium: it reaches the firmware's map as a band (a live edit), becomes a
map of its own (*New map from last stroke*), and path tracing follows it to
its end with the pointer as the patient's hand, inside the rail.

Oracles the app did not write: the firmware's own map memory behind the CAN
bus (``permitted_at``) and the handle's position in the device's telemetry."""
import math
import time

import numpy as np
import pytest

from pygard import metrics
from pygard.app.games.maze import ZONE_MM

from .pages import app_log, firmware, open_page, pointer_to, stroke, telemetry, wait_until

# an L across the inside of the bundled circle (r = 100 mm about (325, 275)), which it blocks
STROKE = [(280.0, 260.0), (380.0, 260.0), (380.0, 330.0)]
WIDTH_MM = 8.0


def along(points, step_mm):
    """Points every ``step_mm`` along a polyline (both ends included)."""
    out = [points[0]]
    for a, b in zip(points, points[1:]):
        n = max(1, int(math.ceil(math.dist(a, b) / step_mm)))
        out += [(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(1, n + 1)]
    return out


def trace_with_the_pointer(app_server, con):
    """Press at the handle and take the pointer along the stroke, 10 mm at a
    time, each point held until the handle is near it (or the game ended);
    the pointer stays pressed. The game's worst distance from the path."""
    pointer_to(con, *telemetry(con)["pos_mm"])
    con.mouse.down()
    worst = 0.0
    for p in along(STROKE, 10.0)[1:]:
        pointer_to(con, *p)
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            t = telemetry(con)
            worst = max(worst, t["game"]["error_mm"] if t["game"] else 0.0)
            if math.dist(t["pos_mm"], p) < 5.0 or app_server.service.run.result is not None:
                break
            time.sleep(0.03)
        else:
            raise AssertionError(f"the handle did not reach {p} (at {t['pos_mm']}); {app_log(app_server)}")
    return worst


def test_a_drawn_trajectory_is_a_band_on_the_device_and_tracing_follows_it(app_server, browser, shots):
    con = open_page(browser, app_server, "console")
    fw = firmware(app_server)
    con.get_by_role("button", name="Home").click()
    wait_until(lambda: fw.state == "ready", 60, "the device homed")
    con.get_by_label("Bundled map").select_option("circle")
    con.get_by_label("Band width (mm)").fill("6")
    con.get_by_role("button", name="Load map").click()
    con.wait_for_function("window.gard.status.map.name === 'circle'", timeout=30000)
    mid = (330.0, 260.0)                                    # on the stroke, inside the circle
    wait_until(lambda: not fw.controller.map.permitted_at(*mid), 20, "the circle's inside is blocked")
    assert fw.controller.map.permitted_at(425.0, 275.0)    # on the circle

    # draw: press, move along the L in 2 mm steps, release
    con.get_by_label("draw trajectory").check()
    con.get_by_label("Stroke width (mm)").fill(str(WIDTH_MM))
    pts = along(STROKE, 2.0)
    stroke(con, pts)
    # (a long stroke is several device edits, of at most 64 points each: all of them)
    wait_until(lambda: all(fw.controller.map.permitted_at(*p) for p in pts), 30,
               lambda: f"the stroke reached the firmware's map; the app said: {app_log(app_server)}")
    assert fw.controller.map.permitted_at(*mid)
    # a band of the stroke width across its vertical leg (the pointer lands on whole pixels: 1 mm slack)
    xs = np.arange(360.0, 400.0, 0.25)
    inside = xs[[fw.controller.map.permitted_at(x, 300.0) for x in xs]]
    assert inside.size and abs(inside.max() - inside.min() - WIDTH_MM) < 2.0 and abs(inside.mean() - 380.0) < 1.0, \
        f"the band across x at y = 300 mm: {inside.min() if inside.size else None} .. {inside.max() if inside.size else None}"
    assert fw.controller.map.permitted_at(425.0, 275.0)    # an edit: the circle is still there

    # the stroke alone as the map
    con.get_by_role("button", name="New map from last stroke").click()
    wait_until(lambda: not fw.controller.map.permitted_at(425.0, 275.0), 30,
               lambda: f"the stroke's map replaced the circle; the app said: {app_log(app_server)}")
    assert all(fw.controller.map.permitted_at(*p) for p in pts)

    # path tracing along it (AAN hard: a rail of the game's band), the pointer as the hand
    con.get_by_label("hand (drag = patient's force)").check()
    con.get_by_label("Game", exact=True).select_option("tracing")
    con.get_by_label("Difficulty (1-10)").fill("1")
    con.get_by_role("button", name="Start game").click()
    con.wait_for_function("window.gard.status.game && window.gard.status.game.started", timeout=60000)
    con.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    g = telemetry(con)["game"]
    length = sum(math.dist(a, b) for a, b in zip(STROKE, STROKE[1:]))
    assert abs(g["length_mm"] - length) < 3.0, g           # the game traces the drawn L
    assert math.dist(telemetry(con)["pos_mm"], STROKE[0]) < 3.0   # it started at the stroke's start
    worst = trace_with_the_pointer(app_server, con)
    con.wait_for_function("window.gard.status.game && window.gard.status.game.result !== null", timeout=30000)
    con.screenshot(path=str(shots / "console-tracing.png"))
    con.mouse.up()
    result = app_server.service.run.result
    assert result["state"]["done_fraction"] >= 0.99 and result["state"]["laps"] == 1, result
    assert result["score"] > 50, result
    band = 12.0                                               # the game's rail at level 1 (tracing.py)
    assert worst <= band / 2 + 1.0, f"the handle left the rail by {worst:.1f} mm"
    assert np.isfinite(result["state"]["mean_error_mm"])
    wait_until(lambda: fw.state == "ready", 30, "the device halted at the end of the game")
    assert con.errors == [], con.errors
    con.close()


@pytest.mark.parametrize("mode", ["aan_soft", "guided"])
def test_tracing_the_drawn_trajectory_in_aan_soft_and_guided(app_server, browser, mode, shots):
    """The same drawn L (the last trajectory, kept by the app) traced in AAN
    soft — the pointer pulls the handle along, the spring zone holds it near
    the path — and in guided mode with nobody's hand on the handle: the
    device's leading point takes it from one end to the other."""
    con = open_page(browser, app_server, "console")
    fw = firmware(app_server)
    wait_until(lambda: fw.state == "ready", 30, "the device is ready")
    con.get_by_label("Game", exact=True).select_option("tracing")
    con.get_by_label("Game mode").select_option(mode)
    con.get_by_label("Difficulty (1-10)").fill("1")
    con.get_by_role("button", name="Start game").click()
    con.wait_for_function("window.gard.status.game && window.gard.status.game.started", timeout=60000)
    con.wait_for_function("window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
    assert app_server.service.latest.mode == mode
    length = sum(math.dist(a, b) for a, b in zip(STROKE, STROKE[1:]))
    assert abs(telemetry(con)["game"]["length_mm"] - length) < 3.0
    worst = 0.0
    if mode == "aan_soft":
        con.get_by_label("hand (drag = patient's force)").check()
        worst = trace_with_the_pointer(app_server, con)
    else:   # guided, hands off: only watch
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and app_server.service.run.result is None:
            g = telemetry(con)["game"]
            worst = max(worst, g["error_mm"] if g else 0.0)
            time.sleep(0.05)
    con.wait_for_function("window.gard.status.game && window.gard.status.game.result !== null", timeout=30000)
    con.screenshot(path=str(shots / f"console-tracing-{mode.replace('_', '-')}.png"))
    if mode == "aan_soft":
        con.mouse.up()
    result = app_server.service.run.result
    assert result["state"]["done_fraction"] >= 0.99 and result["state"]["laps"] == 1, result
    assert worst <= 6.0, f"{mode}: the handle was {worst:.1f} mm off the path"
    wait_until(lambda: fw.state == "ready", 30, "the device halted at the end of the game")
    assert con.errors == [], con.errors
    con.close()


def test_a_drawn_maze_is_completed_and_its_walls_hold(app_server, browser, shots):
    """Maze with a drawn level: the therapist's stroke (12 mm wide) is the maze,
    the goal is its far end; the pointer drags the agent along and pulls it at
    the goal across the corner: the wall (the maze's edge and its spring zone,
    AAN soft) is touched and never crossed, the agent slides round."""
    con = open_page(browser, app_server, "console")
    fw = firmware(app_server)
    wait_until(lambda: fw.state == "ready", 30, "the device is ready")
    con.get_by_label("draw trajectory").check()
    con.get_by_label("Stroke width (mm)").fill("12")
    pts = along(STROKE, 2.0)
    stroke(con, pts)
    con.get_by_role("button", name="New map from last stroke").click()
    wait_until(lambda: fw.controller.map.permitted_at(*STROKE[0]) and not fw.controller.map.permitted_at(330.0, 300.0),
               30, lambda: f"the stroke is the device's map; the app said: {app_log(app_server)}")
    goal = STROKE[-1]
    con.get_by_label("Game", exact=True).select_option("maze")
    con.get_by_label("Difficulty (1-10)").fill("1")
    for label, value in (("generated, or drawn (the map on the device is the maze)", "drawn"),
                         ("drawn maze: the goal's x", goal[0]), ("drawn maze: the goal's y", goal[1])):
        con.get_by_label(label).fill(str(value))
    con.get_by_role("button", name="Start game").click()
    con.wait_for_function("(window.gard.status.game && window.gard.status.game.started) "
                          "|| document.getElementById('error').textContent", timeout=60000)
    assert con.get_by_role("alert", name="Last error").inner_text() == ""
    con.get_by_label("hand (drag = patient's force)").check()
    pointer_to(con, *telemetry(con)["pos_mm"])
    con.mouse.down()
    seen = []
    # pull straight at the goal and past the corner: the wall must stop the short cut
    for aim in [(STROKE[1][0] - 5, STROKE[1][1] + 30), goal, goal]:
        pointer_to(con, *aim)
        t_end = time.monotonic() + 12
        while time.monotonic() < t_end and app_server.service.run.result is None:
            seen.append(app_server.service.latest.pos_mm)
            if math.dist(seen[-1], aim) < 6:
                break
            time.sleep(0.02)
    con.wait_for_function("window.gard.status.game && window.gard.status.game.result !== null", timeout=30000)
    con.mouse.up()
    con.screenshot(path=str(shots / "console-maze-drawn.png"))
    result = app_server.service.run.result
    assert result["state"]["levels_done"] == 1, result
    # AAN soft: the wall is the spring zone beyond the maze's edge (ZONE_MM), never crossed
    out = metrics.distance_outside(fw.controller.map, np.asarray(seen))
    assert out.max() <= ZONE_MM + 0.5, f"{out.max():.2f} mm beyond the drawn maze's edge"
    assert result["state"]["walls_touched"] >= 1, "the short cut across the corner met no wall"
    wait_until(lambda: fw.state == "ready", 30, "the device halted at the end of the game")
    assert con.errors == [], con.errors
    con.close()
