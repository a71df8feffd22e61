"""SDO server and object dictionary, byte-exact (the style of canopen's test_sdo)."""

import struct

import canopen
import pytest
from emu_helpers import boot, sdo, sdo_read, sdo_write

from gard_emulator import contract as C
from gard_emulator.od import ObjectDictionary, SdoAbort, UNSIGNED16, VISIBLE_STRING
from gard_emulator.sdo import SdoServer

N = C.NODE_X


def test_expedited_upload_and_download(rig):
    boot(rig)
    assert sdo(rig, N, bytes.fromhex("4000100000000000")) == bytes.fromhex("4300100092010200")
    assert sdo_write(rig, N, 0x1017, 0, 250, 2) is None
    assert sdo_read(rig, N, 0x1017) == 250
    assert sdo_write(rig, N, 0x607C, 0, -1234, 4) is None
    assert sdo_read(rig, N, 0x607C, signed=True) == -1234


def test_segmented_upload_of_the_device_name(rig):
    boot(rig)
    name = rig.drives[N].config.device_name.encode()
    r = sdo(rig, N, bytes.fromhex("4008100000000000"))
    assert r[0] == 0x41 and struct.unpack_from("<I", r, 4)[0] == len(name)
    got, toggle = b"", 0
    while True:
        r = sdo(rig, N, bytes([0x60 | (toggle << 4)]) + bytes(7))
        assert (r[0] >> 4) & 1 == toggle
        n = (r[0] >> 1) & 7
        got += r[1:8 - n]
        toggle ^= 1
        if r[0] & 1:
            break
    assert got == name


def test_toggle_error_aborts_the_transfer(rig):
    boot(rig)
    sdo(rig, N, bytes.fromhex("4008100000000000"))
    r = sdo(rig, N, bytes([0x70]) + bytes(7))                  # toggle 1 first: wrong
    assert r[0] == 0x80 and struct.unpack_from("<I", r, 4)[0] == 0x05030000


@pytest.mark.parametrize("index,sub,value,size,code", [
    (0x1234, 0, 1, 1, 0x06020000),        # no such object
    (0x1018, 9, 1, 4, 0x06090011),        # no such sub-index
    (0x6041, 0, 1, 2, 0x06010002),        # statusword is read-only
    (0x6060, 0, 1, 1, 0x06090030),        # profile position mode is not supported
    (0x6098, 0, 35, 1, 0x06090030),       # only homing methods 17/18
    (0x1017, 0, 1, 4, 0x06070012),        # u16 written with 4 bytes
])
def test_abort_codes(rig, index, sub, value, size, code):
    boot(rig)
    assert sdo_write(rig, N, index, sub, value, size) == code


def test_pdo_mapping_rules(rig):
    boot(rig)
    # a valid PDO cannot be remapped
    assert sdo_write(rig, N, 0x1A00, 0, 0, 1) == 0x06010000
    assert sdo_write(rig, N, 0x1800, 1, 0xC0000181, 4) is None         # invalidate TPDO1
    assert sdo_write(rig, N, 0x1A00, 1, 0x60640020, 4) == 0x06010000   # count must be 0 first
    assert sdo_write(rig, N, 0x1A00, 0, 0, 1) is None
    assert sdo_write(rig, N, 0x1A00, 1, 0x60400010, 4) is None         # controlword is rw, mappable
    assert sdo_write(rig, N, 0x1A00, 2, 0x10000020, 4) == 0x06040041   # 0x1000 is not mappable
    assert sdo_write(rig, N, 0x1A00, 2, 0x60640010, 4) == 0x06040041   # wrong length for 0x6064
    for k, m in enumerate([0x60640020, 0x606C0020, 0x60410010], 1):
        assert sdo_write(rig, N, 0x1A00, k, m, 4) is None
    assert sdo_write(rig, N, 0x1A00, 0, 3, 1) == 0x06040042            # 80 bits > 64
    assert sdo_write(rig, N, 0x1A00, 0, 2, 1) is None
    assert sdo_write(rig, N, 0x1800, 1, 0x40000181, 4) is None         # valid again
    assert sdo_read(rig, N, 0x1A00, 0) == 2
    assert sdo_write(rig, N, 0x1400, 1, 0x00000222, 4) == 0x06090030   # valid PDO: COB-ID fixed


def test_rpdo_cannot_map_read_only_objects(rig):
    boot(rig)
    assert sdo_write(rig, N, 0x1400, 1, 0x80000201, 4) is None
    assert sdo_write(rig, N, 0x1600, 0, 0, 1) is None
    assert sdo_write(rig, N, 0x1600, 1, 0x60410010, 4) == 0x06040041


def test_sdo_silent_before_boot_and_in_stopped(rig):
    rig.can_send(C.COB_SDO_RX + N, bytes.fromhex("4000100000000000"))
    rig.run_for(1000)
    assert rig.can_receive() is None                               # still initialising
    boot(rig)
    rig.can_send(C.COB_NMT, bytes([0x02, N]))                      # NMT stop
    rig.run_for(500)
    rig.can_send(C.COB_SDO_RX + N, bytes.fromhex("4000100000000000"))
    rig.run_for(1000)
    assert rig.can_receive() is None


def test_eds_export_loads_in_canopen_with_the_drive_defaults(rig, tmp_path):
    path = tmp_path / "drive.eds"
    path.write_text(rig.drives[N].od.eds())
    od = canopen.import_od(str(path), N)
    assert od[0x6041].data_type == canopen.objectdictionary.UNSIGNED16
    assert od[0x60FF].pdo_mappable and not od[0x1000].pdo_mappable
    assert od[0x1800][1].default == 0x40000181
    assert od[0x1A00][1].default == 0x60410010
    assert od[0x1600][2].default == 0x60FF0020
    assert od[0x6502].default & (1 << 8)                           # CSV supported
    assert od[0x1008].data_type == canopen.objectdictionary.VISIBLE_STRING


def test_server_alone_on_a_tiny_dictionary():
    od = ObjectDictionary("t")
    od.var(0x2000, "u16", UNSIGNED16, "rw", 7, high=100)
    od.var(0x2001, "name", VISIBLE_STRING, "rw", "")
    out = []
    srv = SdoServer(od, out.append)
    srv.on_request(bytes.fromhex("2B002000C8000000"))               # 200 > high limit
    assert out[-1] == bytes.fromhex("8000200031000906")
    # segmented download of a 10-byte string
    srv.on_request(bytes.fromhex("210120000A000000"))
    assert out[-1][0] == 0x60
    srv.on_request(b"\x00" + b"GARD-EM")
    assert out[-1][0] == 0x20
    srv.on_request(bytes([0x10 | (4 << 1) | 1]) + b"U-1" + bytes(4))
    assert out[-1][0] == 0x30
    assert od.value(0x2001) == "GARD-EMU-1"
    with pytest.raises(SdoAbort):
        od.write(0x2000, 0, b"\x01")
