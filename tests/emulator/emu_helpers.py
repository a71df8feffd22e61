"""Test equipment at the rig's interfaces: byte-level CANopen requests on the controller port
(one SDO or NMT frame at a time; the master that boots and runs the drives is the firmware), and
the ADS1232s read at their pins."""

import struct
from typing import List, Optional, Tuple

from gard_emulator import contract as C


def _stash(rig) -> List[Tuple[int, bytes]]:
    return rig.__dict__.setdefault("_test_stash", [])


def drain(rig) -> List[Tuple[int, bytes]]:
    """Every frame received so far (including those an SDO exchange set aside)."""
    out = _stash(rig)[:]
    _stash(rig).clear()
    while (f := rig.can_receive()) is not None:
        out.append(f)
    return out


def sdo(rig, node: int, request: bytes, wait_us: int = 1000) -> bytes:
    """Send one SDO request and return the server's 8-byte response; other frames are kept for drain()."""
    assert rig.can_send(C.COB_SDO_RX + node, request) == 1
    rig.run_for(wait_us)
    answers = []
    while (f := rig.can_receive()) is not None:
        if f[0] == C.COB_SDO_TX + node:
            answers.append(f[1])
        else:
            _stash(rig).append(f)
    assert len(answers) == 1, answers
    return answers[0]


def sdo_write(rig, node: int, index: int, sub: int, value: int, size: int) -> Optional[int]:
    """Expedited download; None on success, the abort code otherwise."""
    cmd = 0x23 | ((4 - size) << 2)
    payload = value.to_bytes(size, "little", signed=value < 0) + bytes(4 - size)
    r = sdo(rig, node, struct.pack("<BHB", cmd, index, sub) + payload)
    if r[0] == 0x80:
        return struct.unpack_from("<I", r, 4)[0]
    assert r[0] == 0x60 and r[1:4] == struct.pack("<HB", index, sub), r.hex()
    return None


def sdo_read(rig, node: int, index: int, sub: int = 0, signed: bool = False):
    """Expedited upload; the value, or ('abort', code)."""
    r = sdo(rig, node, struct.pack("<BHB", 0x40, index, sub) + bytes(4))
    if r[0] == 0x80:
        return ("abort", struct.unpack_from("<I", r, 4)[0])
    assert r[0] & 0xE3 == 0x43, r.hex()
    n = 4 - ((r[0] >> 2) & 3)
    return int.from_bytes(r[4:4 + n], "little", signed=signed)


def boot(rig) -> None:
    rig.run_until(rig.config.drive.boot_us + 1000)
    drain(rig)


def nmt(rig, cs: int, node: int = 0) -> None:
    rig.can_send(C.COB_NMT, bytes([cs, node]))
    rig.run_for(200)


def controlword(rig, node: int, cw: int) -> None:
    assert sdo_write(rig, node, 0x6040, 0, cw, 2) is None


def statusword(rig, node: int) -> int:
    return sdo_read(rig, node, 0x6041)


def enable(rig, node: int, mode: int = C.MODE_CSV) -> None:
    """Power relay closed, mode set, NMT operational, controlword sequence to operation enabled."""
    rig.gpio_write(C.DRIVE_ENABLE, 1)
    assert sdo_write(rig, node, 0x6060, 0, mode, 1) is None
    nmt(rig, 0x01, node)
    for cw in (0x06, 0x07, 0x0F):
        controlword(rig, node, cw)
    assert statusword(rig, node) & 0x6F == 0x27


def sync(rig, n: int = 1, period_us: int = 1000) -> List[Tuple[int, bytes]]:
    """Send ``n`` SYNCs one period apart; return every frame received meanwhile."""
    got = []
    for _ in range(n):
        rig.can_send(C.COB_SYNC, b"")
        rig.run_for(period_us)
        got += drain(rig)
    return got


# -- the ADS1232s at their pins (SBAS350: DRDY/DOUT low = data ready, 24 bits MSB first
#    on SCLK rising edges, a 25th pulse forces DOUT high, a 26th starts the offset calibration)
def adc_power_up(rig) -> None:
    """80 SPS, gain 128, out of power-down (the firmware's start-up pin levels)."""
    for pin in (C.ADC_SPEED, C.ADC_GAIN0, C.ADC_GAIN1, C.ADC_PDWN):
        rig.gpio_write(pin, 1)


def read_adc_word(rig, channel: str, pulses: int = 25) -> int:
    """Clock one conversion out of ADC ``channel`` ("x", "y", "z"): the signed 24-bit code."""
    sclk, dout = C.ADC_PINS[channel]
    v = 0
    for i in range(pulses):
        rig.gpio_write(sclk, 1)
        if i < 24:
            v = (v << 1) | rig.gpio_read(dout)
        rig.gpio_write(sclk, 0)
    return v - (1 << 24) if v & 0x800000 else v


def adc_words(rig, duration_us: int, step_us: int = 100) -> dict:
    """Every conversion of the three ADCs for ``duration_us``, polled every ``step_us``; the
    first of each is read with 26 pulses (offset calibration) and not kept."""
    codes = {k: [] for k in C.ADC_PINS}
    first = rig.__dict__.setdefault("_test_adc_first", {k: True for k in C.ADC_PINS})
    end = rig.now_us() + duration_us
    while rig.now_us() < end:
        for k, (_sclk, dout) in C.ADC_PINS.items():
            if rig.gpio_read(dout) == 0:
                if first[k]:
                    read_adc_word(rig, k, pulses=26)
                    first[k] = False
                else:
                    codes[k].append(read_adc_word(rig, k))
        rig.run_for(step_us)
    return codes
