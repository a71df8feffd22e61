"""Plant profiles: the rig's mechanics, drives and load cell, ideal or as the hardware would be.

``ideal`` is the emulator as it was built first: a drive whose velocity loop
is a first-order lag, screws without lead error or play, a rigid gantry and
a load cell with only its zero balance and the ADC's noise.  ``hardware``
switches on every imperfection of :data:`IMPERFECTIONS`, each with figures
from the paper's parts and typical datasheet values (their sources are in
docs/emulator.md, "Plant profiles").  The firmware, the scenarios and the
metrics are the same on both: the profile is only a rig setting.

A plant is named by a spec: a profile, optionally followed by ``+name`` or
``-name`` terms (``ideal+backlash``, ``hardware-compliance``).  The error
budget of ``gard report`` runs ``ideal+<each>`` alone.

Random parts of a device (which way its screws' lead error goes, the phase
of its motors' ripple) are drawn from the rig's seed, from their own named
streams, so the same seed gives the same device.

:func:`identify` measures what a commissioning engineer would measure on the
drives (bandwidth from a step response, the lag of the reported velocity
behind a ramp, the extra stopping distance of a braking ramp), and
:func:`device_settings` turns it into the device configuration: the
firmware's drive-lag feed-forward and the stopping guard's ``lag_s``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from dataclasses import dataclass
from typing import Callable, Dict, FrozenSet, Optional, Tuple

import numpy as np

from . import contract
from .axis import AxisConfig, GantryConfig
from .drive import DriveConfig
from .loadcell import LoadCellConfig
from .seeding import stream

__all__ = ["Imperfection", "IMPERFECTIONS", "PROFILES", "Plant", "parse", "rig_config", "identify",
           "device_settings", "GUARD_LAG_S"]

GUARD_LAG_S = 0.005     # pygard.core.ControlParams.lag_s default: the guard's allowance on the ideal plant


@dataclass(frozen=True)
class Imperfection:
    """One switchable departure from the ideal plant."""

    name: str
    what: str                  # one line, for tables
    apply: Callable[["_Build"], None]
    moves_handle_only: bool    # invisible to the encoders (only the handle and the switch see it)


@dataclass
class _Build:
    """The configs under construction and the rig's seed (for the device's random parts)."""

    seed: int
    axis_x: AxisConfig
    axis_y: AxisConfig
    drive: DriveConfig
    loadcell: LoadCellConfig
    gantry: GantryConfig

    def draw(self, name: str) -> np.random.Generator:
        return stream(self.seed, f"plant.{name}")


# -- the figures (docs/emulator.md gives each one's source) ------------------------------------
PI_BANDWIDTH_HZ = 50.0          # closed-loop -3 dB of the drive's PI velocity loop
PI_LOOP_US = 250                # 4 kHz velocity loop
VISCOUS_NM_PER_RAD_S = 1.0e-5   # motor + screw bearings
VELOCITY_FILTER_HZ = 400.0      # the drive's filter on its encoder velocity estimate
RIPPLE_FRACTION = 0.05          # torque ripple (cogging + commutation), of the 0.22 N.m
RIPPLE_PER_REV = 24             # 4 pole pairs x 6 commutation steps (and 12-slot cogging: lcm(8, 12))
BACKLASH_MM = 0.05              # rolled ball screw, standard nut: axial clearance <= 0.05 mm
GUIDE_FRICTION_N = {"x": 2.0, "y": 4.0}   # linear guides (y carries the whole x actuator)
LEAD_C7_UM_PER_300MM = 52.0     # ISO 3408-3 class 7: travel deviation +-52 um per 300 mm
LEAD_WOBBLE_UM = 8.0            # variation within a revolution (class 5's limit: C7 states none)
AXIAL_STIFFNESS_N_PER_MM = 20_000.0   # 12 mm screw at mid travel (50 N/um) + nut + bearing, in series
POST_STIFFNESS_N_PER_MM = 1_400.0     # handle post: steel rod 20 mm x 150 mm, 3EI/L^3
BEAM_EI_N_MM2 = 2.8e10          # x actuator's aluminium profile (I = 40 cm^4, E = 70 GPa), cantilever
CELL_CROSSTALK = 0.02           # off-axis coupling, of the rated load, per pair
CELL_NOISE_FS_RMS = 2.0e-4      # 0.02 % of rated output RMS (~20 mN)
CELL_DRIFT_FS_PER_30MIN = 1.0e-3   # creep 0.05 % + warm-up 0.05 % of rated output per 30 min


def _velocity_loop(b: _Build) -> None:
    b.drive = dataclasses.replace(b.drive, velocity_loop="pi", bandwidth_hz=PI_BANDWIDTH_HZ, loop_us=PI_LOOP_US)
    for k in ("axis_x", "axis_y"):
        setattr(b, k, dataclasses.replace(getattr(b, k), viscous_nm_per_rad_s=VISCOUS_NM_PER_RAD_S))


def _encoder(b: _Build) -> None:
    b.drive = dataclasses.replace(b.drive, encoder_velocity=True, velocity_filter_hz=VELOCITY_FILTER_HZ)


def _ripple(b: _Build) -> None:
    # one phase for both drives' config: the two motors' rotor angles differ anyway
    phase = float(b.draw("ripple").uniform(0.0, 2.0 * math.pi))
    b.drive = dataclasses.replace(b.drive, ripple_torque_fraction=RIPPLE_FRACTION, ripple_per_rev=RIPPLE_PER_REV,
                                  ripple_phase_rad=phase)


def _backlash(b: _Build) -> None:
    for k, a in (("axis_x", "x"), ("axis_y", "y")):
        setattr(b, k, dataclasses.replace(getattr(b, k), backlash_mm=BACKLASH_MM, guide_friction_n=GUIDE_FRICTION_N[a]))


def _lead_error(b: _Build) -> None:
    for k, a in (("axis_x", "x"), ("axis_y", "y")):
        g = b.draw(f"lead.{a}")
        setattr(b, k, dataclasses.replace(
            getattr(b, k), lead_error_um_per_300mm=float(g.uniform(-LEAD_C7_UM_PER_300MM, LEAD_C7_UM_PER_300MM)),
            lead_wobble_um=LEAD_WOBBLE_UM, lead_wobble_phase_rad=float(g.uniform(0.0, 2.0 * math.pi))))


def _compliance(b: _Build) -> None:
    for k in ("axis_x", "axis_y"):
        setattr(b, k, dataclasses.replace(getattr(b, k), axial_stiffness_n_per_mm=AXIAL_STIFFNESS_N_PER_MM))
    b.gantry = GantryConfig(post_stiffness_n_per_mm=POST_STIFFNESS_N_PER_MM, beam_ei_n_mm2=BEAM_EI_N_MM2)


def _loadcell(b: _Build) -> None:
    b.loadcell = dataclasses.replace(b.loadcell, crosstalk=CELL_CROSSTALK, noise_fs_rms=CELL_NOISE_FS_RMS,
                                     drift_fs_per_30min=CELL_DRIFT_FS_PER_30MIN)


IMPERFECTIONS: Dict[str, Imperfection] = {i.name: i for i in (
    Imperfection("velocity_loop", f"PI velocity loop {PI_BANDWIDTH_HZ:g} Hz at {1e3 / PI_LOOP_US:g} kHz, "
                 "torque limit, friction and screw drag", _velocity_loop, False),
    Imperfection("encoder", f"velocity from the 1000 CPR encoder, {VELOCITY_FILTER_HZ:g} Hz filter", _encoder, False),
    Imperfection("ripple", f"BLDC torque ripple {RIPPLE_FRACTION:.0%}, {RIPPLE_PER_REV}/rev", _ripple, False),
    Imperfection("backlash", f"ball-screw backlash {BACKLASH_MM * 1e3:g} um", _backlash, True),
    Imperfection("lead_error", f"lead error C7 (+-{LEAD_C7_UM_PER_300MM:g} um/300 mm)", _lead_error, True),
    Imperfection("compliance", "screw, post and gantry compliance", _compliance, True),
    Imperfection("loadcell", "load cell noise, drift, cross-talk", _loadcell, False),
)}

PROFILES: Dict[str, FrozenSet[str]] = {"ideal": frozenset(), "hardware": frozenset(IMPERFECTIONS)}


@dataclass(frozen=True)
class Plant:
    """A plant: the imperfections switched on, and the spec it was named by."""

    spec: str
    terms: FrozenSet[str]

    @property
    def ideal(self) -> bool:
        return not self.terms

    @property
    def drive_identical_to_ideal(self) -> bool:
        """The drives' loop is the ideal one (the lag the firmware is configured for by default)."""
        return not self.terms & {"velocity_loop", "encoder", "ripple"}


