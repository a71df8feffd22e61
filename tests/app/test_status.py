"""The console's device state follows the device: a state change that
arrives while the status is being read is read again (without a device: the
status read is a stand-in that waits where the SDO transfers would)."""
import asyncio
import types

from pygard.app.service import AppService
from pygard.app.telemetry import sample


def test_a_change_during_a_status_read_is_read_again():
    device = {"state": "configuring"}
    reads = []

    async def scenario():
        svc = AppService(types.SimpleNamespace(hand=None, emulated=True), records=None)
        svc.loop = asyncio.get_running_loop()
        release = asyncio.Event()

        async def refresh():                 # what the service reads over SDO, slowly
            seen = device["state"]
            reads.append(seen)
            if len(reads) == 1:
                await release.wait()          # the first read is still on its way ...
            svc.status = {"state": seen}
        svc.refresh = refresh

        svc._on_sample(sample(0, 0.0, 0.0, state="calibrating", mode="idle"))
        await asyncio.sleep(0)                # the first read has begun
        device["state"] = "homing"            # ... when the boot moves on
        svc._on_sample(sample(1, 0.01, 0.0, state="homing", mode="idle"))
        release.set()
        for _ in range(100):
            await asyncio.sleep(0)
        return svc

    svc = asyncio.run(scenario())
    assert reads == ["configuring", "homing"]
    assert svc.status["state"] == "homing" and svc.state_words() != "configuring the drives"


def test_changes_during_a_read_cost_one_more_read_not_one_each():
    reads = []

    async def scenario():
        svc = AppService(types.SimpleNamespace(hand=None, emulated=True), records=None)
        svc.loop = asyncio.get_running_loop()
        release = asyncio.Event()

        async def refresh():
            reads.append(len(reads))
            if len(reads) == 1:
                await release.wait()
        svc.refresh = refresh
        for k, state in enumerate(["calibrating", "configuring", "homing", "ready", "running"]):
            svc._on_sample(sample(k, k * 0.01, 0.0, state=state, mode="idle"))
            await asyncio.sleep(0)
        release.set()
        for _ in range(100):
            await asyncio.sleep(0)

    asyncio.run(scenario())
    assert len(reads) == 2
