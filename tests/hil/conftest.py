"""Fixtures of the HIL suite (helpers in hil_helpers.py)."""
import os
import sys

import pytest

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

from hil_helpers import boot, make_device  # noqa: E402


@pytest.fixture
def device_factory():
    """``device_factory(seed=..., controller=..., config=..., rig_config=..., patient=...)``
    -> an un-booted HilDevice; closed at teardown."""
    made = []

    def factory(**kw):
        d = make_device(**kw)
        made.append(d)
        return d
    yield factory
    for d in made:
        d.close()
        d.rig.close()


@pytest.fixture
def ready_device(device_factory):
    """A booted, calibrated, configured and homed device in READY (no controller attached)."""
    return boot(device_factory(seed=1))




def pytest_terminal_summary(terminalreporter):
    from hil_helpers import LATENCIES
    if not LATENCIES:
        return
    tr = terminalreporter
    tr.section("HIL protective-stop latency")
    tr.write_line(f"{'test':44s} {'fault':16s} {'root cause':16s} {'detect ms':>9s} {'stop ticks':>10s}")
    for name, (ms, lat, fault, first) in sorted(LATENCIES.items()):
        tr.write_line(f"{name:44s} {fault:16s} {first:16s} {ms:9.1f} {lat:10d}")
