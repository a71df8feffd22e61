"""Conformance: the python ``canopen`` package, as master, drives an emulated drive.

The rig runs paced to the wall clock in a background thread and is joined
to a python-can ``virtual`` channel; canopen's own Network (with its own
Notifier on its own VirtualBus) sits on the same channel, as it would on a
real adapter.  The object dictionary comes from the drive's EDS export.
"""

import time
import uuid

import canopen
import pytest
from canopen.profiles.p402 import BaseNode402

from gard_emulator import Rig, RigConfig
from gard_emulator import contract as C
from gard_emulator.faults import DriverFault


@pytest.fixture
def peer(tmp_path):
    channel = f"gard-conformance-{uuid.uuid4().hex[:8]}"
    rig = Rig(RigConfig(seed=5), python_can_channel=channel)
    rig.gpio_write(C.DRIVE_ENABLE, 1)          # the MCU closes the power relay; here the test is the MCU
    eds = tmp_path / "drive1.eds"
    eds.write_text(rig.drives[C.NODE_X].od.eds())
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel)
    node = BaseNode402(C.NODE_X, str(eds))
    net.add_node(node)
    rig.start_realtime(1.0)
    try:
        yield rig, net, node
    finally:
        for task in (net.sync, node.rpdo[1]):
            task.stop()
        rig.stop_realtime()
        net.disconnect()
        rig.close()


def _wait(cond, timeout_s=2.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def test_canopen_master_takes_drive_to_operation_enabled_and_runs_velocity_mode(peer):
    rig, net, node = peer
    node.nmt.wait_for_bootup(2.0)
    assert node.sdo[0x1000].raw == 0x00020192                     # CiA 402 device
    assert node.sdo[0x1008].raw == rig.drives[1].config.device_name  # segmented upload
    node.sdo[0x1017].raw = 50
    node.setup_402_state_machine()                                 # reads every PDO over SDO
    assert 0x6041 in node.tpdo_values and 0x6040 in node.rpdo_pointers
    node.op_mode = "CYCLIC SYNCHRONOUS VELOCITY"
    assert node.sdo[0x6061].raw == C.MODE_CSV
    node.nmt.state = "OPERATIONAL"
    net.sync.start(0.005)
    node.rpdo[1]["Target velocity"].raw = 0
    node.rpdo[1].start(0.005)
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    assert rig.drives[C.NODE_X].state.name == "OPERATION_ENABLED"

    p0 = node.tpdo_values[0x6064]
    target = 40_000                                                # counts/s = 10 rev/s = 20 mm/s
    node.rpdo[1]["Target velocity"].raw = target
    assert _wait(lambda: abs(node.tpdo_values.get(0x606C, 0) - target) < 400)
    assert abs(node.sdo[0x606C].raw - target) < 400                 # the same over SDO
    time.sleep(0.3)
    moved = node.tpdo_values[0x6064] - p0
    assert moved > 0.2 * target * 0.5                              # at least half of 0.2 s at speed
    x_mm = rig.axes["x"].position_mm
    assert x_mm > 100.0 + 2.0

    node.rpdo[1]["Target velocity"].raw = 0
    assert _wait(lambda: node.tpdo_values.get(0x606C, 1) == 0)
    node.state = "SWITCH ON DISABLED"
    assert node.state == "SWITCH ON DISABLED"


def test_canopen_sees_emcy_and_resets_the_fault(peer):
    rig, net, node = peer
    node.nmt.wait_for_bootup(2.0)
    node.setup_402_state_machine()
    node.nmt.state = "OPERATIONAL"
    net.sync.start(0.005)
    node.rpdo[1].start(0.005)
    node.state = "OPERATION ENABLED"
    rig.clock.call_threadsafe(rig.faults.now, DriverFault(C.NODE_X, 0x2310))   # runs in the rig's thread
    assert _wait(lambda: any(e.code == 0x2310 for e in node.emcy.log))
    assert _wait(lambda: node.is_faulted())
    node.reset_from_fault()
    assert node.state == "OPERATION ENABLED"
    assert node.sdo[0x603F].raw == 0