def parse(spec: str) -> Plant:
    """The plant a spec names: ``profile`` then any ``+imperfection`` / ``-imperfection``."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"plant must be a profile name ({', '.join(PROFILES)}), got {spec!r}")
    text = spec.strip()
    m = re.fullmatch(r"([A-Za-z_]+)((?:\s*[+-]\s*[A-Za-z_]+)*)", text)
    if m is None:
        raise ValueError(f"plant {spec!r}: expected a profile then +name / -name terms, e.g. 'ideal+backlash'")
    base = m.group(1)
    terms = re.findall(r"([+-])\s*([A-Za-z_]+)", m.group(2))
    if base not in PROFILES:
        raise ValueError(f"plant {spec!r}: unknown profile {base!r}; profiles are {', '.join(PROFILES)}")
    on = set(PROFILES[base])
    for op, name in terms:
        if name not in IMPERFECTIONS:
            raise ValueError(f"plant {spec!r}: unknown imperfection {name!r}; they are {', '.join(IMPERFECTIONS)}")
        (on.add if op == "+" else on.discard)(name)
    return Plant(text, frozenset(on))


def rig_config(plant, seed: int = 0, **overrides):
    """The :class:`gard_emulator.rig.RigConfig` of ``plant`` (a spec or a :class:`Plant`) for ``seed``."""
    from .rig import RigConfig

    p = parse(plant) if isinstance(plant, str) else plant
    base = RigConfig(seed=seed, **overrides)
    b = _Build(seed, base.axis_x, base.axis_y, base.drive, base.loadcell, base.gantry)
    for name in IMPERFECTIONS:          # a fixed order: the result does not depend on the spec's
        if name in p.terms:
            IMPERFECTIONS[name].apply(b)
    return dataclasses.replace(base, axis_x=b.axis_x, axis_y=b.axis_y, drive=b.drive, loadcell=b.loadcell,
                               gantry=b.gantry, plant=p.spec)


# -- identification ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Identified:
    """What the drive bench measured on the x drive of a plant."""

    bandwidth_hz: float        # -3 dB of |V(jw) / demand(jw)| from a small step
    ramp_lag_us: float         # how far the reported velocity (0x606C) lags a demand ramp
    stop_lag_s: float          # extra stopping distance / speed when braking at a_max from 50 mm/s


class _DriveBench:
    """The x drive of a rig with ``plant``'s settings, driven through its object dictionary
    (as a commissioning tool would over SDO), sampled every loop period."""

    def __init__(self, plant: Plant, seed: int = 0):
        from .rig import Rig

        self.rig = Rig(rig_config(plant, seed))
        self.d = self.rig.drives[contract.NODE_X]
        self.rig.run_until(self.rig.config.drive.boot_us + 1000)
        self.rig.gpio_write(contract.DRIVE_ENABLE, 1)
        od = self.d.od
        od.set(od.entry(0x6060, 0), contract.MODE_CSV)
        for cw in (0x06, 0x07, 0x0F):
            od.set(od.entry(0x6040, 0), cw)
        self.L = self.rig.config.drive.loop_us

    def run(self, demand_counts_s: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply one demand per loop period; (the drive's reference, exact velocity, 0x606C), counts/s."""
        od, d = self.d.od, self.d
        e = od.entry(0x60FF, 0)
        ref, v, rep = [], [], []
        for u in demand_counts_s:
            od.set(e, int(round(u)))
            self.rig.run_for(self.L)
            ref.append(d.velocity_reference())
            v.append(d.velocity_counts_s)
            rep.append(d.velocity_actual())
        return np.array(ref), np.array(v), np.array(rep)

    def position_uc(self) -> int:
        self.d.catch_up()
        return self.d.axis.pos_uc


