"""pygard.device on the virtual CAN bus: the PC drives the emulated GARD
controller (node 0x10) exactly as it would drive the real one, with the
python canopen package and the EDS kept in the repo."""
import struct
import zlib

import numpy as np
import pytest

from pygard.sim import experiments as E
from pygard import metrics
from pygard.core import ControlParams, Controller, MotionRestrictionMap, SpringForceMap
from pygard.device import EDS, EmulatedBench, GardDevice, GardDeviceError, encode_map

W, H, RES = 2600, 2200, 0.25


def workspace_map(small: MotionRestrictionMap) -> MotionRestrictionMap:
    """A shape's map placed on the device's full 650 x 550 mm grid."""
    from pygard.maps import onto_grid

    return onto_grid(small, W, H, RES)


@pytest.fixture(scope="module")
def dev():
    ctrl = Controller(MotionRestrictionMap(W, H, RES), ControlParams(path_speed_mm_s=40))
    with EmulatedBench(ctrl, channel="gard-test", factor=5.0) as bench:
        with GardDevice.connect("virtual", "gard-test") as d:
            d.start()
            d.wait_state("homing", "ready", timeout_s=20)
            if not d.homed:
                d.home()
            d.wait_state("ready", timeout_s=30)
            d.bench = bench
            yield d


def test_eds_parses_and_matches_what_the_firmware_answers(dev):
    import canopen

    od = canopen.import_od(str(EDS), 0x10)
    ident = od[0x1018]
    assert dev.read(0x1018, 2, "I") == ident[2].default == 0x47415244
    assert dev.read(0x1017, 0, "H") == od[0x1017].default
    for index, sub in ((0x2000, 1), (0x2100, 5), (0x2200, 1), (0x2300, 1)):
        assert index in od and sub in od[index]


def test_upload_run_edit_fault_reset_round_trip(dev):
    s = E.shape("circle")
    full = workspace_map(s.mrm)
    dt = dev.upload_map(full)
    info = dev.map_info()
    assert info["crc"] == zlib.crc32(encode_map(full)) and (info["width"], info["height"]) == (W, H)
    assert len(encode_map(full)) < 8000  # a real trajectory map is a few KB
    dev.set_params(path_speed_mm_s=40.0, path_dir_x=0.0, path_dir_y=1.0)
    dev.move_to(*s.start, speed_mm_s=100)
    dev.run("powered")
    tel = dev.record(1.5)
    assert len(tel) > 50 and set(tel.state.tolist()) == {5}
    assert metrics.distance_outside(s.mrm, tel.pos_mm).mean() <= 0.012
    # edit mid-run: erase an arc of the circle far from the handle, paint a chord
    gen = dev.map_info()["generation"]
    dev.edit_disc(225.0, 275.0, 8.0, permitted=False)
    assert dev.map_info()["generation"] == gen + 1
    assert dev.state == "running"
    # a fault: the host's e-stop -> protective stop, EMCY, exception on the next command
    dev.estop()
    dev.wait_state("protective_stop", timeout_s=5)
    with pytest.raises(GardDeviceError):
        dev.check_faults()
    assert "external" in dev.faults
    dev.record(0.3)  # the stop itself takes a moment
    p0 = np.array(dev.position_mm)
    dev.record(0.5)
    assert np.allclose(dev.position_mm, p0, atol=0.05)  # nothing moves until reset
    dev.reset_fault()
    dev.wait_state("ready", timeout_s=10)


def test_block_and_segmented_uploads_give_the_same_map(dev):
    """The map by SDO block download (the default: CRC-16 over the transfer, one
    acknowledgement per 7 segments) and by segmented download: the same map,
    and the drives keep running meanwhile (no fault)."""
    dev.wait_state("ready", timeout_s=10)
    m = workspace_map(E.shape("circle").mrm)
    dev.upload_map(m, block=False)
    seg = dev.map_info()
    dev.upload_map(m)
    blk = dev.map_info()
    assert blk["crc"] == seg["crc"] == zlib.crc32(encode_map(m))
    assert blk["generation"] == seg["generation"] + 1
    assert dev.state == "ready" and dev.faults == []


