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
def booted_master():
    """A rig with the pure-Python test master run until both drives are enabled."""
    from emu_master import PythonMaster

    r = Rig(RigConfig(seed=2))
    m = PythonMaster(r)
    m.attach()
    r.run_for(200_000)
    assert m.phase == "run", m.log
    yield r, m
    r.close()
