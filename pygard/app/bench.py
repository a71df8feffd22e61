"""``gard bench`` section ``app``: the app's stream and controls, measured in
a real browser (Debian's chromium, headless) on the emulated device paced at
real time.

* messages/s: telemetry messages the game page received per second;
* latency: from a telemetry set's CAN timestamp (the device put it on the
  bus) to the page's message handler, both on this machine's clock
  (``time.time()`` and ``performance.timeOrigin + performance.now()``);
* click round trip: a click on the console's *Apply parameters* (three SDO
  writes of the Transparent mode's parameters) to the page's receipt of the
  device's acknowledgement;
* frame rate: ``requestAnimationFrame`` callbacks per second on the patient's
  game page while Breakout runs.
"""
from __future__ import annotations

import os
import tempfile
import time

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def run(quick: bool = False) -> dict:
    if not os.path.exists(CHROMIUM):
        return {"available": False, "why": f"{CHROMIUM} not installed (scripts/setup.sh installs it)"}
    from playwright.sync_api import sync_playwright

    from .cli import ServerThread, build
    from .trace import GcPauses, StageTrace, distribution, stage_stats

    seconds = 3.0 if quick else 10.0
    clicks = 10 if quick else 30
    app, service, access = build(data=tempfile.mkdtemp(prefix="gard-bench-store-"))
    with ServerThread(app) as srv, sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        con = b.new_page(viewport={"width": 1400, "height": 860})
        con.goto(f"{srv.url}/console?token={access.therapist}")
        con.wait_for_function("window.gard && window.gard.status !== null", timeout=30000)
        con.get_by_role("button", name="Home").click()
        con.wait_for_function("window.gard.status.words === 'ready'", timeout=60000)
        con.get_by_label("Mode", exact=True).select_option("transparent")
        con.evaluate("window.gard.link.stats.rttMs = []")
        for _ in range(clicks):
            n = con.evaluate("window.gard.link.stats.rttMs.length")
            con.get_by_role("button", name="Apply parameters").click()
            con.wait_for_function(f"window.gard.link.stats.rttMs.length > {n}", timeout=10000)
        rtt = con.evaluate("window.gard.link.stats.rttMs")
        con.get_by_label("Game", exact=True).select_option("breakout")
        con.get_by_role("button", name="Start game").click()
        con.wait_for_function("window.gard.status.game && window.gard.status.game.started", timeout=60000)
        pat = b.new_page(viewport={"width": 1280, "height": 800})
        con.close()   # the patient's screen alone, as on its own monitor
        pat.goto(f"{srv.url}/patient?token={access.patient}")
        pat.wait_for_function("window.gard && window.gard.telemetry && window.gard.telemetry.game", timeout=30000)
        time.sleep(1.0)  # past the page's first frames
        service.trace = StageTrace()
        pat.evaluate("(() => { const s = window.gard.link.stats; s.messages = 0; s.firstMs = null; "
                     "s.latencyMs = []; s.arrivals = []; s.frames = 0; s.frameWorkMs = []; "
                     "s.framesSinceMs = performance.timeOrigin + performance.now(); "
                     # the page's main thread busy for > 50 ms (a message waits behind such a task)
                     "s.longTasksMs = []; new PerformanceObserver((l) => { for (const e of l.getEntries()) "
                     "s.longTasksMs.push(e.duration); }).observe({type: 'longtask'}); })()")
        superseded0 = sum(c.superseded for c in service.clients)
        with GcPauses() as gcp:
            time.sleep(seconds)
        st = pat.evaluate("(() => { const s = window.gard.link.stats; const now = performance.timeOrigin + "
                          "performance.now(); return {messages: s.messages, first: s.firstMs, last: s.lastMs, "
                          "latency: s.latencyMs, arrivals: s.arrivals, frames: s.frames, "
                          "frameWork: s.frameWorkMs, longTasks: s.longTasksMs, "
                          "span: now - s.framesSinceMs}; })()")
        superseded = sum(c.superseded for c in service.clients) - superseded0
        b.close()
    stages = stage_stats(service.trace, st["arrivals"], service.link.period_s)
    span_s = (st["last"] - st["first"]) / 1000 if st["first"] is not None and st["messages"] > 1 else float("nan")
    return {"available": True, "seconds": seconds, "device": "emulated, 1x real time",
            "telemetry_period_s": service.link.period_s,
            "messages_per_s": round((st["messages"] - 1) / span_s, 1) if span_s == span_s else 0.0,
            "latency_ms": distribution(st["latency"]), "click_round_trip_ms": distribution(rtt),
            "frame_rate_hz": round(st["frames"] / (st["span"] / 1000), 1),
            "latency_stages": stages, "gc_pauses_ms": distribution(gcp.pauses_ms),
            "sets_superseded": superseded, "frame_work_ms": distribution(st["frameWork"]),
            "page_long_tasks_ms": distribution(st["longTasks"])}
