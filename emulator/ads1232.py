"""Pin-level model of the TI ADS1232 24-bit delta-sigma ADC (SBAS350).

Pins: SCLK (in), DRDY/DOUT (out), PDWN, SPEED, GAIN0/GAIN1 (in).  The
model reacts synchronously to SCLK edges, as the HIL contract says:
after rising edge n = 1..24 DOUT shows bit 24-n of the conversion word (MSB
first, two's complement); the 25th rising edge forces DOUT high until new
data; the 26th starts an offset calibration (no data for ``t_cal``).  With
only 24 edges DOUT keeps the last bit until ``t_update`` before the next
conversion, then goes high (SBAS350 data-retrieval timing).  A conversion
that completes while a read is in progress overwrites the output register:
the remaining bits come from the new word (``corrupted_reads`` counts it).

SCLK held high for ``t_standby`` puts the chip into standby (DOUT high,
conversions stop); taking SCLK low wakes it and the first data arrive after
``t_settle``.  PDWN low powers it down; rising PDWN powers it up with the
same settling.  A change of SPEED or gain restarts the digital filter with
settling, like a channel change.

The digital filter is sinc^4, modelled at conversion-period resolution:
each output is the (1, 11, 11, 1)/24 weighted sum of the input averaged over
the last four conversion periods (the integral of the cubic B-spline over
each period), each average approximated by the mid-period sample.  So a
step needs four conversions to settle, as in SBAS350 Figure "settling".

Noise is white Gaussian, input referred, per gain and data rate; the
internal offset is drawn per chip and removed, down to a small residual, by
the 26-SCLK calibration.  Output clips at 0x7FFFFF / 0x800000.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from .clock import Clock
from .seeding import NormalBlock

__all__ = ["ADS1232Config", "ADS1232", "to_signed24"]

FS_CODE = 0x7FFFFF


def to_signed24(word: int) -> int:
    word &= 0xFFFFFF
    return word - 0x1000000 if word & 0x800000 else word


def _default_noise() -> Dict[Tuple[int, int], float]:
    # input-referred RMS noise in nV, keyed (gain, SPS).  The gain-128 / 80 SPS figure (44 nV) is
    # the design brief's; the others are our order-of-magnitude choices in the shape of SBAS350's table.
    return {(1, 10): 480.0, (1, 80): 1300.0, (2, 10): 300.0, (2, 80): 700.0,
            (64, 10): 20.0, (64, 80): 53.0, (128, 10): 17.0, (128, 80): 44.0}


@dataclass
class ADS1232Config:
    vref_v: float = 5.0
    noise_nv_rms: Dict[Tuple[int, int], float] = field(default_factory=_default_noise)
    offset_uv_max: float = 2.0          # internal offset, uniform in +-max, per chip
    calibrated_offset_nv_max: float = 20.0
    osc_tolerance: float = 0.002        # data-rate error, uniform in +-tol, per chip
    t_update_us: int = 50
    t_standby_us: Dict[int, int] = field(default_factory=lambda: {80: 12_460, 10: 99_700})
    t_settle_us: Dict[int, int] = field(default_factory=lambda: {80: 51_000, 10: 401_000})
    t_cal_us: Dict[int, int] = field(default_factory=lambda: {80: 103_000, 10: 801_000})

    def __post_init__(self) -> None:
        if self.vref_v <= 0:
            raise ValueError(f"VREF must be > 0 V, got {self.vref_v}")
        if not 0 <= self.osc_tolerance < 0.1:
            raise ValueError(f"oscillator tolerance must be in [0, 0.1), got {self.osc_tolerance}")


class ADS1232:
    """One ADS1232; ``input_v(t_us)`` gives the differential input voltage AINP - AINN."""

    FAULTS = (None, "stuck", "saturated", "disconnected", "dout_low")

    def __init__(self, clock: Clock, input_v: Callable[[int], float], rng: np.random.Generator,
                 config: Optional[ADS1232Config] = None, name: str = "adc"):
        self.clock = clock
        self.input_v = input_v
        self.config = c = config or ADS1232Config()
        self.name = name
        self._noise = NormalBlock(rng)
        self._osc = 1.0 + float(rng.uniform(-c.osc_tolerance, c.osc_tolerance))
        self._offset_v = float(rng.uniform(-c.offset_uv_max, c.offset_uv_max)) * 1e-6
        self._residual_rng = rng
        self._cal_v = 0.0
        self._cal_gain: Optional[int] = None
        # pins
        self._sclk = 0
        self._t_rise = 0
        self.powered = False
        self.sps = 10
        self.gain = 1
        # conversion state
        self._period = 0
        self._half = 0
        self.standby = False
        self.calibrating = False
        self._t_first = 0
        self._t_next = 0
        self._hist = []
        self._ev = None
        self._data = 0
        self._data_valid = False
        self._ready = False
        self._n = 0
        self._dout = 1
        self.fault: Optional[str] = None
        self.conversions = 0
        self.published = 0
        self.corrupted_reads = 0
        self.calibrations = 0
        self.last_code = 0
        self._refresh()

    # ------------------------------------------------------------ timing
    def _scaled(self, us: int) -> int:
        return int(round(us * self._osc))

    @property
    def period_us(self) -> int:
        return self._scaled(12_500 if self.sps == 80 else 100_000)

    def _start(self, delay_us: int) -> None:
        """(Re)start conversions; first data ready ``delay_us`` from now."""
        self.clock.cancel(self._ev)
        now = self.clock.now_us
        T = self.period_us
        self._period = T
        self._half = T // 2
        self._t_first = now + delay_us
        self._t_next = self._t_first
        self._hist = []
        self._ready = False
        self._data_valid = False
        self._n = 0
        s = self._t_first - self._half - 3 * T
        while s < now:
            s += T
        self._ev = self.clock.call_at(s, self._on_sample)

    def _stop(self) -> None:
        self.clock.cancel(self._ev)
        self._ev = None
        self._ready = False
        self._data_valid = False
        self._n = 0

    def _standby_due(self, now: int) -> bool:
        return self._sclk == 1 and now - self._t_rise >= self._t_sb

    def _enter_standby(self) -> None:
        self._set_standby(True)
        self.calibrating = False
        self._stop()

    def _set_standby(self, on: bool) -> None:
        self.standby = on
        self._refresh()

    def _refresh(self) -> None:
        """Cache the conditions the pin functions test on every call."""
        self._high = (not self.powered) or self.standby or self.fault == "disconnected"
        self._t_sb = self._scaled(self.config.t_standby_us[self.sps])
        self._t_upd = self.config.t_update_us

    def _on_sample(self) -> None:
        now = self.clock.now_us
        if self._standby_due(now):
            self._enter_standby()
            return
        h = self._hist
        h.append(self.input_v(now))
        if len(h) > 4:
            del h[0]
        self._ev = self.clock.call_at(now + self._half, self._on_convert)

    def _on_convert(self) -> None:
        now = self.clock.now_us
        if self._standby_due(now):
            self._enter_standby()
            return
        T = self._period
        self._t_next = now + T
        self._ev = self.clock.call_at(now + (T - self._half), self._on_sample)
        self.conversions += 1
        if now < self._t_first:
            return                           # filter still settling: DRDY stays high
        self.calibrating = False
        self._publish(self._convert())

    def _convert(self) -> int:
        c = self.config
        if self.fault == "stuck" and self._data_valid:
            return self._data
        h = self._hist
        while len(h) < 4:
            h.insert(0, h[0])
        v = (h[0] + 11.0 * (h[1] + h[2]) + h[3]) / 24.0
        v += self._noise.next() * c.noise_nv_rms.get((self.gain, self.sps), 44.0) * 1e-9
        v += self._offset_v
        if self._cal_gain == self.gain:
            v -= self._cal_v
        if self.fault == "saturated":
            v = 1.0
        lsb = 0.5 * c.vref_v / self.gain / FS_CODE
        code = int(round(v / lsb))
        if code > FS_CODE:
            code = FS_CODE
        elif code < -FS_CODE - 1:
            code = -FS_CODE - 1
        return code & 0xFFFFFF

    def _publish(self, word: int) -> None:
        self.last_code = to_signed24(word)
        self.published += 1
        n = self._n
        self._data = word
        was_valid = self._data_valid
        self._data_valid = True
        if 1 <= n <= 23 and was_valid:
            self.corrupted_reads += 1         # register reloaded under a read in progress
            return
        self._n = 0
        self._ready = True

    # --------------------------------------------------------------- pins
    @property
    def offset_v(self) -> float:
        """The chip's own input offset (V), which the offset calibration removes."""
        return self._offset_v

    @property
    def sclk_level(self) -> int:
        """The SCLK input's level as last driven (the MCU reading back its own output pin)."""
        return self._sclk

    def sclk(self, level: int) -> None:
        if level:
            if self._sclk:
                return
            self._sclk = 1
            self._t_rise = self.clock.now_us
            if not self.powered or self.standby:
                return
            self._ready = False
            n = self._n + 1
            self._n = n
            if n <= 24:
                self._dout = (self._data >> (24 - n)) & 1 if self._data_valid else 1
            elif n == 26:
                self._calibrate()
            return                            # n == 25: dout() reads high from now on
        if not self._sclk:
            return
        self._sclk = 0
        if self.powered and (self.standby or self.clock.now_us - self._t_rise >= self._t_sb):
            self._set_standby(False)
            self._start(self._scaled(self.config.t_settle_us[self.sps]))

    def _calibrate(self) -> None:
        c = self.config
        self.calibrations += 1
        self.calibrating = True
        residual = float(self._residual_rng.uniform(-c.calibrated_offset_nv_max, c.calibrated_offset_nv_max)) * 1e-9
        self._cal_v = self._offset_v - residual
        self._cal_gain = self.gain
        self._start(self._scaled(c.t_cal_us[self.sps]))

    def dout(self) -> int:
        if self._high:                        # powered down, standby or line open
            return 1
        if self.fault == "dout_low":          # line shorted to ground
            return 0
        now = self.clock.now_us
        if self._sclk and now - self._t_rise >= self._t_sb:
            self._enter_standby()
            return 1
        n = self._n
        if n == 0:
            return 0 if self._ready and now < self._t_next - self._t_upd else 1
        if n < 24 or (n == 24 and now < self._t_next - self._t_upd):
            return self._dout
        return 1

    def set_pdwn(self, level: int) -> None:
        on = bool(level)
        if on == self.powered:
            return
        self.powered = on
        self.standby = False
        self.calibrating = False
        self._refresh()
        if on:
            self._start(self._scaled(self.config.t_settle_us[self.sps]))
        else:
            self._stop()
            self._cal_gain = None             # our choice: power-down forgets the calibration

    def set_speed(self, level: int) -> None:
        sps = 80 if level else 10
        if sps != self.sps:
            self.sps = sps
            self._refresh()
            if self.powered and not self.standby:
                self._start(self._scaled(self.config.t_settle_us[sps]))

    def set_gain(self, gain: int) -> None:
        if gain not in (1, 2, 64, 128):
            raise ValueError(f"ADS1232 gain must be 1, 2, 64 or 128, got {gain}")
        if gain != self.gain:
            self.gain = gain
            if self.powered and not self.standby:
                self._start(self._scaled(self.config.t_settle_us[self.sps]))

    def set_fault(self, fault: Optional[str]) -> None:
        if fault not in self.FAULTS:
            raise ValueError(f"unknown ADC fault {fault!r}; expected one of {self.FAULTS}")
        self.fault = fault
        self._refresh()

    @property
    def state(self) -> str:
        if not self.powered:
            return "powerdown"
        if self.standby or self._standby_due(self.clock.now_us):
            return "standby"
        if self.calibrating:
            return "calibrating"
        if self.clock.now_us < self._t_first:
            return "settling"
        return "running"

    def code_for_voltage(self, v: float) -> int:
        """Ideal (noise- and offset-free) code for input ``v`` at the current gain."""
        lsb = 0.5 * self.config.vref_v / self.gain / FS_CODE
        return max(-FS_CODE - 1, min(FS_CODE, int(round(v / lsb))))
