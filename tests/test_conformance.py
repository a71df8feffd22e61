"""CANopen conformance of the GARD controller (node 0x10) against an
independent master: the ``canopen`` package reads the generated EDS
(firmware/gard.eds, from firmware/od/objects.toml) and talks to the emulated
controller on a python-can virtual channel, as a PC would on an adapter.

Everything is checked from the EDS side: every entry's access, size and
limits, the CiA 301 abort codes (docs/device-od.md, "SDO abort codes"), the
PDO configuration, the heartbeat object, boot-up after every kind of reset
and no EMCY while STOPPED. The firmware's value checks live in
firmware/src/device_od.c; this is the test that fails when they and the one
description drift apart."""
import configparser
import math
import re
import struct
import uuid

import canopen
import pytest
from canopen.sdo.exceptions import SdoAbortedError

from pygard.device import od as device_od
from pygard.core import ControlParams, Controller, MotionRestrictionMap
from pygard.device import EDS, EmulatedBench

NODE = device_od.NODE_ID
FMT = {0x0005: "<B", 0x0006: "<H", 0x0007: "<I", 0x0004: "<i", 0x0008: "<f"}
NO_OBJECT, NO_SUB, WRITE_ONLY, READ_ONLY = 0x06020000, 0x06090011, 0x06010001, 0x06010002
LENGTH = (0x06070010, 0x06070012, 0x06070013)
INVALID, TOO_HIGH, TOO_LOW = 0x06090030, 0x06090031, 0x06090032
NO_DATA = 0x08000024

# Writes with effects beyond the value (commands, a move, a commit, an edit):
# their ranges are checked out of range only, never at the accepted bound.
COMMANDS = {(0x2010, 0), (0x2011, 0), (0x2012, 4), (0x2310, 7), (0x2320, 7)}
# The soft-zone width is written to a spring field: the bench's controller has
# none (0x08000022), and with one the field's cells bound it further (≤ 250
# cells, docs/device-od.md). Its limits are checked from outside only.
NEEDS_A_FIELD = {(0x2100, 14), (0x2100, 15)}


@pytest.fixture(scope="module")
def node():
    channel = f"gard-conf-{uuid.uuid4().hex[:8]}"
    ctrl = Controller(MotionRestrictionMap(2600, 2200, 0.25), ControlParams())
    with EmulatedBench(ctrl, channel=channel, factor=5.0) as bench:
        net = canopen.Network()
        net.connect(interface="virtual", channel=channel)
        n = canopen.RemoteNode(NODE, str(EDS))
        n.sdo.RESPONSE_TIMEOUT = 5.0  # the emulator shares a loaded machine
        net.add_node(n)
        n.bench = bench
        try:
            yield n
        finally:
            net.disconnect()


def entries(od):
    """Every (index, sub, variable) of the EDS."""
    out, seen = [], set()
    for index in sorted({o.index for o in od.values()}):
        obj = od[index]
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            out.append((index, 0, obj))
        else:
            for sub in sorted(obj.subindices):
                out.append((index, sub, obj[sub]))
    for index, sub, var in out:
        assert (index, sub) not in seen
        seen.add((index, sub))
    return out


def abort_of(fn, what=""):
    """The abort code fn's SDO request was answered with (a test failure
    naming `what` when it was answered otherwise or not at all)."""
    try:
        fn()
    except SdoAbortedError as e:
        return e.code
    except canopen.SdoCommunicationError as e:
        pytest.fail(f"{what}: {e}")
    pytest.fail(f"{what}: accepted")


def raw(var, value) -> bytes:
    return struct.pack(FMT[var.data_type], value)


def next_f32(v: float, up: bool) -> float:
    """The neighbouring float32 of v (up or down)."""
    b = struct.unpack("<i", struct.pack("<f", v))[0]
    if v == 0.0:
        return struct.unpack("<f", struct.pack("<i", 1 if up else -2147483647))[0]
    b += 1 if (v > 0) == up else -1
    return struct.unpack("<f", struct.pack("<i", b))[0]


def test_the_eds_is_what_the_generator_writes_and_names_every_pdo(node):
    od = node.object_dictionary
    with open(EDS) as f:
        text = f.read()
    tx = sum(1 for i in range(0x1800, 0x1A00) if i in od)
    rx = sum(1 for i in range(0x1400, 0x1600) if i in od)
    assert f"NrOfTXPDO={tx}" in text and f"NrOfRXPDO={rx}" in text
    assert tx == len(device_od.TPDOS) and rx == len(device_od.RPDOS)


