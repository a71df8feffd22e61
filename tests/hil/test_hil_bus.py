"""HIL: the CAN bus cannot lock the device (issue 10, the bus findings).

The firmware (host port) on the emulated rig, driven by the PC client
(pygard.device over canopen) on the rig's own bus in virtual time
(VirtualBench), with a hostile node beside it (gard_emulator.hostile). Every test
runs in the host port's configuration and in the STM32F405 port's
(EmulatedDevice.MCU_CONFIG: queued map work, one ADS1232 word per tick).
"""
from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hil_helpers import HilDevice, assert_protective_stop

from gard_emulator import contract
from gard_emulator.faults import CanDrop
from gard_emulator.hostile import HostileNode
from pygard.sim import experiments as E
from pygard.core import ControlParams, Controller, MotionRestrictionMap, SpringForceMap
from pygard.device import GardDeviceError, VirtualBench, encode_map
from pygard.errors import GardTimeout

W, H, RES = 2600, 2200, 0.25
ZONE_MM, SHIFT = 12.0, 2          # the STM32 port's spring field: 12 mm zone at 1 mm cells
CONFIGS = [pytest.param(False, id="host"), pytest.param(True, id="mcu")]


def circle_map(r_mm: float = 100.0) -> MotionRestrictionMap:
    """A circle of radius r_mm (0.5 mm band) on the device's full 0.25 mm grid."""
    m = MotionRestrictionMap(W, H, RES)
    m.disc(325.0, 275.0, r_mm + 0.25, True)
    m.disc(325.0, 275.0, r_mm - 0.25, False)
    return m


def field_tiles(m: MotionRestrictionMap) -> int:
    """Mixed tiles of the spring field the device builds for map m."""
    return SpringForceMap(m, ZONE_MM, shift=SHIFT).tiles_used


class Wire:
    """Frames that completed on the bus, (t_us, id, data, sender)."""

    def __init__(self, rig):
        self.frames = []
        rig.bus.add_monitor(lambda t, cid, data, who: self.frames.append((t, cid, bytes(data), who)))

    def since(self, t_us, cid=None):
        return [f for f in self.frames if f[0] >= t_us and (cid is None or f[1] == cid)]


def make(mcu: bool, ctrl=None, seed: int = 1, **client):
    """A bench booted to READY through the PC client; returns (bench, client, wire)."""
    if ctrl is None:
        m = circle_map()
        ctrl = Controller(m, ControlParams(path_speed_mm_s=40.0, path_dir=(0.0, 1.0)),
                          spring=SpringForceMap(m, ZONE_MM, shift=SHIFT))
    bench = VirtualBench(ctrl, seed=seed, mcu=mcu, device_class=HilDevice)
    wire = Wire(bench.rig)
    dev = bench.connect(**client)
    dev.start()
    dev.wait_state("homing", "ready", timeout_s=20)
    if not dev.homed:
        dev.home()
    dev.wait_state("ready", timeout_s=30)
    return bench, dev, wire


def snapshot(dev) -> dict:
    """What a reset must keep: the map, the clinician limits, the mode parameters."""
    from pygard.device import LIMITS, PARAMS
    return {"map": dev.map_info(), "limits": {k: dev.get_limit(k) for k in LIMITS},
            "params": {k: dev.get_param(k) for k in PARAMS}}


def reset_until_accepted(dev, bench, timeout_s: float) -> float:
    """fault reset every 20 ms until the device takes it; virtual seconds it took."""
    t0 = bench.rig.now_us()
    while True:
        try:
            dev.reset_fault()
            return (bench.rig.now_us() - t0) / 1e6
        except GardDeviceError as e:
            assert e.abort_code == 0x08000022, e
        assert bench.rig.now_us() - t0 < timeout_s * 1e6, f"reset refused for {timeout_s} s: {dev.faults}"
        bench.rig.run_for(20_000)


def back_to_ready(dev):
    dev.wait_state("homing", "ready", timeout_s=10)
    if not dev.homed:
        dev.home()
    dev.wait_state("ready", timeout_s=30)
    assert dev.faults == []


