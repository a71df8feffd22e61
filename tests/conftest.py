import os

from hypothesis import HealthCheck, settings

# Deterministic, bounded property runs: CI must stay well under 10 minutes.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=200, deadline=None)
settings.register_profile("fuzz", max_examples=5000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# Tests that run on the wall clock: a browser and the app's server, the
# real-time emulated bench with its SDO timeouts and heartbeats. scripts/test.sh
# runs them alone, the others (virtual time, pure computation) in two processes:
# a test on the wall clock that shares the CPU with another can miss its timing.
REALTIME = ("app/test_app_", "test_device.py", "emulator/test_emu_canbus.py", "emulator/test_emu_canopen.py")
_HERE = __import__("pathlib").Path(__file__).parent


def pytest_collection_modifyitems(config, items):
    import pytest
    for item in items:
        try:
            rel = item.path.relative_to(_HERE).as_posix()
        except ValueError:
            continue
        if rel.startswith(REALTIME):
            item.add_marker(pytest.mark.realtime)
