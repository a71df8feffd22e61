"""What the browser tests share: opening a page, waiting, moving the pointer
to a point in mm, reading the page's telemetry, peeking at the firmware."""
import time


def firmware(srv):
    """The emulated controller itself (read-only peeks, not through the app)."""
    return srv.service.link.bench.device


def wait_until(pred, timeout_s, what, every_s=0.05):
    t_end = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > t_end:
            raise AssertionError(f"not within {timeout_s} s: {what() if callable(what) else what}")
        time.sleep(every_s)


def open_page(browser, srv, which, token=None, size=(1400, 860)):
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    tok = token or (srv.access.therapist if which == "console" else srv.access.patient)
    page.goto(f"{srv.url}/{which}?token={tok}")
    page.wait_for_function("window.gard && window.gard.status !== null", timeout=20000)
    return page


def pointer_to(page, x_mm, y_mm):
    cx, cy = page.evaluate("([x, y]) => window.gard.view.client(x, y)", [x_mm, y_mm])
    page.mouse.move(cx, cy)


def stroke(page, points):
    """A freehand stroke on the live view: pointer down, through every point, up."""
    pointer_to(page, *points[0])
    page.mouse.down()
    for p in points[1:]:
        pointer_to(page, *p)
    page.mouse.up()


def telemetry(page):
    return page.evaluate("window.gard.telemetry")


def app_log(srv, n=10):
    """The app's last log lines (what it said on the page): for a failing test's message."""
    return " | ".join(e["text"] for e in list(srv.service.log)[-n:])