@pytest.mark.parametrize("mcu", CONFIGS)
def test_broadcast_nmt_reset_is_recovered_without_a_power_cycle(mcu):
    """000#8100 reboots both drives (heartbeat producer 0, default PDOs) and resets
    the controller's communication. Before: PROTECTIVE_STOP with DRIVE_COMM for good.
    Now: the stop in the tick of detection, the drives configured again from their
    boot-up, the reset accepted once their heartbeats are back, READY after homing,
    with map, limits and parameters as they were."""
    bench, dev, wire = make(mcu)
    fw = bench.device
    before = snapshot(dev)
    dev.write(0x1017, 0, "H", 150)       # a PC setting the reset restores
    dev.run("transparent")
    dev.record(0.2)
    hostile = HostileNode(bench.rig)
    t0 = bench.rig.now_us()
    hostile.nmt(0x81, 0)
    tel = fw.rec(0.1)
    assert_protective_stop(fw, tel, "DRIVE_COMM", t0, label="nmt_reset_broadcast")
    # the controller came back as documented: boot-up, then 0x05 every 100 ms
    hb = wire.since(t0, 0x710)
    assert hb[0][2] == b"\x00"
    dt = accepted = reset_until_accepted(dev, bench, 2.0)
    assert accepted < 0.5, f"reset accepted only {dt} s after the reboot"
    for node in (1, 2):                  # the drives' heartbeats are back, operational
        assert any(f[2] == b"\x05" for f in wire.since(t0, 0x700 + node))
    back_to_ready(dev)
    assert snapshot(dev) == before
    assert dev.read(0x1017, 0, "H") == 100
    dev.run("transparent")
    dev.record(0.2)
    assert dev.state == "running"
    dev.halt()


@pytest.mark.parametrize("mcu", CONFIGS)
def test_a_drive_that_reboots_unannounced_is_found_and_configured(mcu):
    """Drive 1 reboots and its boot-up frame is lost: no boot-up, no heartbeat
    (producer 0). The reset is refused while its heartbeat is missing; the
    periodic recovery (1 s after the stop) configures it again and one reset
    brings the device back."""
    bench, dev, wire = make(mcu)
    fw = bench.device
    rig = bench.rig
    hostile = HostileNode(rig)
    t0 = rig.now_us()
    rig.faults.at(t0, CanDrop(cob_ids=[0x701]), until_us=t0 + contract.TICK_PERIOD_US * 80)
    hostile.nmt(0x81, 1)
    tel = fw.rec(0.4)
    assert "DRIVE_COMM" in fw.fault_names and tel.state[-1] == 6
    with pytest.raises(GardDeviceError) as e:
        dev.reset_fault()
    assert e.value.abort_code == 0x08000022
    took = reset_until_accepted(dev, bench, 3.0)
    assert 0.5 < took < 1.5, took        # 1 s after the stop, + the configuration, + 100 ms
    assert dev.wait_state("homing", timeout_s=2) == "homing" and dev.faults == []  # homing as above


@pytest.mark.parametrize("mcu", CONFIGS)
def test_sdo_bursts_do_not_stop_the_machine(mcu):
    """Bursts of 48 back-to-back SDO requests from another node, every 50 ms for
    half a second, while a mode runs. Before: the answers shared the controller's
    32-deep transmit queue with SYNC and RPDOs, and its heartbeat (0x710, which loses
    to every request 0x610) stuck at the head of that queue held them back: the
    machine stopped. Now: SYNC and both RPDOs leave every tick, the mode goes on
    without a fault, every request is answered, the PC's own requests too. (A flood
    that saturates the bus for longer than the drives' 300 ms heartbeat consumer time
    still stops the machine: no node can win arbitration against lower identifiers;
    tests/stateful has it recovering.)"""
    bench, dev, wire = make(mcu)
    dev.run("transparent")
    dev.record(0.1)
    hostile = HostileNode(bench.rig)
    t0 = bench.rig.now_us()
    for _ in range(10):
        hostile.sdo_burst(48)
        bench.rig.run_for(50_000)
    dev.record(0.1)
    assert dev.state == "running" and dev.faults == []
    syncs = np.array([f[0] for f in wire.since(t0, 0x080)])
    assert len(syncs) >= 598 and np.diff(syncs).max() < 1400, np.diff(syncs).max()
    for node in (1, 2):
        assert len(wire.since(t0, 0x200 + node)) >= 598
    answers = [f for f in wire.since(t0, 0x590) if f[2][1:4] == b"\x00\x23\x01"]
    assert len(answers) == 480 and all(f[2][0] == 0x4B for f in answers)   # 0x2300:1, a U16
    assert dev.get_param("path_speed_mm_s") == pytest.approx(40.0)
    dev.halt()


