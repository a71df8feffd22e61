"""The whole GARD device in emulation, behind the pin-level HAL of docs/hil-contract.md.

A :class:`Rig` owns one clock and one CAN bus and wires onto them two
ball-screw axes with their CiA 402 drives (node 1 = X, node 2 = Y), the
two home switches, the GPB160 load cell read by three ADS1232s, a patient
(hand-force) model and the fault injector.  The PC's link to the device is
the CAN bus itself (a python-can channel bridged onto it, ``python_can_channel``):
:meth:`Rig.set_pc_link` cuts and restores it.

The firmware, whatever language it is in, drives the rig only through the
HAL facade::

    gpio_write(pin, level)      gpio_read(pin) -> 0/1
    now_us() -> int             delay_us(n)
    can_send(can_id, data, queue=0) -> 1 queued / 0 that queue full / -1 bus-off
    can_receive() -> (can_id, bytes) | None
    set_tick(fn, period_us=1000)   set_poll(fn, period_us)

plus what firmware/include/gard_hal.h adds (``can_status``, ``watchdog_kick``,
``critical_enter/exit``) and, below the HAL, ``watchdog_start``: the port
arming the independent watchdog at start-up, as the STM32 port does.

Time does not move while firmware code runs, except inside ``delay_us``:
the world is frozen between HAL calls, so a bit-banged ADC read takes no
virtual time unless the firmware waits on purpose.

Output pins start at 0 after reset (MCU GPIO reset state): ADCs powered
down at 10 SPS and gain 1, drive power relay open.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from . import contract
from .ads1232 import ADS1232, ADS1232Config
from .axis import Axis, AxisConfig, GantryConfig
from .canbus import CanBus
from .clock import Clock
from .drive import Drive, DriveConfig
from .faults import FaultInjector
from .limit_switch import LimitSwitch, LimitSwitchConfig
from .loadcell import LoadCell, LoadCellConfig
from .patient import HandModel, NoHand
from .seeding import stream

__all__ = ["RigConfig", "Rig"]


@dataclass
class RigConfig:
    seed: int = 0
    tick_us: int = contract.TICK_PERIOD_US
    bitrate: int = contract.BITRATE
    axis_x: AxisConfig = field(default_factory=lambda: AxisConfig(name="x", travel_mm=contract.TRAVEL_X_MM))
    axis_y: AxisConfig = field(default_factory=lambda: AxisConfig(name="y", travel_mm=contract.TRAVEL_Y_MM))
    drive: DriveConfig = field(default_factory=DriveConfig)
    switch: LimitSwitchConfig = field(default_factory=LimitSwitchConfig)
    adc: ADS1232Config = field(default_factory=ADS1232Config)
    loadcell: LoadCellConfig = field(default_factory=LoadCellConfig)
    gantry: GantryConfig = field(default_factory=GantryConfig)
    plant: str = "ideal"               # the profile these settings came from (gard_emulator.plant), for reports
    controller_rx_depth: int = 64      # frames the controller's CAN receive FIFO holds
    # its transmit queues (firmware/include/gard_hal.h), a FIFO each with its own space, a
    # mailbox each: CONTROL (SYNC, RPDOs, NMT, SDO client, EMCY), HEARTBEAT, SERVICE (SDO
    # answers, TPDOs)
    controller_tx_depth: int = 32
    controller_heartbeat_depth: int = 2
    controller_service_depth: int = 16

    def __post_init__(self) -> None:
        if self.tick_us <= 0:
            raise ValueError(f"tick period must be > 0 us, got {self.tick_us}")


class Rig:
    """The emulated device.  See the module docstring for the HAL it offers."""

    def __init__(self, config: Optional[RigConfig] = None, patient: Optional[HandModel] = None,
                 python_can_channel: Optional[str] = None,
                 python_can_filter: Optional[Callable[[int], bool]] = None):
        self.config = c = config or RigConfig()
        self.seed = c.seed
        self.clock = clock = Clock()
        self.bus = CanBus(clock, c.bitrate)
        self.port = self.bus.port("controller", queue=True, rx_depth=c.controller_rx_depth,
                                  tx_depth=c.controller_tx_depth,
                                  more_depths=(c.controller_heartbeat_depth, c.controller_service_depth))
        self.axes: Dict[str, Axis] = {"x": Axis(c.axis_x), "y": Axis(c.axis_y)}
        self.switches: Dict[str, LimitSwitch] = {
            k: LimitSwitch(c.switch, a.uc_per_mm, self.rng(f"switch.{k}")) for k, a in self.axes.items()}
        self.drives: Dict[int, Drive] = {
            contract.NODE_X: Drive(clock, self.bus, contract.NODE_X, self.axes["x"], self.switches["x"], c.drive),
            contract.NODE_Y: Drive(clock, self.bus, contract.NODE_Y, self.axes["y"], self.switches["y"], c.drive),
        }
        self._dx = self.drives[contract.NODE_X]
        self._dy = self.drives[contract.NODE_Y]
        self.loadcell = LoadCell(c.loadcell, self.rng("loadcell"), self.rng("loadcell.noise"))
        self.adcs: Dict[str, ADS1232] = {
            k: ADS1232(clock, (lambda t, i=i: self.bridge_volts(t)[i]), self.rng(f"adc.{k}"), c.adc, k)
            for i, k in enumerate(("x", "y", "z"))}
        self.faults = FaultInjector(self)
        self.patient: HandModel = NoHand()
        self.set_patient(patient or NoHand())
        self._force_t = -1
        self._force = (0.0, 0.0, 0.0)
        # the handle follows the motors exactly unless the plant has transmission errors or compliance
        self._rigid = (c.gantry.rigid and self.axes["x"].ideal and self.axes["y"].ideal)
        self._volts_t = -1
        self._volts = (0.0, 0.0, 0.0)

        self._out = [0] * contract.PIN_COUNT
        # dicts, not lists: a negative or non-integer pin id must fail, not wrap around
        self._writers: Dict[int, Callable[[int], None]] = {p: self._not_output(p) for p in range(contract.PIN_COUNT)}
        self._readers: Dict[int, Callable[[], int]] = {p: (lambda p=p: self._out[p]) for p in range(contract.PIN_COUNT)}
        for k, (sclk, dout) in contract.ADC_PINS.items():
            adc = self.adcs[k]
            self._writers[sclk] = adc.sclk
            self._readers[sclk] = (lambda adc=adc: adc.sclk_level)
            self._readers[dout] = adc.dout
        for p in (contract.ADC_PDWN, contract.ADC_SPEED, contract.ADC_GAIN0, contract.ADC_GAIN1,
                  contract.DRIVE_ENABLE):
            self._writers[p] = self._shared_writer(p)
        self._readers[contract.LIMIT_X] = lambda: self._limit_level(self._dx, self.switches["x"])
        self._readers[contract.LIMIT_Y] = lambda: self._limit_level(self._dy, self.switches["y"])

        self._rx_overflows_seen = 0
        self._critical = 0
        self._tick_fn: Optional[Callable[[], None]] = None
        self._tick_timer = None
        self._poll_timer = None
        self._in_tick = False
        self._tick_pending = False
        self._tick_waiting = False
        self._tick_delay_us = 0
        self.ticks = 0
        self.ticks_missed = 0
        self.ticks_late = 0
        self._wd_timeout = 0
        self._wd_deadline = 0
        self._wd_event = None
        self.watchdog_resets = 0
        self.on_watchdog_reset: Optional[Callable[[], None]] = None
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._pc_link = True
        self.bridge = (self.bus.attach_python_can(python_can_channel, out_filter=python_can_filter)
                       if python_can_channel else None)

    # ------------------------------------------------------------- models
    def rng(self, name: str) -> np.random.Generator:
        """The named random stream for this rig's seed."""
        return stream(self.seed, name)

    def set_patient(self, model: HandModel) -> None:
        if not isinstance(model, HandModel):
            raise TypeError(f"patient must be a HandModel, got {type(model).__name__}")
        model.attach(self.rng)
        self.patient = model
        self._force_t = -1
        self._volts_t = -1

    def drive_for(self, axis: str) -> Drive:
        return self._dx if axis == "x" else self._dy

    def hand_force(self, t_us: Optional[int] = None) -> Tuple[float, float, float]:
        """Force (N) the patient applies at ``t_us`` (default now; not in the past of the drives)."""
        t = self.clock.now_us if t_us is None else t_us
        if t != self._force_t:
            x, vx = self._dx.state_at(t)
            y, vy = self._dy.state_at(t)
            if not self._rigid:
                x, y = self._handle(x, y)
            self._force = self.patient.force(t, x, y, vx, vy)
            self._force_t = t
            self._dx.set_load_force(self._force[0])
            self._dy.set_load_force(self._force[1])
        return self._force

    def bridge_volts(self, t: int) -> Tuple[float, float, float]:
        """The load cell's three bridge output voltages at ``t`` (what the ADCs convert)."""
        if t != self._volts_t:
            self._volts = self.loadcell.voltages(self.hand_force(t), t)
            self._volts_t = t
        return self._volts

    def _handle(self, x_motor: float, y_motor: float) -> Tuple[float, float]:
        """The handle where the motors are at (x_motor, y_motor) mm: each screw's lead error,
        play and axial compliance, then the gantry's bending, under the user's force as the
        drives last had it (the latest load-cell sample: a fixed time grid, so observing the
        handle never changes the run)."""
        fx = self._dx.load_force_n
        fy = self._dy.load_force_n
        x = self.axes["x"].carriage_mm(x_motor, fx)
        y = self.axes["y"].carriage_mm(y_motor, fy)
        g = self.config.gantry
        if not g.rigid:
            cx, cy = g.compliance_mm_per_n(x)
            x += fx * cx
            y += fy * cy
        return x, y

    def position_mm(self) -> Tuple[float, float]:
        """True end-effector (handle) position now (observation for tests, not a firmware input).
        On the ideal plant the motors' position; see :meth:`motor_position_mm`."""
        t = self.clock.now_us
        x, y = self._dx.state_at(t)[0], self._dy.state_at(t)[0]
        return (x, y) if self._rigid else self._handle(x, y)

    def motor_position_mm(self) -> Tuple[float, float]:
        """Where the motors' angles put the carriages at the nominal lead (what the encoders
        measure, unquantised)."""
        t = self.clock.now_us
        return self._dx.state_at(t)[0], self._dy.state_at(t)[0]

    def velocity_mm_s(self) -> Tuple[float, float]:
        t = self.clock.now_us
        return self._dx.state_at(t)[1], self._dy.state_at(t)[1]

    # ---------------------------------------------------------------- HAL
    def gpio_write(self, pin: int, level: int) -> None:
        """Drive output ``pin`` (contract pin id) to ``level`` (0/1)."""
        try:
            w = self._writers[pin]
        except (KeyError, TypeError):
            raise ValueError(f"no GPIO pin {pin!r}; valid ids are 0..{contract.PIN_COUNT - 1}") from None
        w(level)

    def gpio_read(self, pin: int) -> int:
        """Level of ``pin``: inputs from the models, outputs as last written."""
        try:
            r = self._readers[pin]
        except (KeyError, TypeError):
            raise ValueError(f"no GPIO pin {pin!r}; valid ids are 0..{contract.PIN_COUNT - 1}") from None
        return r()

    def pin_table(self):
        """(writers, readers): the per-pin callables behind gpio_write/gpio_read, indexed by pin
        id, for a HAL bridge that calls them directly on its hot path (no argument checks)."""
        n = contract.PIN_COUNT
        return [self._writers[p] for p in range(n)], [self._readers[p] for p in range(n)]

    def now_us(self) -> int:
        return self.clock.now_us

    def delay_us(self, n: int) -> None:
        """Busy-wait ``n`` us: everything scheduled in that window runs before this returns."""
        if n < 0:
            raise ValueError(f"delay must be >= 0 us, got {n}")
        if n:
            self.clock.run_until(self.clock.now_us + n)

    CAN_CONTROL = 0               # can_send queues, as firmware/include/gard_hal.h
    CAN_HEARTBEAT = 1
    CAN_SERVICE = 2

    def can_send(self, can_id: int, data: bytes, queue: int = CAN_CONTROL) -> int:
        """Queue a classic frame on ``queue`` (CAN_CONTROL, CAN_HEARTBEAT, CAN_SERVICE: a
        FIFO each, own space; their heads compete by identifier): 1 queued, 0 that queue full,
        -1 bus-off."""
        return self.port.send(can_id, bytes(data), queue)

    def can_receive(self) -> Optional[Tuple[int, bytes]]:
        """Oldest received frame as ``(can_id, data)``, or None."""
        rx = self.port.rx
        return rx.popleft() if rx else None

    CAN_BUS_OFF = 1 << 0          # can_status() bits, as firmware/include/gard_hal.h
    CAN_ERROR_PASSIVE = 1 << 1
    CAN_RX_OVERRUN = 1 << 2

    def can_status(self) -> int:
        """Controller state bits; RX_OVERRUN is latched until read."""
        p = self.port
        bits = self.CAN_BUS_OFF if p.bus_off else 0
        if p.tec > 127:
            bits |= self.CAN_ERROR_PASSIVE
        if p.rx_overflows != self._rx_overflows_seen:
            self._rx_overflows_seen = p.rx_overflows
            bits |= self.CAN_RX_OVERRUN
        return bits

    def critical_enter(self) -> int:
        """Interrupt mask: nothing preempts the firmware in emulation, so it only nests."""
        self._critical += 1
        return self._critical - 1

    def critical_exit(self, saved: int) -> None:
        self._critical = saved

    @property
    def critical_nesting(self) -> int:
        """How deep the firmware's critical sections nest now (0: interrupts enabled)."""
        return self._critical

    def set_tick(self, fn: Optional[Callable[[], None]], period_us: Optional[int] = None,
                 first_us: Optional[int] = None) -> None:
        """Call ``fn()`` every ``period_us`` (default the config's 1000 us), first at ``first_us``
        (default one period from now).  ``None`` unregisters."""
        if self._tick_timer is not None:
            self._tick_timer.cancel()
            self._tick_timer = None
        self._tick_fn = fn
        if fn is not None:
            period = period_us or self.config.tick_us
            start = self.clock.now_us + period if first_us is None else first_us
            self._tick_timer = self.clock.call_every(period, self._tick_due, start_us=start)

    def set_poll(self, fn: Optional[Callable[[], None]], period_us: int = 100) -> None:
        """Call ``fn()`` every ``period_us`` between ticks (the firmware's main-loop poll)."""
        if self._poll_timer is not None:
            self._poll_timer.cancel()
            self._poll_timer = None
        if fn is not None:
            self._poll_timer = self.clock.call_every(period_us, fn)

    def set_tick_delay(self, delay_us: int) -> None:
        """Every tick interrupt is served ``delay_us`` late from now on (0: on time), as when a
        higher-priority interrupt holds the CPU (faults.TickOverrun)."""
        if delay_us < 0:
            raise ValueError(f"tick delay must be >= 0 us, got {delay_us}")
        self._tick_delay_us = int(delay_us)

    @property
    def pc_link_connected(self) -> bool:
        """Whether the PC can reach the device (:meth:`set_pc_link`; faults.HostLinkLoss)."""
        return self._pc_link

    def set_pc_link(self, connected: bool) -> None:
        """Connect or cut the PC's link: the python-can bridge (if any) goes deaf and mute
        both ways while cut, as a pulled adapter cable would; the bus between the MCU and the
        drives is untouched."""
        self._pc_link = bool(connected)
        if self.bridge is not None:
            self.bridge.connected = self._pc_link

    def watchdog_start(self, timeout_us: int) -> None:
        """Arm the independent watchdog, as a port does at start-up (the STM32 port's IWDG,
        firmware/port/stm32f4/hal_stm32f4.c): no kick within ``timeout_us`` -> MCU reset."""
        if timeout_us <= 0:
            raise ValueError(f"watchdog timeout must be > 0 us, got {timeout_us}")
        self._wd_timeout = timeout_us
        self.watchdog_kick()

    def watchdog_kick(self) -> None:
        if not self._wd_timeout:
            return
        self._wd_deadline = self.clock.now_us + self._wd_timeout
        if self._wd_event is None:
            self._wd_event = self.clock.call_at(self._wd_deadline, self._wd_check)

    # ------------------------------------------------------------ running
    def run_for(self, duration_us: int) -> None:
        self.run_until(self.clock.now_us + duration_us)

    def run_until(self, t_us: int) -> None:
        """Run the world to ``t_us``; afterwards every model's state is that of ``t_us``."""
        self.clock.run_until(t_us)
        self._dx.catch_up()
        self._dy.catch_up()

    def start_realtime(self, factor: float = 1.0) -> None:
        """Run the clock in a background thread, ``factor`` x wall-clock speed (for canopen peers)."""
        if self._thread is not None:
            raise RuntimeError("the rig is already running in real time")
        self._stop.clear()
        self._thread = threading.Thread(target=self.clock.run_paced, args=(None, factor, 500, self._stop),
                                        name="gard-rig", daemon=True)
        self._thread.start()

    def stop_realtime(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._thread = None

    def close(self) -> None:
        self.stop_realtime()
        self.bus.detach_python_can()

    def __enter__(self) -> "Rig":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------- internals
    @staticmethod
    def _not_output(pin: int) -> Callable[[int], None]:
        def refuse(_level: int) -> None:
            raise ValueError(f"GPIO pin {pin} is an input (see docs/hil-contract.md)")
        return refuse

    def _shared_writer(self, pin: int) -> Callable[[int], None]:
        def write(level: int) -> None:
            level = 1 if level else 0
            if self._out[pin] == level:
                return
            self._out[pin] = level
            if pin == contract.ADC_PDWN:
                for a in self.adcs.values():
                    a.set_pdwn(level)
            elif pin == contract.ADC_SPEED:
                for a in self.adcs.values():
                    a.set_speed(level)
            elif pin in (contract.ADC_GAIN0, contract.ADC_GAIN1):
                g = contract.GAIN_FROM_PINS[(self._out[contract.ADC_GAIN1], self._out[contract.ADC_GAIN0])]
                for a in self.adcs.values():
                    a.set_gain(g)
            elif pin == contract.DRIVE_ENABLE:
                for d in self.drives.values():
                    d.set_power(level)
        return write

    def _limit_level(self, drive: Drive, switch: LimitSwitch) -> int:
        drive.catch_up()
        return switch.level(self.clock.now_us)

    def _tick_due(self) -> None:
        # A timer interrupt has one pending flag: the first tick due while the firmware is still
        # busy runs late, any further ones are lost.
        if self._in_tick:
            if self._tick_pending:
                self.ticks_missed += 1
            else:
                self._tick_pending = True
                self.ticks_late += 1
            return
        if self._tick_waiting:
            self.ticks_missed += 1
            return
        if self._tick_delay_us:
            self._tick_waiting = True
            self.ticks_late += 1
            self.clock.call_later(self._tick_delay_us, self._tick_run)
            return
        self._tick_run()

    def _tick_run(self) -> None:
        self._tick_waiting = False
        fn = self._tick_fn
        if fn is None:
            return
        self._in_tick = True
        try:
            fn()
            self.ticks += 1
            while self._tick_pending:          # a tick came due while this one ran: it runs now
                self._tick_pending = False
                fn()
                self.ticks += 1
        finally:
            self._in_tick = False

    def _wd_check(self) -> None:
        self._wd_event = None
        if not self._wd_timeout:
            return
        if self.clock.now_us < self._wd_deadline:
            self._wd_event = self.clock.call_at(self._wd_deadline, self._wd_check)
            return
        self.watchdog_resets += 1
        self._wd_timeout = 0
        for p in contract.OUTPUT_PINS:            # reset: every output back to 0
            self._writers[p](0)
        if self.on_watchdog_reset is not None:
            self.on_watchdog_reset()