@functools.lru_cache(maxsize=64)
def identify(plant, seed: int = 0) -> Identified:
    """Measure the x drive of ``plant``: loop bandwidth, ramp lag and stopping lag."""
    p = parse(plant) if isinstance(plant, str) else plant
    cpr = contract.COUNTS_PER_REV
    cpmm = contract.counts_per_mm()
    # 1. bandwidth: at 5 rev/s (away from the friction's sign change) a +2 rev/s step (large
    # against the torque ripple's speed ripple, small enough for the torque limit)
    b = _DriveBench(p, seed)
    L = b.L
    dt = L * 1e-6
    n_settle, n = int(0.3e6 / L), int(0.2e6 / L)
    v0 = 5.0 * cpr
    b.run(np.full(n_settle, v0))
    ref, v, _ = b.run(np.full(n, v0 + 2.0 * cpr))
    f_bw = _bandwidth_hz(ref - v0, v - v0, dt)
    # 2. ramp lag of 0x606C behind a 100 rev/s^2 ramp from 5 rev/s (the last 40 ms averaged).
    # Each period's demand is the ramp at the period's middle: the held demand then matches the
    # continuous ramp, and the lag is the drive's alone.
    b = _DriveBench(p, seed)
    b.run(np.full(n_settle, v0))
    a = 100.0 * cpr
    k = np.arange(int(0.1e6 / L))
    t_end = (k + 1) * dt
    _, _, rep = b.run(v0 + a * (k + 0.5) * dt)
    tail = t_end > t_end[-1] - 0.04
    ramp_lag = float(np.mean(v0 + a * t_end[tail] - rep[tail]) / a * 1e6)
    # 3. stopping lag: 50 mm/s, then the demand ramps to 0 at a_max, 1 ms steps (the firmware's
    # tick); the motor's travel beyond the demand's, per unit speed
    b = _DriveBench(p, seed)
    vs = 50.0 * cpmm
    b.run(np.full(n_settle, vs))
    a_max = contract.MAX_ACCEL_REV_S2 * cpr
    tick = np.arange(1, int(vs / a_max / 1e-3) + 2) * 1e-3
    cmd_ticks = np.maximum(vs - a_max * tick, 0.0)
    per_tick = max(1, 1000 // L)
    cmd = np.concatenate([np.repeat(cmd_ticks, per_tick), np.zeros(int(0.1e6 / L))])
    p0 = b.position_uc()
    _, v, _ = b.run(cmd)
    travel = np.cumsum(v) * L * 1e-6            # counts, from the velocity samples (good to 1e-3)
    demand_travel = float(np.sum(cmd) * L * 1e-6)
    exact = (b.position_uc() - p0) / 1e6
    peak = max(float(np.max(travel)) + (exact - float(travel[-1])), exact)
    stop_lag = (peak - demand_travel) / vs
    return Identified(bandwidth_hz=f_bw, ramp_lag_us=ramp_lag, stop_lag_s=stop_lag)


def _bandwidth_hz(u: np.ndarray, y: np.ndarray, dt: float) -> float:
    """-3 dB frequency of y/u from a step: the spectra of the increments (impulse responses)."""
    du = np.diff(np.concatenate([[0.0], u]))
    dy = np.diff(np.concatenate([[0.0], y]))
    n = 1 << (len(du) * 8 - 1).bit_length()      # zero-padded for a fine frequency grid
    f = np.fft.rfftfreq(n, dt)
    with np.errstate(divide="ignore", invalid="ignore"):   # (the reference's spectral zeros)
        h = np.abs(np.fft.rfft(dy, n) / np.fft.rfft(du, n))
    below = np.flatnonzero(h < 1.0 / math.sqrt(2.0))
    if not len(below):
        return float(f[-1])
    k = int(below[0])
    # linear interpolation between the last point above and the first below
    f0, f1, h0, h1 = f[k - 1], f[k], h[k - 1], h[k]
    return float(f0 + (1.0 / math.sqrt(2.0) - h0) * (f1 - f0) / (h1 - h0))


def device_settings(plant, seed: int = 0) -> Dict[str, float]:
    """The device configuration for ``plant``: ``drive_lag_us`` (the firmware's feed-forward of
    the drives' lag, gard_fw_config_t) and ``lag_s`` (the stopping guard, ControlParams).

    On the ideal plant these are the defaults (the drives' known 2 ms lag; the guard's 5 ms).
    Otherwise they come from :func:`identify`: the feed-forward is the measured ramp lag, and
    the guard keeps its margin over the ideal drive's measured stopping lag."""
    p = parse(plant) if isinstance(plant, str) else plant
    ideal = identify(parse("ideal"), seed)
    if p.drive_identical_to_ideal:
        from .rig import RigConfig

        return {"drive_lag_us": int(RigConfig().drive.velocity_tau_us), "lag_s": GUARD_LAG_S}
    m = identify(p, seed)
    return {"drive_lag_us": max(0, int(round(m.ramp_lag_us))),
            "lag_s": max(GUARD_LAG_S, GUARD_LAG_S + m.stop_lag_s - ideal.stop_lag_s)}
