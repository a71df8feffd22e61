"""The package's layout as a user relies on it: the device client speaks in the
object dictionary's names (never in raw indices), its COB-IDs and limit pairs
agree with the generated dictionary."""
import io
import tokenize
from pathlib import Path

import pytest

from pygard import device
from pygard.device import od as device_od

PYGARD = Path(device.__file__).resolve().parent.parent
# The client and the app: everything that talks to a device over CANopen.
CLIENT_FILES = [PYGARD / "device" / "__init__.py", PYGARD / "device" / "frontend.py", *sorted((PYGARD / "app").rglob("*.py"))]


def raw_indices(source: str) -> list:
    """Hex literals in code (not comments or strings) that look like object
    indices: four hex digits in CiA 301's object areas 0x1000..0x9FFF."""
    found = []
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type != tokenize.NUMBER:
            continue
        text = tok.string.lower().replace("_", "")
        if text.startswith("0x") and len(text) == 6 and 0x1000 <= int(text, 16) <= 0x9FFF:
            found.append((tok.start[0], tok.string))
    return found


def test_the_detector_finds_indices_in_code_and_not_in_words():
    src = 'x = dev.read(0x2000, 1, "B")  # 0x2001 in a comment\n"""0x2100 in a docstring"""\ny = 0xFFFF\n'
    assert raw_indices(src) == [(1, "0x2000")]


@pytest.mark.parametrize("path", CLIENT_FILES, ids=lambda p: str(p.relative_to(PYGARD)))
def test_no_raw_object_index_in_the_client(path):
    found = raw_indices(path.read_text())
    assert not found, (f"{path.name}: raw object indices {found}; use the generated names "
                       "(pygard.device.od.ENTRIES: dev.get(name), dev.set(name, value))")


def test_cob_ids_agree_with_the_generated_dictionary():
    assert device.tpdo_cob_ids(device.NODE_ID) == tuple(cob for cob, _ in device_od.TPDOS)
    assert tuple(c + device.NODE_ID for c in device.COB_RPDO) == tuple(cob for cob, _ in device_od.RPDOS)


def test_each_limit_is_paired_with_the_device_bound_of_the_same_sub_index():
    assert set(device.DEVICE_LIMITS) == set(device_od.LIMITS)
    own_index = {device_od.ENTRIES[n].index for n in device.DEVICE_LIMITS.values()}
    assert len(own_index) == 1 and own_index != {device_od.ENTRIES[device_od.LIMITS[0]].index}
    for limit, own in device.DEVICE_LIMITS.items():
        a, b = device_od.ENTRIES[limit], device_od.ENTRIES[own]
        assert (a.sub, a.fmt, a.unit) == (b.sub, b.fmt, b.unit)
        assert b.access == "ro"


def test_an_unknown_object_name_is_refused_with_its_name():
    from pygard.errors import GardInvalidArgument

    with pytest.raises(GardInvalidArgument, match="no_such_object"):
        device._entry("no_such_object")


@pytest.fixture(scope="module")
def bench_dev():
    from pygard import ControlParams, Controller
    from pygard.device import VirtualBench
    from pygard.sim.experiments import shape

    bench = VirtualBench(Controller(shape("circle").mrm, ControlParams()))
    dev = bench.connect()
    dev.start()
    dev.wait_state("homing", "ready", timeout_s=20)
    yield dev
    bench.close()


def _canopen_var(dev, e):
    """canopen's own variable for an entry (its type from the EDS)."""
    from canopen.sdo import SdoVariable

    obj = dev.node.sdo[e.index]
    return obj if isinstance(obj, SdoVariable) else obj[e.sub]


def test_named_reads_equal_canopens_reads_through_the_eds(bench_dev):
    """dev.get(name) decodes what canopen (an independent master, reading the
    types from the EDS) decodes for the same object."""
    dev = bench_dev
    readable = [n for n, e in device_od.ENTRIES.items() if e.access != "wo" and e.fmt is not None]
    assert len(readable) > 80
    for name in readable:
        e = device_od.ENTRIES[name]
        if name in ("ticks", "last_duration_us", "max_gap_us"):   # they change between two reads
            continue
        ours, theirs = dev.get(name), _canopen_var(dev, e).raw
        assert ours == pytest.approx(theirs, rel=1e-7, abs=0), name
    assert set(dev.device_limits()) == set(device_od.LIMITS)
    assert all(v > 0 for k, v in dev.device_limits().items() if k.startswith("max_"))


def test_named_writes_reach_the_device_and_domains_are_refused(bench_dev):
    from pygard.errors import GardInvalidArgument

    dev = bench_dev
    dev.set("heartbeat_ms", 250)
    assert _canopen_var(dev, device_od.ENTRIES["heartbeat_ms"]).raw == 250 == dev.get("heartbeat_ms")
    with pytest.raises(GardInvalidArgument, match="map_data"):
        dev.set("map_data", b"\x01")
    with pytest.raises(GardInvalidArgument, match="recovery_speed"):
        dev.get_param("recovery_speed")
