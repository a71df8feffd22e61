"""Shared fixtures for the emulator suite.

The directory deliberately has no __init__.py (its helpers are imported by
their basenames); test modules are named ``test_emu_*`` so those basenames
stay unique across the whole tests tree.  The emulator itself is the installed
package ``gard_emulator`` (the repository's emulator/ folder).
"""

import os
import sys

import pytest

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(os.path.dirname(_HERE))
for p in (_ROOT, _HERE):
    if p not in sys.path:
        sys.path.insert(0, p)

from gard_emulator import Rig, RigConfig  # noqa: E402


@pytest.fixture
def rig():
    r = Rig(RigConfig(seed=1))
    yield r
    r.close()


@pytest.fixture
def booted_firmware():
    """A rig run by its real master, the firmware (C, host port: pygard.sim.hil.EmulatedDevice),
    booted and homed: both drives operation enabled, SYNC and RPDOs every tick, the ADCs read."""
    from pygard.sim.hil import EmulatedDevice

    r = Rig(RigConfig(seed=2))
    dev = EmulatedDevice(r, None)
    dev.boot_and_home()
    assert dev.state == "ready", (dev.state, dev.faults)
    yield r, dev
    dev.close()
    r.close()