def test_tick_timing_object(dev):
    """0x2002: ticks counted at 1 kHz, the longest gap kept until the PC restarts it."""
    t0 = dev.tick_timing(restart=True)
    dev.record(0.2)
    t1 = dev.tick_timing()
    assert t1["ticks"] - t0["ticks"] >= 100       # 0.2 s of device time at 1 kHz, at least
    assert 1000 <= t1["max_gap_us"] < 2500         # no tick missed meanwhile
    assert t1["max_duration_us"] == 0              # virtual time stands still in C
    with pytest.raises(GardDeviceError) as e:
        dev.write(0x2002, 4, "I", 7)
    assert e.value.abort_code == 0x06090030


def test_platform_object_reports_the_boot(dev):
    assert dev.platform() == {"reset_cause": "power_on", "brown_out_level": None,
                              "readout_protection": None}
    with pytest.raises(GardDeviceError) as e:
        dev.write(0x2001, 1, "B", 5)
    assert e.value.abort_code == 0x06010002  # read-only


def test_bad_input_gets_the_documented_abort_and_changes_nothing(dev):
    dev.wait_state("ready", timeout_s=10)
    before = dev.map_info()
    # corrupt upload: wrong CRC -> 0x05040004, map intact
    s = workspace_map(E.shape("circle").mrm)
    with pytest.raises(GardDeviceError) as e:
        dev.upload_map(s, crc=0x12345678)
    assert e.value.abort_code == 0x05040004 and dev.map_info() == before
    # malformed stream with a correct CRC -> 0x08000020, map intact
    junk = bytes([1, 5, 0xFF, 0xFF, 0xFF, 0xFF])
    with pytest.raises(GardDeviceError) as e:
        dev.upload_map(s, data=junk, crc=zlib.crc32(junk))
    assert e.value.abort_code == 0x08000020 and dev.map_info() == before
    # out-of-range parameters
    with pytest.raises(GardDeviceError) as e:
        dev.set_params(mass_kg=-3.0)
    assert e.value.abort_code in (0x06090030, 0x06090032)
    with pytest.raises(GardDeviceError) as e:
        dev.write(0x2011, 0, "B", 9)  # no such mode
    assert e.value.abort_code == 0x06090031
    with pytest.raises(GardDeviceError) as e:
        dev.write(0x2000, 1, "B", 3)  # read-only
    assert e.value.abort_code == 0x06010002
    with pytest.raises(GardDeviceError) as e:
        dev.read(0x2999, 0, "B")
    assert e.value.abort_code == 0x06020000
    # no command exceeds the clinician limits
    limit = dev.get_limit("max_speed_mm_s")
    with pytest.raises(GardDeviceError) as e:
        dev.set_params(path_speed_mm_s=limit + 10.0)
    assert e.value.abort_code == 0x06090031
    assert dev.get_param("path_speed_mm_s") <= limit
    dev.set_limits(max_speed_mm_s=100.0)  # allowed in READY
    assert dev.get_limit("max_speed_mm_s") == pytest.approx(100.0)
    assert dev.map_info() == before


def test_pc_heartbeat_loss_in_a_mode_is_a_host_link_fault(dev):
    """The device consumes the PC's heartbeat (0x1016): a running mode ends in
    a protective stop with HOST_LINK when the PC goes silent, the reset is
    refused until it is back. The emulator runs `factor` times faster than the
    wall clock: the consumer time is given in device time."""
    dev.wait_state("ready", timeout_s=10)
    factor = 5.0
    period_s = 0.05
    consumer_ms = int(10 * period_s * 1000 * factor)  # 0.5 s wall
    try:
        dev.start_heartbeat(period_s=period_s, consumer_ms=consumer_ms)
        assert dev.read(0x1016, 1, "I") == (0x7F << 16) | consumer_ms
        dev.run("transparent")
        dev.record(1.0)  # 2 consumer times with the PC alive: still running
        assert dev.state == "running" and not dev.host_heartbeat_missing
        dev.stop_heartbeat()  # the PC dies
        dev.wait_state("protective_stop", timeout_s=5)
        assert "host_link" in dev.faults
        with pytest.raises(GardDeviceError):
            dev.check_faults()
        assert dev.host_heartbeat_missing
        with pytest.raises(GardDeviceError) as e:
            dev.reset_fault()  # refused while the heartbeat is still missing
        assert e.value.abort_code == 0x08000022 and dev.state == "protective_stop"
        dev.start_heartbeat(period_s=period_s, consumer_ms=consumer_ms)
        dev.record(0.3)
        assert not dev.host_heartbeat_missing
        dev.reset_fault()
        dev.wait_state("ready", timeout_s=10)
        assert dev.faults == []
    finally:
        dev.write(0x1016, 1, "I", 0, raise_faults=False)  # off again for the tests that follow
        dev.stop_heartbeat()


