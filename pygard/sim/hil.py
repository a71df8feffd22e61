"""Hardware-in-the-loop: the C firmware (host port) on the emulated device.

:class:`EmulatedDevice` builds the firmware's host port (firmware/port/host)
over an :class:`gard_emulator.rig.Rig`: every HAL call of the firmware becomes a
call into the rig (GPIO pins of the ADS1232s and switches, CAN frames to the
CiA 402 drives, virtual time), and the rig's clock calls ``gard_fw_tick`` at
1 kHz. The c_core controller the firmware runs is an ordinary
:class:`pygard.core.Controller` attached to it, so maps made and edited in
Python are the maps the firmware restricts motion with.

Nothing here runs in wall-clock time: ``run_for`` advances the emulator's
clock as fast as the machine allows; the same seed gives the same run.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

import numpy as np

from gard_emulator import contract

from .._gard import ffi, lib
from .. import names
from ..device import telemetry
from ..core import MODES, Controller
from ..errors import GardInvalidArgument, GardStateError, GardTimeout, check
from ..names import STATES  # noqa: F401  (re-exported: the device's states, from C)


# -- the HAL, as cffi callbacks. ``py`` is the device's handle. ---------------------
# These are the hot path of a HIL run (about 30 calls per emulated ms): they go
# straight to the rig's per-pin callables and CAN port (the firmware only
# uses valid pins; the host port checks frames before they get here).

@ffi.def_extern()
def gard_py_gpio_write(py, pin, level):
    ffi.from_handle(py)._pin_write[pin](level)


@ffi.def_extern()
def gard_py_gpio_read(py, pin):
    return ffi.from_handle(py)._pin_read[pin]()


@ffi.def_extern()
def gard_py_gpio_clock_in(py, sclk_pin, dout_pin, n):
    d = ffi.from_handle(py)
    write = d._pin_write[sclk_pin]
    read = d._pin_read[dout_pin]
    bits = 0
    for _ in range(n):
        write(1)
        bits = (bits << 1) | (read() & 1)
        write(0)
    return bits


@ffi.def_extern()
def gard_py_delay_us(py, us):
    rig = ffi.from_handle(py).rig
    rig.delay_us(us)
    return rig.clock.now_us


@ffi.def_extern()
def gard_py_can_send(py, can_id, dlc, data, queue):
    return ffi.from_handle(py)._can_port.send(can_id, ffi.buffer(data, dlc)[:], queue)


@ffi.def_extern()
def gard_py_can_fill(py, frames, cap):
    rx = ffi.from_handle(py)._can_port.rx
    n = 0
    while rx and n < cap:
        cid, payload = rx.popleft()
        f = frames[n]
        f.id = cid
        f.dlc = len(payload)
        f.data[0:len(payload)] = payload
        n += 1
    return n


@ffi.def_extern()
def gard_py_can_status(py):
    return ffi.from_handle(py).rig.can_status()


# The per-tick record: the firmware's telemetry (gard_fw_telemetry_t), the
# DRIVE_ENABLE pin as the rig sees it and the emulator's exact axis state.
_COLS = ("tick", "t_us", "state", "first_fault", "faults", "motion_flags",
         "pos_x", "pos_y", "vel_x", "vel_y", "tgt_x", "tgt_y", "des_x", "des_y",
         "fx", "fy", "fz", "force_age_us", "sw_x", "sw_y", "cw_x", "cw_y", "ds_x", "ds_y",
         "hp_x", "hp_y", "tick_gap_us", "enable_pin", "true_x", "true_y", "true_vx", "true_vy")


@dataclass(kw_only=True)
class Telemetry(telemetry.Telemetry):
    """Per-tick records of a run (one row per firmware tick): the one schema
    (pygard/device/telemetry.py, here with the handle's true position and a
    (n, 3) force) and the firmware's internals of each tick."""

    COMMAND_LAG_ROWS: ClassVar[int] = 1  # a tick's command is measured in the next tick

    tick: np.ndarray
    t_us: np.ndarray
    faults: np.ndarray
    motion_flags: np.ndarray
    target_mm_s: np.ndarray     # sent to the drives (after feed-forward and clamp)
    force_age_us: np.ndarray
    statusword: np.ndarray      # (n, 2)
    controlword: np.ndarray     # (n, 2), sent in that tick
    drive_state: np.ndarray     # (n, 2), CiA 402 state as the firmware decoded it
    homing_phase: np.ndarray    # (n, 2)
    tick_gap_us: np.ndarray
    enable_pin: np.ndarray      # DRIVE_ENABLE as the rig sees it at the end of the tick

    @classmethod
    def from_rows(cls, rows) -> "Telemetry":
        a = np.array(rows, dtype=np.float64).reshape(-1, len(_COLS))
        c = {n: a[:, i] for i, n in enumerate(_COLS)}

        def i(n):
            return c[n].astype(np.int64)

        def two(x, y, f=np.float64):
            return np.column_stack([c[x], c[y]]).astype(f)
        return cls(tick=i("tick"), t_us=i("t_us"), t_s=c["t_us"] / 1e6, state=i("state"),
                   first_fault=i("first_fault"), faults=i("faults"), motion_flags=i("motion_flags"),
                   pos_mm=two("pos_x", "pos_y"), vel_mm_s=two("vel_x", "vel_y"),
                   target_mm_s=two("tgt_x", "tgt_y"), desired_mm_s=two("des_x", "des_y"),
                   force_n=np.column_stack([c["fx"], c["fy"], c["fz"]]), force_age_us=i("force_age_us"),
                   statusword=two("sw_x", "sw_y", np.int64), controlword=two("cw_x", "cw_y", np.int64),
                   drive_state=two("ds_x", "ds_y", np.int64), homing_phase=two("hp_x", "hp_y", np.int64),
                   tick_gap_us=i("tick_gap_us"), enable_pin=i("enable_pin"),
                   true_pos_mm=two("true_x", "true_y"), true_vel_mm_s=two("true_vx", "true_vy"))

    @staticmethod
    def first(mask: np.ndarray) -> Optional[int]:
        """Index of the first True in ``mask`` (None if none)."""
        idx = np.flatnonzero(mask)
        return int(idx[0]) if len(idx) else None

    def fault_tick(self, name: str) -> Optional[int]:
        """Row where fault ``name``'s bit first appears."""
        return self.first((self.faults & fault_bit(name)) != 0)

    def any_fault_tick(self) -> Optional[int]:
        return self.first(self.faults != 0)


