"""The console's layout with a patient who has a long history: at the
therapist's usual screen sizes (1400 x 900, and 1024 x 768 of a small
laptop or a tablet) nothing is wider than the page, so no part of the
console (the e-stop's bar, the tables of trials, the plans) is off screen to
the right.

The patient's records are made through the store's own API (a store that
already holds them, as a clinic's after months), with seeded values of every
width a table shows; the oracle is the browser's own layout
(``scrollWidth``, every element's bounding box), read in Debian's chromium.
"""
import datetime as dt

import numpy as np
import pytest

from pygard.store import Store

from .pages import open_page

SIZES = [(1400, 900), (1024, 768)]
ACTIVITIES = [("breakout", "transparent", "game:breakout"), ("maze", "aan_soft", "game:maze"),
              ("reaching", "aan_soft", None), ("tracing", "guided", "shape:lemniscate"),
              ("rom_recording", "transparent", None), ("aan_hard", "aan_hard", None)]
SESSIONS, TRIALS = 9, 6


def fill(store: Store, rng: np.random.Generator, sessions: int = SESSIONS, trials: int = TRIALS) -> str:
    """A patient with ``sessions`` ended sessions of ``trials`` trials each,
    a ROM map, plans with long exercise lists, and other patients."""
    for side in ("left", "right") * 6:
        store.add_patient(side, "arm")
    p = store.add_patient("left", "shoulder")
    th = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    rom = store.add_map(p.id, "rom", np.c_[325 + 80 * np.cos(th), 275 + 70 * np.sin(th)])
    exercises = [{"activity": a, "mode": m, "params": {"level": 7} if a in ("breakout", "maze", "reaching", "tracing")
                  else {}, "duration_s": 120.0} for a, m, _ in ACTIVITIES if a != "rom_recording"]
    store.add_prescription(p.id, exercises, title="a long title for the second week of the programme")
    rx = store.add_prescription(p.id, exercises[::-1] + exercises, title="weeks three to six, twice a day")
    t0 = dt.datetime(2026, 9, 1, 9, 0, tzinfo=dt.timezone.utc)
    for k in range(sessions):
        at = t0 + dt.timedelta(days=2 * k)
        s = store.start_session(p.id, rx.id, device="gard-emulator-bench-1", at=at)
        for j in range(trials):
            act, mode, ref = ACTIVITIES[(k + j) % len(ACTIVITIES)]
            if act == "reaching":
                ref = f"map:{rom.id}"
            rec = store.start_trial(s.id, mode, activity=act, map_ref=ref, exercise=j % len(exercises),
                                    params={"level": int(rng.integers(1, 11))}, at=at + dt.timedelta(minutes=3 * j))
            n = int(rng.integers(150, 400))
            t = np.arange(n) / 100.0
            tau = np.clip(t / t[-1], 0, 1)
            sm = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
            rec.append({"t_s": t, "x_mm": 300 + rng.uniform(20, 90) * sm + rng.normal(0, 0.05, n),
                        "y_mm": 275 + rng.uniform(-40, 40) * sm, "fx_n": rng.normal(2, 1.5, n),
                        "fy_n": rng.normal(0, 1.5, n)})
            if j % 3 == 0:
                rec.event("outcome", {"success": True})
                rec.event("outcome", {"success": bool(rng.integers(2))})
            rec.end(score=float(rng.integers(0, 12000)), success=bool(rng.integers(2)),
                    assistance_level=float(rng.uniform(0, 1)), end_reason=("completed", "stopped")[j % 2],
                    at=at + dt.timedelta(minutes=3 * j + 2))
        store.end_session(s.id, at=at + dt.timedelta(hours=1))
    return p.id


@pytest.fixture(scope="module")
def busy_app(tmp_path_factory):
    from pygard.app.cli import ServerThread, build

    data = tmp_path_factory.mktemp("busy-store")
    with Store.open(data) as store:
        pid = fill(store, np.random.default_rng(12))
    app, service, access = build(data=str(data), patient=pid)
    with ServerThread(app) as srv:
        srv.service, srv.access, srv.patient = service, access, pid
        yield srv


# every element whose box reaches past the right edge of the page (those inside
# a box that scrolls sideways itself are that box's business, and it is an element too)
OVERFLOWING = """() => {
  const w = document.documentElement.clientWidth, out = [];
  for (const e of document.querySelectorAll("body *")) {
    const r = e.getBoundingClientRect();
    if (r.width === 0 || r.right <= w + 0.5) continue;
    let p = e.parentElement, clipped = false;
    for (; p && p !== document.body; p = p.parentElement) {
      const ox = getComputedStyle(p).overflowX;
      if (ox !== "visible" && p.getBoundingClientRect().right <= w + 0.5) { clipped = true; break; }
    }
    if (!clipped) out.push(`${e.tagName.toLowerCase()}${e.id ? "#" + e.id : ""}${e.className ? "." + e.className : ""}`
                          + ` right=${Math.round(r.right)}`);
  }
  return out.slice(0, 12);
}"""


@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_the_console_fits_the_page_with_a_long_history(busy_app, browser, shots, size):
    page = open_page(browser, busy_app, "console", size=size)
    # the chosen patient's sessions, each a table of its trials
    page.wait_for_function(f"document.querySelectorAll('#sessions table').length === {SESSIONS}", timeout=60000)
    assert page.locator("#sessions tbody tr").count() == SESSIONS * TRIALS
    page.get_by_role("table", name="Patients").get_by_role("row").filter(has_text=busy_app.patient).wait_for()
    for details in page.locator("details").all():     # every panel of the aside open, as a therapist may have it
        details.evaluate("d => { d.open = true; }")
    page.wait_for_timeout(200)
    width, inner, client = page.evaluate(
        "[document.scrollingElement.scrollWidth, innerWidth, document.documentElement.clientWidth]")
    over = page.evaluate(OVERFLOWING)
    page.screenshot(path=str(shots / f"console-records-{size[0]}x{size[1]}.png"), full_page=True)
    assert width <= inner and width <= client, f"the page is {width} px wide in a {inner} px window: {over}"
    assert over == [], over
    # the e-stop stays in the window, one click away, wherever the therapist has scrolled to
    page.locator("#sessions table").last.scroll_into_view_if_needed()
    box = page.get_by_role("button", name="E-STOP").bounding_box()
    assert box and 0 <= box["x"] and box["x"] + box["width"] <= client and 0 <= box["y"] <= size[1] - box["height"]
    assert page.errors == [], page.errors