def test_command_line_talks_to_the_device(dev, tmp_path, capsys):
    """`gard device ...` on the same virtual channel as the fixture's device."""
    import json

    from pygard.cli import main

    assert main(["device", "status", "--interface", "virtual", "--channel", "gard-test"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert st["homed"] and st["state"] in ("ready", "running", "protective_stop")
    m = workspace_map(E.shape("circle").mrm)
    m.save(tmp_path / "c.npz")
    assert main(["device", "upload", str(tmp_path / "c.npz"), "--interface", "virtual",
                 "--channel", "gard-test"]) == 0
    up = json.loads(capsys.readouterr().out)
    assert up["map"]["crc"] == zlib.crc32(encode_map(m))
    assert main(["device", "record", "0.3", str(tmp_path / "t.npz"), "--interface", "virtual",
                 "--channel", "gard-test"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["rows"] > 0 and np.load(tmp_path / "t.npz")["pos_mm"].shape[1] == 2
    assert main(["device", "run", "--interface", "virtual", "--channel", "gard-test"]) == 2  # no mode
    assert "run needs a mode" in capsys.readouterr().err


def test_mcu_configured_device_queues_edits_and_the_client_waits():
    """The firmware as the STM32F405 port runs it (queued map work, one ADC
    word per tick): a commit rebuilds the spring field in the main loop, a
    run-time edit is painted there (0x2320:8 tells when), and the client's
    edit calls return once the edit is in the map."""
    s = E.shape("circle")
    mrm = MotionRestrictionMap(W, H, RES)
    # the port's field: 12 mm zone at 1 mm cells (shift 2)
    ctrl = Controller(mrm, ControlParams(path_speed_mm_s=40), spring=SpringForceMap(mrm, 12.0, shift=2))
    with EmulatedBench(ctrl, channel="gard-mcu", factor=5.0, mcu=True) as bench:
        assert bench.device.cfg.spring_staged == 1 and bench.device.cfg.adc.words_per_poll == 1
        with GardDevice.connect("virtual", "gard-mcu") as d:
            d.start()
            d.wait_state("homing", "ready", timeout_s=20)
            if not d.homed:
                d.home()
            d.wait_state("ready", timeout_s=30)
            before = d.map_info()
            with pytest.raises(GardDeviceError) as e:  # found by the main loop, reported alike
                d.upload_map(workspace_map(s.mrm), crc=0x12345678)
            assert e.value.abort_code == 0x05040004 and d.map_info() == before
            d.upload_map(workspace_map(s.mrm))
            assert d.read(0x2310, 10, "I") == 0 and d.map_info()["generation"] == before["generation"] + 1
            d.move_to(*s.start, speed_mm_s=100)
            d.run("aan_soft")  # accepted once the staged rebuild made the field valid
            tel = d.record(0.5)
            assert d.state == "running" and set(tel.state.tolist()) == {5}
            gen = d.map_info()["generation"]
            d.edit_rect(200.0, 250.0, 250.0, 300.0, permitted=False)  # the arc at x = 225
            assert d.edit_status() == d.EDIT_DONE
            assert d.map_info()["generation"] == gen + 1
            d.edit_disc(225.0, 275.0, 4.0, permitted=True)  # the next edit waits its turn
            assert d.map_info()["generation"] == gen + 2
            assert d.state == "running" and d.faults == []
            # the force channels deliver at the full rate, one word per tick
            tel = d.record(0.5)
            assert np.isfinite(tel.force_n).all()
            d.halt()


# -- the client itself: matched answers, bounded record, closed, bad interface ----------------
def test_unknown_interface_is_a_clear_error():
    from pygard.errors import GardInvalidArgument

    with pytest.raises(GardInvalidArgument, match="unknown CAN interface 'nonsense'.*socketcan"):
        GardDevice.connect("nonsense", "x")
    with pytest.raises(GardInvalidArgument, match="unknown CAN interface"):
        GardDevice.connect(None, "x")


def test_an_interface_that_cannot_be_opened_is_a_clear_error():
    from pygard.errors import GardIOError

    with pytest.raises(GardIOError, match="cannot open CAN interface 'socketcan' channel 'gardnone9'"):
        GardDevice.connect("socketcan", "gardnone9")


@pytest.mark.parametrize("seconds", [float("nan"), float("inf"), -1.0, 0.0, 1e9, 3600.5, "5", True, None])
def test_record_seconds_are_validated(seconds):
    import canopen

    from pygard.device import RECORD_MAX_S
    from pygard.errors import GardInvalidArgument

    dev = GardDevice(canopen.Network())
    assert RECORD_MAX_S == 3600.0
    with pytest.raises(GardInvalidArgument, match="record"):
        dev.record(seconds)


def test_every_method_after_close_raises():
    """close() ends the client: nothing reports success afterwards (issue 10:
    home() after close() did)."""
    import canopen

    from pygard.errors import GardStateError

    dev = GardDevice(canopen.Network())
    dev.close()
    dev.close()  # idempotent
    calls = [lambda: dev.home(), lambda: dev.halt(), lambda: dev.tare(), lambda: dev.reset_fault(),
             lambda: dev.estop(), lambda: dev.run("powered"), lambda: dev.state, lambda: dev.faults,
             lambda: dev.homed, lambda: dev.start(), lambda: dev.read(0x2000, 1, "B"),
             lambda: dev.write(0x2100, 1, "f", 10.0), lambda: dev.set_params(mass_kg=2.0),
             lambda: dev.set_limits(max_speed_mm_s=50.0), lambda: dev.get_param("mass_kg"),
             lambda: dev.upload_map(MotionRestrictionMap(64, 64, 1.0)), lambda: dev.map_info(),
             lambda: dev.edit_disc(10, 10, 2), lambda: dev.move_to(10, 10, wait_s=None),
             lambda: dev.record(0.1), lambda: dev.start_heartbeat(),
             lambda: dev.send_leading_point(1, 2), lambda: dev.send_game_target(1, 2),
             lambda: dev.tick_timing(), lambda: dev.platform(), lambda: dev.wait_state("ready")]
    for call in calls:
        with pytest.raises(GardStateError, match="closed"):
            call()


def test_the_client_takes_only_answers_to_its_own_request():
    """MatchingSdoClient on frames fed by hand (canopen's own test style): stray
    aborts and answers to other requests are dropped, the right answer passes."""
    import struct as st

    import canopen

    dev = GardDevice(canopen.Network())
    c = dev.node.sdo
    sent = []
    c.network.send_message = lambda cid, data, remote=False: sent.append(bytes(data))
    c._expect(st.pack("<BHB4x", 0x40, 0x2000, 1))               # upload 0x2000:1
    for frame in (st.pack("<BHBI", 0x80, 0x2999, 0, 0x06020000),  # stray abort
                  st.pack("<BHB4x", 0x60, 0x2000, 1),             # a download answer
                  st.pack("<BHBB3x", 0x4F, 0x2001, 1, 3),          # another object's value
                  b"\x4f\x00\x20"):                               # short
        c.on_response(0x590, frame, 0.0)
    assert c.responses.empty() and c.stray == 4
    c.on_response(0x590, st.pack("<BHBB3x", 0x4F, 0x2000, 1, 4), 0.0)
    assert c.responses.get_nowait()[4] == 4
    assert c.on_response(0x590, st.pack("<BHBB3x", 0x4F, 0x2000, 1, 4), 0.0) is None and c.stray == 5
    # segmented download: the segment answer must carry our toggle
    c._expect(st.pack("<BHBI", 0x21, 0x2311, 0, 20))
    c.on_response(0x590, st.pack("<BHB4x", 0x60, 0x2311, 0), 0.0)
    c._expect(bytes([0x10]) + bytes(7))                            # toggle 1
    c.on_response(0x590, bytes([0x20]) + bytes(7), 0.0)            # toggle 0: not ours
    c.on_response(0x590, bytes([0x30]) + bytes(7), 0.0)
    assert [c.responses.get_nowait()[0] for _ in range(2)] == [0x60, 0x30]
    # an abort naming the transfer is its answer
    c._expect(st.pack("<BHB4x", 0x40, 0x1008, 0))
    c.on_response(0x590, st.pack("<BHBI", 0x80, 0x1008, 0, 0x08000022), 0.0)
    assert c.responses.get_nowait()[0] == 0x80
    # our own abort names the transfer (canopen sends 0000:00)
    c._expect(st.pack("<BHBI", 0xC6, 0x2311, 0, 100))
    c.abort(0x05040000)
    assert sent[-1] == st.pack("<BHBI", 0x80, 0x2311, 0, 0x05040000)
