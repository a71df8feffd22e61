"""A trajectory drawn with the mouse on the console's live view, in Debian's
chromium: it reaches the firmware's map as a band (a live edit), becomes a
map of its own (*New map from last stroke*), and path tracing follows it to
its end with the pointer as the patient's hand, inside the rail.

Oracles the app did not write: the firmware's own map memory behind the CAN
bus (``permitted_at``) and the handle's position in the device's telemetry."""
import math
import time

import numpy as np

from .pages import app_log, firmware, open_page, pointer_to, telemetry, wait_until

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
    pointer_to(con, *pts[0])
    con.mouse.down()
    for p in pts[1:]:
        pointer_to(con, *p)
    con.mouse.up()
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