def test_every_readable_entry_has_the_eds_size_and_write_only_entries_refuse_reads(node):
    checked = 0
    for index, sub, var in entries(node.object_dictionary):
        if "r" not in var.access_type:
            assert abort_of(lambda: node.sdo.upload(index, sub), f"{index:04X}:{sub}") == WRITE_ONLY
            continue
        if index == 0x1003 and sub > node.sdo.upload(0x1003, 0)[0]:
            # beyond the number of errors: no data (docs/device-od.md)
            assert abort_of(lambda: node.sdo.upload(index, sub)) == NO_DATA
            continue
        data = node.sdo.upload(index, sub)
        if var.data_type in FMT:
            assert len(data) == struct.calcsize(FMT[var.data_type]), f"{index:04X}:{sub} {var.name}"
            value = struct.unpack(FMT[var.data_type], data)[0]
            if var.data_type == 0x0008:
                assert math.isfinite(value), f"{index:04X}:{sub}"
        elif var.data_type == 0x0009:
            assert data.decode("ascii") == var.default, f"{index:04X}:{sub}"
        checked += 1
    assert checked > 150


def test_constants_and_the_pdo_configuration_read_back_as_the_eds_says(node):
    od = node.object_dictionary
    for index in [0x1000, 0x1014, 0x1018, 0x1200] + [i for i in range(0x1400, 0x1C00) if i in od]:
        for idx, sub, var in _one(od, index):
            if var.access_type != "ro" or var.data_type not in FMT:
                continue
            got = struct.unpack(FMT[var.data_type], node.sdo.upload(idx, sub))[0]
            assert got == var.default, f"{idx:04X}:{sub} {var.name}: device {got:#x}, EDS {var.default:#x}"
    # canopen's own reading of the PDO configuration (every comm and mapping
    # object over SDO) gives the EDS's maps
    node.tpdo.read()
    node.rpdo.read()
    for k, (cob, names) in enumerate(device_od.TPDOS, start=1):
        pdo = node.tpdo[k]
        assert pdo.cob_id == cob
        assert [(v.index, v.subindex) for v in pdo.map] == \
            [(device_od.ENTRIES[n].index, device_od.ENTRIES[n].sub) for n in names]
    for k, (cob, names) in enumerate(device_od.RPDOS, start=1):
        pdo = node.rpdo[k]
        assert pdo.cob_id == cob
        assert [(v.index, v.subindex) for v in pdo.map] == \
            [(device_od.ENTRIES[n].index, device_od.ENTRIES[n].sub) for n in names]


def test_the_tpdos_the_device_sends_are_what_the_eds_mapping_says(node):
    """canopen decodes every TPDO by the EDS's mapping: the frame has the
    mapping's length, and each mapped entry equals its SDO upload (the
    device standing still: read before and after the frame, kept when both
    agree; floats to 0.01 of their unit, the force being a noisy sample)."""
    node.tpdo.read(from_od=True)
    for k, (cob, names) in enumerate(device_od.TPDOS, start=1):
        pdo = node.tpdo[k]
        assert pdo.cob_id == cob
        pdo.subscribe()
        checked = 0
        for _ in range(20):
            before = [node.sdo.upload(v.index, v.subindex) for v in pdo.map]
            assert pdo.wait_for_reception(5.0) is not None, f"TPDO{k} (0x{cob:03X}) not received"
            frame = bytes(pdo.data)
            after = [node.sdo.upload(v.index, v.subindex) for v in pdo.map]
            assert len(frame) == sum(v.length for v in pdo.map) // 8, f"TPDO{k}: {frame.hex()}"
            decoded = [v.raw for v in pdo.map]
            for var, got, b0, b1 in zip(pdo.map, decoded, before, after):
                if b0 != b1 and var.od.data_type != 0x0008:
                    break                   # the device changed meanwhile: look again
                want = struct.unpack(FMT[var.od.data_type], b1)[0]
                if var.od.data_type == 0x0008:
                    assert math.isclose(got, want, abs_tol=0.5 if var.index == 0x2502 else 0.01), \
                        f"TPDO{k} {var.index:04X}:{var.subindex} {var.name}: frame {got}, SDO {want}"
                else:
                    assert got == want, f"TPDO{k} {var.index:04X}:{var.subindex} {var.name}: frame {got}, SDO {want}"
            else:
                checked += 1
            if checked:
                break
        assert checked, f"TPDO{k}: the device never stood still for a frame"