fault_bit = names.fault_bit


class EmulatedDevice:
    """The firmware running against an emulated rig, ticked by its clock."""

    # The STM32F405 port's settings (firmware/port/stm32f4/config.c): map edits
    # and commits queued for the main loop, one ADS1232 word per tick.
    MCU_CONFIG = {"spring_staged": 1, "adc.words_per_poll": 1}

    def __init__(self, rig, controller: Optional[Controller] = None, config: Optional[dict] = None,
                 monitor_wire: bool = False):
        self.rig = rig
        self._pin_write, self._pin_read = rig.pin_table()
        self._can_port = rig.port
        self._handle = ffi.new_handle(self)
        self.port = ffi.new("gard_host_port_t *")
        lib.gard_host_port_init(self.port, self._handle)
        self.cfg = ffi.new("gard_fw_config_t *")
        check(lib.gard_fw_config_default(self.cfg), "gard_fw_config_default")
        # The emulated drives' velocity loop is a first-order lag (gard_emulator.drive,
        # velocity_tau_us): the firmware is configured for the drives it runs with.
        self.cfg.drive_lag_us = int(rig.config.drive.velocity_tau_us)
        for key, value in (config or {}).items():
            self._set_config(key, value)
        self.fw = ffi.new("gard_fw_t *")
        self.port.now_us = rig.now_us()
        check(lib.gard_fw_init(self.fw, ffi.addressof(self.port, "hal"), self.cfg), "gard_fw_init")
        # an emulated device always powers on; no option bytes (0xFF: unknown)
        check(lib.gard_fw_set_platform(self.fw, ffi.new("gard_fw_platform_t *", (1, 0xFF, 0xFF))),
              "gard_fw_set_platform")
        self.controller = None
        if controller is not None:
            self.attach(controller)
        self._kicks = 0
        self._record = None
        self.ticks = 0
        # monitor_wire: keep every RPDO1 that completed on the bus (what the
        # drives were told): (t_us, node, controlword, target counts/s)
        self.wire_rpdo: list = []
        if monitor_wire:
            rig.bus.add_monitor(self._on_wire)
        rig.set_tick(self._tick)

    def _set_config(self, key: str, value) -> None:
        obj = self.cfg
        *path, last = key.split(".")
        for p in path:
            obj = getattr(obj, p)
        try:
            setattr(obj, last, value)
        except (AttributeError, TypeError) as e:
            raise ValueError(f"firmware config has no settable field {key!r} ({e})") from e

    # -- the tick: what the MCU's timer interrupt does --------------------------
    def _tick(self):
        self.port.now_us = self.rig.clock.now_us
        lib.gard_fw_tick(self.fw)
        if self.cfg.spring_staged:
            # The MCU's main loop between ticks: queued map work, one piece
            # (an edit's paint or a field tile) per tick here; on the
            # Cortex-M4F a tile takes 2-4 ms (docs/performance.md).
            lib.gard_fw_background_step(self.fw, 1)
        if self.port.kicks != self._kicks:
            self._kicks = self.port.kicks
            self.rig.watchdog_kick()
        self.ticks += 1
        if self._record is not None:
            self._record.append(self._snapshot())

    def _snapshot(self):
        t = lib.gard_fw_telemetry(self.fw)
        rig = self.rig
        px, py = rig.position_mm()
        vx, vy = rig.velocity_mm_s()
        return (t.tick, t.time_us, t.state, t.first_fault, t.faults, t.motion_flags,
                t.pos_mm[0], t.pos_mm[1], t.vel_mm_s[0], t.vel_mm_s[1],
                t.target_mm_s[0], t.target_mm_s[1], t.desired_mm_s[0], t.desired_mm_s[1],
                t.force_n[0], t.force_n[1], t.force_n[2], t.force_age_us,
                t.statusword[0], t.statusword[1], t.controlword[0], t.controlword[1],
                t.drive_state[0], t.drive_state[1], t.homing_phase[0], t.homing_phase[1],
                t.tick_gap_us, rig.gpio_read(contract.DRIVE_ENABLE), px, py, vx, vy)

    def _on_wire(self, t_us, can_id, data, sender):
        if contract.COB_RPDO1 + 1 <= can_id <= contract.COB_RPDO1 + 2 and len(data) >= 6:
            self.wire_rpdo.append((t_us, can_id - contract.COB_RPDO1, int.from_bytes(data[0:2], "little"),
                                   int.from_bytes(data[2:6], "little", signed=True)))

    # -- commands (the host link will carry these) -------------------------------
    def attach(self, controller: Controller, upload_bytes: int = 64 * 1024) -> None:
        """Attach the controller with its map, spring field and scratch (the
        host link edits them in place) and a map-upload staging buffer."""
        spring = controller.spring
        if spring is not None:
            field, (scratch, nbytes) = spring.cdata, spring.scratch
        else:
            field, scratch, nbytes = ffi.NULL, ffi.NULL, 0
        check(lib.gard_fw_attach_core(self.fw, controller.cdata, controller.map.cdata, field, scratch, nbytes),
              "attach controller")
        self._upload = ffi.new("uint8_t[]", max(1, int(upload_bytes)))
        check(lib.gard_fw_set_upload_buffer(self.fw, self._upload, int(upload_bytes)), "upload buffer")
        self.controller = controller

    def load(self, controller: Controller) -> None:
        """The device takes the controller's set-up (frontend.Device.load):
        here the controller itself, attached (its map, field and parameters are
        the firmware's from now on)."""
        self.attach(controller)

    def home(self) -> None:
        check(lib.gard_fw_home(self.fw), f"home (state {self.state})")

    def run(self, mode: str) -> None:
        if mode not in MODES or mode == "idle":
            raise GardInvalidArgument(f"unknown mode {mode!r}; modes are {sorted(set(MODES) - {'idle'})}")
        check(lib.gard_fw_run_mode(self.fw, MODES[mode]), f"run({mode!r}) in state {self.state}")

    def move_to(self, x_mm: float, y_mm: float, speed_mm_s: float = 50.0,
                wait_s: Optional[float] = 30.0) -> None:
        """Straight move to a point (e.g. a trajectory's start); with ``wait_s``,
        run the emulator until the firmware reports arrival (GardTimeout after wait_s)."""
        check(lib.gard_fw_move_to(self.fw, x_mm, y_mm, speed_mm_s), f"move_to({x_mm}, {y_mm})")
        if wait_s:
            if self.arrived:  # the last move's flag: the telemetry has it until the next tick
                self.run_for(0.001)
            try:
                self.run_until(lambda d: d.arrived, wait_s)
            except GardStateError as e:
                raise GardTimeout(f"move to ({x_mm}, {y_mm}) not finished within {wait_s} s: {e}") from None

    def jog(self, vx_mm_s: float, vy_mm_s: float) -> None:
        check(lib.gard_fw_jog(self.fw, vx_mm_s, vy_mm_s), "jog")

    def halt(self) -> None:
        check(lib.gard_fw_halt(self.fw), f"halt in state {self.state}")

    def tare(self) -> None:
        check(lib.gard_fw_tare(self.fw), f"tare in state {self.state}")

    def estop(self) -> None:
        check(lib.gard_fw_estop(self.fw), "estop")

    def reset_fault(self) -> None:
        """Clear the latched faults; GardStateError while a cause persists."""
        check(self.try_reset_fault(), f"reset_fault in state {self.state} (faults {self.faults})")

    def try_reset_fault(self) -> int:
        """reset_fault's C status (GARD_OK, or GARD_ESTATE while a cause persists)."""
        return lib.gard_fw_reset_fault(self.fw)

    # -- state ----------------------------------------------------------------
    @property
    def state(self) -> str:
        return STATES[lib.gard_fw_state(self.fw)]

    @property
    def homed(self) -> bool:
        return bool(lib.gard_fw_homed(self.fw))

    @property
    def arrived(self) -> bool:
        """The last move_to reached its target (the motion flags)."""
        return bool(self.telemetry.motion_flags & names.MOTION_FLAG_ARRIVED)

    def _faults(self) -> tuple[list[str], str]:
        mask = ffi.new("uint32_t *")
        first = ffi.new("gard_fw_fault_t *")
        lib.gard_fw_faults(self.fw, mask, first)
        return names.fault_names(mask[0]), names.FAULTS[first[0]]

    @property
    def faults(self) -> list[str]:
        """The latched faults' names."""
        return self._faults()[0]

    @property
    def first_fault(self) -> str:
        """The root cause's name ("none" when no fault is latched)."""
        return self._faults()[1]

    @property
    def telemetry(self):
        return lib.gard_fw_telemetry(self.fw)

    # -- running ---------------------------------------------------------------
    def run_for(self, seconds: float) -> None:
        self.rig.run_for(int(round(seconds * 1e6)))

    def run_until(self, predicate, timeout_s: float, step_s: float = 0.01) -> float:
        """Run until ``predicate(self)`` holds; returns the emulated seconds it took.
        Raises GardStateError with the device state if it does not within the timeout."""
        t0 = self.rig.now_us()
        while not predicate(self):
            if self.rig.now_us() - t0 > timeout_s * 1e6:
                latched, first = self._faults()
                raise GardStateError(f"condition not met within {timeout_s} s; state {self.state}, "
                                     f"faults {latched or 'none'} (first {first})")
            self.run_for(step_s)
        return (self.rig.now_us() - t0) / 1e6

    def boot_and_home(self, timeout_s: float = 60.0) -> float:
        """Power-up to READY: calibration, drive configuration, homing."""
        t = self.run_until(lambda d: d.state in ("homing", "ready", "protective_stop"), timeout_s)
        if self.state == "homing" and not self.homed:
            self.home()
        t += self.run_until(lambda d: d.state in ("ready", "protective_stop"), timeout_s)
        if self.state != "ready":
            latched, first = self._faults()
            raise GardStateError(f"device did not reach READY: state {self.state}, faults {latched} (first {first})")
        return t

    def wait_state(self, *states: str, timeout_s: float = 30.0, poll_s: float = 0.01) -> str:
        """Run the emulator until the state is one of ``states``; the state
        (GardTimeout, naming the state and faults, after timeout_s)."""
        try:
            self.run_until(lambda d: d.state in states, timeout_s, poll_s)
        except GardStateError as e:
            raise GardTimeout(f"device state did not become {states}: {e}") from None
        return self.state

    def start_recording(self) -> None:
        self._record = []

    telemetry_class = Telemetry  # what record() returns (a subclass may add checks)

    def stop_recording(self) -> Telemetry:
        rows, self._record = self._record or [], None
        return self.telemetry_class.from_rows(rows)

    def record(self, seconds: float) -> Telemetry:
        """Run for ``seconds`` recording every tick."""
        self.start_recording()
        try:
            self.run_for(seconds)
        finally:
            tel = self.stop_recording()
        return tel

    def record_until(self, predicate, timeout_s: float, step_s: float = 0.005) -> Telemetry:
        """Run until ``predicate(self)``, recording every tick (GardStateError on timeout)."""
        self.start_recording()
        try:
            self.run_until(predicate, timeout_s, step_s)
        finally:
            tel = self.stop_recording()
        return tel

    def close(self) -> None:
        self.rig.set_tick(None)