@pytest.mark.parametrize("mcu", CONFIGS)
def test_a_block_initiate_does_not_wedge_the_server(mcu):
    """Another node opens a block download and never continues. Before: every
    later request got a block ack, 79 of 79 reads failed, halt did not get through.
    Now: the state is read and halt is carried at once (urgent requests), other
    requests wait for the channel, and the stalled transfer is aborted 1 s after
    its last progress (0x05040000); then everything is answered again."""
    bench, dev, wire = make(mcu, sdo_timeout_s=0.3)
    dev.run("transparent")
    dev.record(0.1)
    hostile = HostileNode(bench.rig)
    t0 = bench.rig.now_us()
    hostile.block_initiate()
    bench.rig.run_for(2000)
    assert all(dev.state == "running" for _ in range(79))  # 79 of 79 reads answered
    t_halt = bench.rig.now_us()
    dev.halt()
    assert (bench.rig.now_us() - t_halt) < 3000 and bench.device.state == "ready"
    with pytest.raises(GardTimeout):
        dev.read(0x2300, 1, "H")          # not now: the channel is someone else's
    bench.rig.run_for(1_000_000 - (bench.rig.now_us() - t0) + 5000)
    aborts = [f for f in wire.since(t0, 0x590) if f[2][0] == 0x80
              and struct.unpack_from("<I", f[2], 4)[0] == 0x05040000]
    assert len(aborts) == 1 and struct.unpack_from("<H", aborts[0][2], 1)[0] == 0x2311
    assert 1_000_000 <= aborts[0][0] - t0 <= 1_003_000
    assert dev.read(0x2300, 1, "H") == W
    assert dev.faults == []


@pytest.mark.parametrize("mcu", CONFIGS)
def test_stray_aborts_are_not_the_answer(mcu):
    """After every request of the PC a stray abort naming another object arrives
    first. The plain canopen client takes it for the answer; pygard's client takes
    only what answers its own request: reads, writes and a block upload of a map
    all succeed."""
    bench, dev, wire = make(mcu)
    hostile = HostileNode(bench.rig)
    hostile.answer_requests(True)
    assert dev.state == "ready"
    dev.set_params(path_speed_mm_s=33.0)
    assert dev.get_param("path_speed_mm_s") == pytest.approx(33.0)
    m = MotionRestrictionMap(W, H, RES)
    m.disc(300.0, 250.0, 30.0, True)       # a small map: the upload's frames, each with a stray
    dev.upload_map(m)
    assert dev.map_info()["crc"] == zlib.crc32(encode_map(m))
    assert dev.node.sdo.stray >= 10
    hostile.answer_requests(False)


def test_plain_canopen_client_takes_a_stray_abort():
    """Why pygard wraps canopen's SdoClient (MatchingSdoClient): canopen 2.4 takes
    the first frame on 0x590 as the answer, so a stray abort fails its request.
    (If this starts failing, canopen matches answers itself now.)"""
    import canopen

    from pygard.device import EDS, _rig_network_class
    m = circle_map()
    bench = VirtualBench(Controller(m, ControlParams()), device_class=HilDevice)
    try:
        bench.rig.run_for(1_000_000)
        net = _rig_network_class()(bench.rig, name="plain")
        node = canopen.RemoteNode(0x10, str(EDS))
        net.add_node(node)
        pump = bench.clock.pump

        class Pumped(type(node.sdo)):
            def read_response(self):
                pump(lambda: not self.responses.empty(), 0.3)
                return super().read_response()
        node.sdo.__class__ = Pumped
        assert node.sdo.upload(0x2000, 1)[0] in range(7)   # fine without stray frames
        HostileNode(bench.rig).answer_requests(True)
        with pytest.raises(canopen.SdoAbortedError):
            node.sdo.upload(0x2000, 1)
    finally:
        bench.close()