def _one(od, index):
    obj = od[index]
    if isinstance(obj, canopen.objectdictionary.ODVariable):
        return [(index, 0, obj)]
    return [(index, s, obj[s]) for s in sorted(obj.subindices)]


def test_read_only_entries_refuse_writes_and_stay_unchanged(node):
    for index, sub, var in entries(node.object_dictionary):
        if var.access_type != "ro" or var.data_type not in FMT:
            continue
        empty = index == 0x1003 and sub > node.sdo.upload(0x1003, 0)[0]
        before = bytes(struct.calcsize(FMT[var.data_type])) if empty else node.sdo.upload(index, sub)
        code = abort_of(lambda: node.sdo.download(index, sub, before), f"{index:04X}:{sub}")
        assert code == READ_ONLY, f"{index:04X}:{sub} {var.name}: {code:#010x}"


def test_missing_objects_and_sub_indices_and_wrong_lengths_get_their_abort_codes(node):
    od = node.object_dictionary
    missing = [i for i in (0x1002, 0x1005, 0x1019, 0x2003, 0x2505, 0x5FFF, 0x6000) if i not in od]
    assert missing
    for index in missing:
        assert abort_of(lambda: node.sdo.upload(index, 0)) == NO_OBJECT
        assert abort_of(lambda: node.sdo.download(index, 0, b"\0")) == NO_OBJECT
    for index in (0x1018, 0x2000, 0x2100, 0x2200):
        top = max(od[index].subindices)
        assert abort_of(lambda: node.sdo.upload(index, top + 1)) == NO_SUB
    for index, sub, var in entries(od):
        if "w" not in var.access_type or var.data_type not in FMT or (index, sub) in COMMANDS:
            continue
        n = struct.calcsize(FMT[var.data_type])
        before = node.sdo.upload(index, sub) if "r" in var.access_type else None
        for length in {n - 1, n + 1} - {0}:
            code = abort_of(lambda: node.sdo.download(index, sub, bytes(length), force_segment=length > 4),
                            f"{index:04X}:{sub} {var.name}, {length} bytes")
            assert code in LENGTH, f"{index:04X}:{sub} {var.name}, {length} bytes: {code:#010x}"
        if before is not None:
            assert node.sdo.upload(index, sub) == before


def eds_limits():
    """(LowLimit, HighLimit) of every EDS section, as numbers. canopen 2.4
    reads limits with int() and drops a REAL32's "0.25" or "1e-45", so
    the REAL32 limits come from the EDS text itself (an INI file)."""
    ini = configparser.ConfigParser(strict=False)
    ini.optionxform = str
    ini.read(EDS)
    out = {}
    for name in ini.sections():
        m = re.fullmatch(r"([0-9A-F]{4})(?:sub([0-9A-F]+))?", name)
        if m:
            sec = ini[name]
            lim = tuple(None if k not in sec else float(sec[k]) if not sec[k].lower().startswith(("0x", "-0x"))
                        else int(sec[k], 0) for k in ("LowLimit", "HighLimit"))
            out[(int(m.group(1), 16), int(m.group(2) or "0", 16))] = lim
    return out


def limited(od):
    """The writable fixed-size entries with an EDS range: (index, sub, var,
    low, high)."""
    limits = eds_limits()
    for index, sub, var in entries(od):
        if "w" not in var.access_type or var.data_type not in FMT:
            continue
        lo, hi = limits[(index, sub)]
        if var.data_type != 0x0008:  # canopen's own reading, where it has one
            assert (var.min, var.max) == tuple(None if v is None else int(v) for v in (lo, hi))
        if lo is not None or hi is not None:
            yield index, sub, var, lo, hi


def test_values_just_outside_the_eds_limits_are_refused_and_change_nothing(node):
    checked = 0
    for index, sub, var, low, high in limited(node.object_dictionary):
        before = node.sdo.upload(index, sub) if "r" in var.access_type else None
        bad = []
        if var.data_type == 0x0008:
            if low is not None:
                bad.append((next_f32(low, up=False), (TOO_LOW,)))
            if high is not None:
                bad.append((next_f32(high, up=True), (TOO_HIGH,)))
            bad.append((math.nan, (INVALID,)))
        else:
            lo, hi = {0x5: (0, 0xFF), 0x6: (0, 0xFFFF), 0x7: (0, 0xFFFFFFFF),
                      0x4: (-(1 << 31), (1 << 31) - 1)}[var.data_type]
            # an enumeration or a command answers "invalid value" (0x06090030)
            if low is not None and low > lo:
                bad.append((int(low) - 1, (TOO_LOW, INVALID)))
            if high is not None and high < hi:
                bad.append((int(high) + 1, (TOO_HIGH, INVALID)))
        for value, codes in bad:
            code = abort_of(lambda: node.sdo.download(index, sub, raw(var, value)), f"{index:04X}:{sub} = {value!r}")
            assert code in codes, f"{index:04X}:{sub} {var.name} = {value!r}: {code:#010x}"
            checked += 1
        if before is not None:
            assert node.sdo.upload(index, sub) == before, f"{index:04X}:{sub} changed by a refused write"
    assert checked > 60


