"""One app server on the emulated device and one Debian chromium for the
app's tests (both per module: starting them is the slow part)."""
import os
import shutil
from pathlib import Path

import pytest

from pygard.app.bench import CHROMIUM, CHROMIUM_ARGS   # the browser the bench measures in
SHOTS = Path(__file__).resolve().parents[2] / "out" / "app"
# A page that has not answered for this long halts the device (service.PRESENCE_TIMEOUT_S, 1 s, in
# use). The test browser renders in software on 2 cores shared with other builds, where a page's
# main thread is starved for more than a second (a screenshot, a burst of evaluate calls) and a
# game paused by a false alarm makes the test fail for nothing it checks; the tests that close a
# tab or cut the network still see the halt, within this time.
LOADED_PRESENCE_TIMEOUT_S = 4.0


@pytest.fixture(scope="module")
def app_server(tmp_path_factory):
    from pygard.app.cli import ServerThread, build

    app, service, access = build(data=str(tmp_path_factory.mktemp("store")))
    with ServerThread(app) as srv:
        srv.service, srv.access = service, access
        service.presence_timeout_s = LOADED_PRESENCE_TIMEOUT_S
        yield srv


@pytest.fixture(scope="module")
def browser():
    if not os.path.exists(CHROMIUM) or shutil.which("chromium") is None:
        pytest.fail("Debian's chromium is missing: run scripts/setup.sh (it installs chromium and chromium-driver)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def shots():
    SHOTS.mkdir(parents=True, exist_ok=True)
    return SHOTS
