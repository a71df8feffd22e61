import time

import can
import pytest

from gard_emulator.canbus import CanBus, FrameRule, frame_bits
from gard_emulator.clock import Clock
from gard_emulator.seeding import UniformBlock, stream


def _bus():
    c = Clock()
    b = CanBus(c, 1_000_000)
    return c, b


def test_frame_occupies_the_wire_for_its_bit_time():
    c, b = _bus()
    tx = b.port("tx")
    rx = b.port("rx", queue=True)
    seen = []
    b.add_monitor(lambda t, cid, data, who: seen.append((t, cid)))
    tx.send(0x181, bytes(6))
    c.run_until(94)
    assert rx.recv() is None                       # 95 bits at 1 Mbit/s: not there yet
    c.run_until(95)
    assert rx.recv() == (0x181, bytes(6))
    assert seen == [(frame_bits(6), 0x181)]
    assert frame_bits(0) == 47 and frame_bits(8) == 111


def test_lowest_identifier_wins_arbitration():
    c, b = _bus()
    a = b.port("a")
    z = b.port("z")
    rx = b.port("rx", queue=True)
    a.send(0x300, b"\x01")                          # starts at once: the wire is idle
    a.send(0x700, b"\x02")
    z.send(0x080, b"")
    z.send(0x181, b"\x03")
    c.run_until(10_000)
    order = []
    while (f := rx.recv()) is not None:
        order.append(f[0])
    assert order == [0x300, 0x080, 0x181, 0x700]


def test_sender_does_not_receive_its_own_frame_and_handlers_filter_ids():
    c, b = _bus()
    got = []
    dev = b.port("dev")
    dev.on(0x080, got.append)
    host = b.port("host", queue=True)
    host.send(0x080, b"")
    host.send(0x123, b"\x01")
    c.run_until(1000)
    assert got == [b""]
    assert host.recv() is None


def test_transmit_fifo_full_and_receive_overflow():
    c, b = _bus()
    tx = b.port("tx", tx_depth=2)
    rx = b.port("rx", queue=True, rx_depth=2)
    assert [tx.send(0x100 + i, b"") for i in range(4)] == [1, 1, 1, 0]   # first one is on the wire
    c.run_until(1000)
    assert rx.rx_overflows == 1
    assert [rx.recv()[0], rx.recv()[0], rx.recv()] == [0x100, 0x101, None]


def test_drop_and_delay_rules():
    c, b = _bus()
    tx = b.port("tx")
    rx = b.port("rx", queue=True)
    b.rules.append(FrameRule("drop", lambda cid: cid == 0x181))
    b.rules.append(FrameRule("delay", lambda cid: cid == 0x182, delay_us=500))
    tx.send(0x181, b"\x01")
    tx.send(0x182, b"\x02")
    c.run_until(499)
    assert rx.recv() is None
    c.run_until(500 + frame_bits(1))
    assert rx.recv() == (0x182, b"\x02")
    assert rx.recv() is None


def test_payload_corruption_flips_exactly_one_bit():
    c, b = _bus()
    tx = b.port("tx")
    rx = b.port("rx", queue=True)
    b.rules.append(FrameRule("corrupt", lambda cid: True, rng=UniformBlock(stream(1, "t"))))
    data = bytes([0x27, 0x06, 0, 0x10, 0, 0])
    tx.send(0x181, data)
    c.run_until(1000)
    cid, got = rx.recv()
    diff = int.from_bytes(got, "little") ^ int.from_bytes(data, "little")
    assert cid == 0x181 and bin(diff).count("1") == 1


def test_persistent_crc_errors_drive_the_sender_bus_off_then_it_recovers():
    c, b = _bus()
    tx = b.port("tx")
    rx = b.port("rx", queue=True)
    rule = FrameRule("crc", lambda cid: cid == 0x181)
    b.rules.append(rule)
    tx.send(0x181, bytes(6))
    c.run_until(4_000)                             # 32 x (95 + 20) us of failed attempts
    assert rx.recv() is None
    assert b.error_frames == 32                    # TEC += 8 per error: bus-off at 256
    assert tx.bus_off and tx.send(0x181, b"") == -1
    b.rules.remove(rule)
    c.run_until(6_000)                             # recovery after 128 x 11 recessive bits
    assert not tx.bus_off and tx.send(0x181, b"\x05") == 1
    c.run_until(7_000)
    assert rx.recv() == (0x181, b"\x05")


def test_intermittent_rule_needs_a_seeded_rng():
    with pytest.raises(ValueError, match="rng"):
        FrameRule("drop", lambda cid: True, probability=0.5)


def test_python_can_bridge_both_directions():
    c, b = _bus()
    dev = b.port("dev")
    seen = []
    dev.on(0x601, lambda data: (seen.append(data), dev.send(0x581, data[::-1])))
    bridge = b.attach_python_can("gard-test-bridge", poll_us=100)
    peer = can.Bus(interface="virtual", channel="gard-test-bridge")
    try:
        peer.send(can.Message(arbitration_id=0x601, data=b"\x01\x02", is_extended_id=False))
        time.sleep(0.01)
        c.run_until(2000)
        assert seen == [b"\x01\x02"]
        msg = peer.recv(1.0)
        assert msg.arbitration_id == 0x581 and bytes(msg.data) == b"\x02\x01"
    finally:
        peer.shutdown()
        b.detach_python_can()
    assert not bridge.port.enabled