def test_values_at_the_eds_limits_are_taken(node):
    """The bounds themselves are accepted (the EDS states the closed range the
    device takes; an open bound is written as its next float32), each entry
    put back afterwards."""
    checked = 0
    for index, sub, var, low, high in limited(node.object_dictionary):
        if (index, sub) in COMMANDS | NEEDS_A_FIELD or "r" not in var.access_type:
            continue
        if low == high:
            continue  # "write 0 to restart" of a measured value (0x1003:0, 0x2002:3/4)
        before = node.sdo.upload(index, sub)
        for bound in (low, high):
            if bound is None:
                continue
            if var.data_type != 0x0008:
                bound = int(bound)
            node.sdo.download(index, sub, raw(var, bound))
            got = struct.unpack(FMT[var.data_type], node.sdo.upload(index, sub))[0]
            assert got == pytest.approx(bound, rel=1e-6), f"{index:04X}:{sub} {var.name}"
            node.sdo.download(index, sub, before)
            checked += 1
    assert checked > 40


def test_heartbeat_object_takes_its_eds_range_and_resets_to_its_default(node):
    hb = node.object_dictionary[0x1017]
    assert node.sdo[0x1017].raw == hb.default
    node.sdo[0x1017].raw = hb.max
    assert node.sdo[0x1017].raw == hb.max
    node.nmt.state = "RESET COMMUNICATION"          # a communication object: its default again
    node.nmt.wait_for_bootup(5.0)
    assert node.sdo[0x1017].raw == hb.default


@pytest.fixture
def virtual():
    """The emulated controller and a canopen node on the rig's own bus, in
    virtual time (pygard.device.VirtualBench): NMT, heartbeat and EMCY only
    (canopen's SDO client waits in wall-clock time)."""
    from pygard.device import VirtualBench, _rig_network_class

    ctrl = Controller(MotionRestrictionMap(2600, 2200, 0.25), ControlParams())
    with VirtualBench(ctrl, seed=3) as bench:
        net = _rig_network_class()(bench.rig, name="conformance")
        n = canopen.RemoteNode(NODE, str(EDS))
        net.add_node(n)
        frames = []
        net.subscribe(0x700 + NODE, lambda cob, data, t: frames.append((t, bytes(data))))
        n.frames = frames
        n.rig, n.device = bench.rig, bench.device
        bench.rig.run_for(300_000)
        yield n
        net.disconnect()


@pytest.mark.parametrize("command", [0x81, 0x82], ids=["reset node", "reset communication"])
def test_boot_up_after_every_kind_of_reset(virtual, command):
    n = virtual
    assert n.frames and n.frames[-1][1] in (b"\x05", b"\x7f")      # heartbeats before
    n.frames.clear()
    n.nmt.send_command(command)
    n.rig.run_for(50_000)
    assert n.frames and n.frames[0][1] == b"\x00", f"no boot-up after {command:#x}: {n.frames[:3]}"
    n.rig.run_for(300_000)
    assert len(n.frames) >= 3 and all(d in (b"\x05", b"\x7f") for _, d in n.frames[1:])


def test_no_emcy_while_stopped_and_the_fault_is_told_on_leaving_it(virtual):
    from gard_emulator.faults import DriverFault

    n, seen = virtual, []
    n.emcy.add_callback(seen.append)
    n.nmt.send_command(0x02)                            # STOPPED
    n.rig.run_for(200_000)
    assert n.frames[-1][1] == b"\x04"
    fault = n.rig.faults.now(DriverFault(1))
    n.rig.run_for(500_000)
    assert n.device.faults, "the injected drive fault did not latch"
    assert seen == [], [hex(e.code) for e in seen]
    n.nmt.send_command(0x80)                            # PRE-OPERATIONAL
    n.rig.run_for(100_000)
    assert seen and seen[0].code != 0, "the fault latched in STOPPED is not told on leaving it"
    n.rig.faults.clear(fault)