@pytest.mark.parametrize("mcu", CONFIGS)
def test_a_commit_that_cannot_build_its_field_installs_nothing(mcu):
    """The spring field's pool holds the 100 mm circle's field, not the 120 mm
    one's. Before: the host port answered 0x05040005 but installed the new map;
    the MCU configuration reported success with an invalid field. Now: 0x05040005
    on both, the old map, its field and AAN_SOFT stay; a map that fits is taken."""
    m = circle_map(100.0)
    need100, need120 = field_tiles(m), field_tiles(circle_map(120.0))
    assert need120 > need100
    ctrl = Controller(m, ControlParams(path_speed_mm_s=40.0, path_dir=(0.0, 1.0)),
                      spring=SpringForceMap(m, ZONE_MM, shift=SHIFT, pool_tiles=need100))
    field = ctrl.spring
    bench, dev, wire = make(mcu, ctrl=ctrl)
    before = dev.map_info()
    tiles_before = field.tiles_used
    cells_before = field.to_array().copy()
    with pytest.raises(GardDeviceError) as e:
        dev.upload_map(circle_map(120.0))
    assert e.value.abort_code == 0x05040005
    dev.record(0.6)                         # an MCU rebuilds the old field tile by tile
    assert dev.map_info() == before
    assert field.valid and field.tiles_used == tiles_before
    assert np.array_equal(field.to_array(), cells_before)     # bit for bit
    dev.move_to(325.0, 375.0, speed_mm_s=100)
    dev.run("aan_soft")
    dev.record(0.2)
    assert dev.state == "running"
    dev.halt()
    dev.upload_map(circle_map(90.0))        # its field fits: taken
    assert dev.map_info()["generation"] == before["generation"] + 1


@pytest.mark.parametrize("mcu", CONFIGS)
def test_tpdo_event_timers_stay_within_the_bus_budget(mcu):
    """All five TPDO event timers at 1 ms (allowed before: the bus saturated and
    the machine stopped). Now the first fits the budget (90 % of 1 Mbit/s with the
    control traffic, worst-case frames), the other four are refused 0x06090032 and
    unchanged, and the mode runs on with TPDO1 at 1 kHz."""
    bench, dev, wire = make(mcu)
    dev.write(0x1800, 5, "H", 1)
    for k in range(1, 5):
        with pytest.raises(GardDeviceError) as e:
            dev.write(0x1800 + k, 5, "H", 1)
        assert e.value.abort_code == 0x06090032
        assert dev.read(0x1800 + k, 5, "H") == 10
    dev.run("transparent")
    t0 = bench.rig.now_us()
    dev.record(1.0)
    assert dev.state == "running" and dev.faults == []
    assert 990 <= len(wire.since(t0, 0x190)) <= 1010
    dev.halt()
    dev.write(0x1800, 5, "H", 10)


@pytest.mark.parametrize("mcu", CONFIGS)
def test_nmt_stop_of_the_controller_halts_it_and_halt_still_confirms(mcu):
    """NMT stop to node 0x10 while a mode runs: STOPPED serves no SDO, so the
    device ends the mode itself (READY, no fault). The client's halt() starts it
    again (its heartbeat says STOPPED) and is confirmed; a reset of the controller's
    communication keeps the machine as it is."""
    bench, dev, wire = make(mcu)
    dev.run("transparent")
    dev.record(0.1)
    hostile = HostileNode(bench.rig)
    hostile.nmt(0x02, 0x10)
    dev.record(0.25)                      # its heartbeat says 0x04
    assert bench.device.state == "ready" and bench.device.fault_names == []
    dev.halt()
    assert dev.state == "ready"
    dev.run("transparent")
    hostile.nmt(0x82, 0x10)
    dev.record(0.2)
    assert dev.state == "running"
    dev.halt()
