"""``gard sim SCENARIO``: one experiment from a scenario file, run hardware-in-the-loop.

A scenario is a TOML (or JSON) file; the firmware runs on the emulated device
(pygard.hil), boots, homes, moves to the start, runs the mode with the
patient model and faults given, and the runner writes metrics (JSON) and the
per-tick telemetry (NPZ). The format, every key optional unless marked:

    name = "powered-circle"            # required
    seed = 1
    duration_s = 20.0                  # required: time in the mode

    [map]                              # required
    shape = "circle"                   # a pygard.experiments shape (lemniscate, circle,
                                       #   hand_closed, hand_line), or one of:
    # curve = "x**2 + y**2 - 100**2"   #   trajectory f = 0 (mm), with band_mm, extent
    # area = "..."                     #   F < 0
    # rom = "path.csv"                 #   recorded closed path (fan fill)
    # image = "map.png"                #   dark = permitted, with res_mm, origin_mm
    # file = "map.npz"                 #   a saved map
    # workspace = true                 #   every cell permitted
    band_mm = 0.5
    res_mm = 0.25
    extent = [0, 650, 0, 550]

    [spring]                           # optional Spring Force Map
    zone_mm = 12.0
    method = "distance"                # or "paper"
    shift = 0

    [mode]
    name = "powered"                   # required: powered transparent aan_hard aan_soft guided
    start = [425.0, 275.0]             # default: the shape's start, else the map centre

    [params]                           # any pygard.core.ControlParams field
    path_speed_mm_s = 50.0

    [patient]
    kind = "none"                      # none | constant | follow | circle | hold | lissajous
    # constant:  force_n = [fx, fy]
    # follow:    the shape's ideal curve, lap_s, lead (fraction of a lap ahead)
    # circle:    center_mm, radius_mm, period_s, phase_lead
    # hold:      points = [[x, y], ...], move_s, hold_s
    # lissajous: center_mm, amplitude_mm, freq_hz = [fx, fy]
    stiffness_n_mm = 0.3               # hand impedance (follow, circle, hold, lissajous)
    damping_n_s_mm = 0.0
    max_force_n = 40.0
    tremor_n = 0.0
    noise_n = 0.0                      # injected load-cell noise (Table 3): uniform +-N per axis

    [[faults]]                         # any emulator.faults class, at a time after the mode starts
    kind = "CanDrop"
    at_s = 1.0
    until_s = 1.5
    args = { cob_ids = [0x181] }

    [metrics]                          # what to compute (default: all that apply)
    skip_s = 0.0                       # ignore the first seconds (spin-up)
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from . import experiments as E
from . import maps, metrics
from .core import ControlParams, Controller, MotionRestrictionMap, SpringForceMap
from .errors import GardInvalidArgument

DEFAULT_EXTENT = (0.0, 650.0, 0.0, 550.0)


def load(path) -> dict:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise GardInvalidArgument(f"{path}: cannot read scenario ({e})") from e
    try:
        if path.suffix == ".json":
            sc = json.loads(text)
        else:
            import tomllib

            sc = tomllib.loads(text)
    except ValueError as e:
        raise GardInvalidArgument(f"{path}: not a valid scenario file ({e})") from e
    sc.setdefault("_dir", str(path.parent))
    validate(sc, str(path))
    return sc


def validate(sc: dict, where: str = "scenario") -> None:
    for key in ("name", "duration_s", "map", "mode"):
        if key not in sc:
            raise GardInvalidArgument(f"{where}: missing required key {key!r}")
    if not (isinstance(sc["duration_s"], (int, float)) and 0 < sc["duration_s"] <= 3600):
        raise GardInvalidArgument(f"{where}: duration_s must be a number in (0, 3600], got {sc['duration_s']!r}")
    if "name" not in sc["mode"]:
        raise GardInvalidArgument(f"{where}: [mode] needs a name")
    fields = set(ControlParams().as_dict())
    bad = set(sc.get("params", {})) - fields
    if bad:
        raise GardInvalidArgument(f"{where}: unknown [params] {sorted(bad)}; known: {sorted(fields)}")
    kinds = {"none", "constant", "follow", "circle", "hold", "lissajous"}
    kind = sc.get("patient", {}).get("kind", "none")
    if kind not in kinds:
        raise GardInvalidArgument(f"{where}: patient kind {kind!r} is not one of {sorted(kinds)}")


@dataclass
class Built:
    mrm: MotionRestrictionMap
    shape: Optional[E.Shape]
    spring: Optional[SpringForceMap]
    controller: Controller
    start: tuple


def _expr(text):
    from .mapcli import _expr as expr

    return expr(text)


def build(sc: dict) -> Built:
    """The map, spring field and controller a scenario describes."""
    m = sc["map"]
    res = float(m.get("res_mm", E.RES_MM))
    band = float(m.get("band_mm", E.BAND_MM))
    ext = tuple(m.get("extent", DEFAULT_EXTENT))
    base = Path(sc.get("_dir", "."))
    shape = None
    if "shape" in m:
        shape = E.shape(m["shape"], res_mm=res, band_mm=band)
        mrm = shape.mrm
    elif "curve" in m:
        mrm = maps.from_implicit(_expr(m["curve"]), band, ext, res)
    elif "area" in m:
        mrm = maps.from_area(_expr(m["area"]), ext, res)
    elif "rom" in m:
        mrm = maps.from_rom(np.loadtxt(base / m["rom"], delimiter=","), ext, res)
    elif "image" in m:
        mrm = maps.from_image(base / m["image"], res, tuple(m.get("origin_mm", (0.0, 0.0))))
    elif "file" in m:
        mrm = MotionRestrictionMap.load(base / m["file"])
    elif m.get("workspace"):
        mrm = maps.from_area(lambda X, Y: -np.ones_like(X), ext, max(res, 1.0))
    elif "rom_stroke" in m:  # a seeded 'hand-drawn' ROM recording (pygard.experiments.hand_stroke)
        path = E.hand_stroke(int(m["rom_stroke"]), True, n=600, size_mm=float(m.get("size_mm", 120.0)))
        mrm = maps.from_rom(path, ext, res)
    else:
        raise GardInvalidArgument("[map] needs one of shape, curve, area, rom, rom_stroke, image, file, workspace")
    spring = None
    if "spring" in sc:
        s = sc["spring"]
        spring = SpringForceMap(mrm, float(s.get("zone_mm", 12.0)), shift=int(s.get("shift", 0)),
                                method=s.get("method", "distance"))
    params = ControlParams(**{"workspace_min_mm": (5.0, 5.0), "workspace_max_mm": (645.0, 545.0),
                              **sc.get("params", {})})
    if shape is not None and "path_dir" not in sc.get("params", {}):
        params = params.replace(path_dir=shape.start_dir)
    ctrl = Controller(mrm, params, spring=spring)
    if "start" in sc["mode"]:
        start = tuple(float(v) for v in sc["mode"]["start"])
    elif shape is not None:
        start = tuple(float(v) for v in shape.start)
    else:
        x0, x1, y0, y1 = mrm.extent_mm
        start = ((x0 + x1) / 2, (y0 + y1) / 2)
    return Built(mrm, shape, spring, ctrl, start)


def make_patient(sc: dict, built: Built, t0_s: float):
    """The emulator patient model of a scenario, its time starting at t0_s."""
    from emulator import patient as P

    p = sc.get("patient", {})
    kind = p.get("kind", "none")
    imp = dict(stiffness_n_mm=float(p.get("stiffness_n_mm", 0.3)),
               damping_n_s_mm=float(p.get("damping_n_s_mm", 0.0)),
               max_force_n=float(p.get("max_force_n", 40.0)), tremor_n=float(p.get("tremor_n", 0.0)))
    hand = None
    if kind == "constant":
        fx, fy = p.get("force_n", (0.0, 0.0))
        hand = P.ConstantForce(float(fx), float(fy))
    elif kind == "follow":
        if built.shape is None:
            raise GardInvalidArgument("patient 'follow' needs a [map] shape to follow")
        pts = built.shape.ideal_pts
        lap = float(p.get("lap_s", 6.0))
        lead = float(p.get("lead", 0.03))

        def path(t, pts=pts, lap=lap, lead=lead):
            k = int(((max(t - t0_s, 0.0) / lap) + lead) * len(pts)) % len(pts)
            return float(pts[k, 0]), float(pts[k, 1])
        hand = P.SpringHand(path, **imp)
    elif kind == "circle":
        cx, cy = p.get("center_mm", E.CENTER)
        r = float(p.get("radius_mm", 60.0))
        w = 2 * math.pi / float(p.get("period_s", 3.0))
        ph = float(p.get("phase_lead", 0.35))

        def path(t, cx=cx, cy=cy, r=r, w=w, ph=ph):
            a = w * max(t - t0_s, 0.0) + ph
            return cx + r * math.cos(a), cy + r * math.sin(a)
        hand = P.SpringHand(path, **imp)
    elif kind == "lissajous":
        cx, cy = p.get("center_mm", E.CENTER)
        ax, ay = p.get("amplitude_mm", (200.0, 200.0))
        fx, fy = p.get("freq_hz", (0.14, 0.2))

        def path(t, cx=cx, cy=cy, ax=ax, ay=ay, fx=fx, fy=fy):
            tt = max(t - t0_s, 0.0)
            return cx + ax * math.sin(2 * math.pi * fx * tt), cy + ay * math.sin(2 * math.pi * fy * tt)
        hand = P.SpringHand(path, **imp)
    elif kind == "hold":
        hand = P.HoldAtPoints([tuple(q) for q in p["points"]], built.start, move_s=float(p.get("move_s", 1.5)),
                              hold_s=float(p.get("hold_s", 2.0)), t0_s=t0_s, **imp)
    noise = float(p.get("noise_n", 0.0))
    if noise > 0:
        n = P.ForceNoise(noise)
        hand = n if hand is None else hand + n
    return hand or P.NoHand()


def run(sc: dict, out_dir: Optional[Path] = None, progress=None, via: str = "hil") -> dict:
    """Run a scenario; returns the metrics (and writes metrics.json +
    telemetry.npz into out_dir when given). ``via="hil"`` drives the
    firmware directly (fast, per-tick telemetry with the emulator's true
    positions); ``via="device"`` drives it as a PC would, over CANopen with
    pygard.device on a python-can virtual bus (TPDO telemetry at 100 Hz)."""
    if via == "device":
        return run_device(sc, out_dir, progress)
    if via != "hil":
        raise GardInvalidArgument(f"via must be 'hil' or 'device', got {via!r}")
    from emulator import faults as F
    from emulator.rig import Rig, RigConfig

    from .hil import EmulatedDevice

    built = build(sc)
    rig = Rig(RigConfig(seed=int(sc.get("seed", 1))))
    dev = EmulatedDevice(rig, built.controller)
    boot_s = dev.boot_and_home()
    dev.move_to(*built.start, speed_mm_s=100.0)
    t0_us = rig.now_us()
    rig.set_patient(make_patient(sc, built, t0_us / 1e6))
    for f in sc.get("faults", []):
        cls = getattr(F, f["kind"], None)
        if cls is None or not isinstance(cls, type) or not issubclass(cls, F.Fault):
            raise GardInvalidArgument(f"unknown fault kind {f['kind']!r}")
        until = f.get("until_s")
        rig.faults.at(t0_us + int(f["at_s"] * 1e6), cls(**f.get("args", {})),
                      None if until is None else t0_us + int(until * 1e6))
    dev.run_mode(sc["mode"]["name"])
    if progress:
        progress(f"{sc['name']}: running {sc['duration_s']} s of {sc['mode']['name']}")
    tel = dev.record(float(sc["duration_s"]))
    res = evaluate(sc, built, tel, rig)
    res.update({"name": sc["name"], "boot_and_home_s": boot_s, "final_state": dev.state,
                "faults": dev.faults[0]})
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "metrics.json").write_text(json.dumps(res, indent=1))
        np.savez_compressed(out_dir / "telemetry.npz", **{k: getattr(tel, k) for k in tel.__dataclass_fields__})
    res["_telemetry"] = tel
    res["_built"] = built
    return res


def evaluate(sc: dict, built: Built, tel, rig, lag: int = 1) -> dict:
    """The paper's metrics on a run's telemetry (HIL: the emulator's true
    positions per tick; device: the firmware's positions per TPDO set).
    Velocity MAE compares the target sent with the velocity measured ``lag``
    telemetry rows later (HIL: the next tick; device: the same TPDO set)."""
    t = tel.t_s - tel.t_s[0]
    skip = int(np.searchsorted(t, float(sc.get("metrics", {}).get("skip_s", 0.0))))
    pos = tel.true_pos_mm[skip:]
    out = {"ticks": len(tel), "duration_s": float(sc["duration_s"])}
    d = metrics.distance_outside(built.mrm, pos)
    # (far from any permitted cell, e.g. in a zone around a point: not a restriction metric)
    out["mae_mm"] = float(np.mean(d)) if np.all(np.isfinite(d)) else None
    out["max_outside_mm"] = float(np.max(d)) if np.all(np.isfinite(d)) else None
    if built.shape is not None:
        di = built.shape.ideal_distance(pos[::10])
        out["ideal_mean_mm"] = float(np.mean(di))
        out["ideal_max_mm"] = float(np.max(di))
    v = tel.vel_mm_s[skip:]
    out["mean_speed_mm_s"] = float(np.mean(np.hypot(*v.T)))
    n = len(tel.t_s)
    # Table 2: the desired velocity (the admittance's, what the motion source
    # asked for) against the drives' measured velocity.
    ex, ey = metrics.velocity_mae(tel.desired_mm_s[skip:n - lag], tel.vel_mm_s[skip + lag:])
    out["vel_mae_mm_s"] = [ex, ey]
    out["mean_force_n"] = float(np.mean(np.hypot(*tel.force_n[skip:].T)))
    p = sc.get("patient", {})
    if p.get("kind") == "hold" and built.spring is not None:
        out.update(_hold_points(sc, built, tel))
    return out


@dataclass
class _DeviceTelemetry:
    """pygard.device telemetry under the names evaluate() reads."""

    t_s: np.ndarray
    true_pos_mm: np.ndarray
    vel_mm_s: np.ndarray
    desired_mm_s: np.ndarray
    force_n: np.ndarray
    state: np.ndarray

    def __len__(self):
        return len(self.t_s)


DEVICE_GRID = (2600, 2200, 0.25)  # the emulated controller's map: 650 x 550 mm at 0.25 mm
# ControlParams fields the device takes over SDO under the same names (0x2100)
DEVICE_PARAMS = ("path_speed_mm_s", "mass_kg", "damping_n_s_per_m", "friction_mu", "k_n_per_mm",
                 "c_n_s_per_mm", "lookahead_s", "guide_k_n_per_mm", "guide_c_n_s_per_mm",
                 "guide_lead_mm", "recovery_speed_mm_s")


def onto_grid(mrm: MotionRestrictionMap, width: int, height: int, res: float) -> MotionRestrictionMap:
    """A map resampled at the cell centres of another grid (origin 0, 0)."""
    xs = (np.arange(width) + 0.5) * res
    ys = (np.arange(height) + 0.5) * res
    ox, oy = mrm.origin_mm
    i = np.floor((xs - ox) / mrm.res_mm).astype(np.int64)
    j = np.floor((ys - oy) / mrm.res_mm).astype(np.int64)
    okx = (i >= 0) & (i < mrm.width)
    oky = (j >= 0) & (j < mrm.height)
    src = mrm.to_mask()
    out = np.zeros((height, width), dtype=bool)
    out[np.ix_(oky, okx)] = src[np.ix_(j[oky], i[okx])]
    return MotionRestrictionMap.from_mask(out, res)


def run_device(sc: dict, out_dir: Optional[Path] = None, progress=None, factor: float = 6.0) -> dict:
    """A scenario driven over CANopen (pygard.device), as a clinician's PC
    would: upload the map, set parameters and limits, move to the start, run
    the mode, stream telemetry. The emulated world (patient, faults) is set
    up on the rig directly, as the real world would be."""
    import uuid

    from .device import EmulatedBench, GardDevice

    built = build(sc)
    w, h, res = DEVICE_GRID
    dev_map = MotionRestrictionMap(w, h, res)
    spring = None
    if "spring" in sc:
        spring = SpringForceMap(dev_map, float(sc["spring"].get("zone_mm", 12.0)), shift=2,
                                method=sc["spring"].get("method", "distance"), build=False)
    else:
        spring = SpringForceMap(dev_map, 12.0, shift=2, build=False)
    ctrl = Controller(dev_map, ControlParams(workspace_min_mm=(5.0, 5.0), workspace_max_mm=(645.0, 545.0)),
                      spring=spring)
    channel = f"gard-{uuid.uuid4().hex[:8]}"
    with EmulatedBench(ctrl, channel=channel, factor=factor, seed=int(sc.get("seed", 1))) as bench:
        rig = bench.rig
        with GardDevice.connect("virtual", channel) as dev:
            dev.wait_state("homing", "ready", timeout_s=60)
            if not dev.homed:
                dev.home()
            dev.wait_state("ready", timeout_s=60)
            boot_s = rig.now_us() / 1e6
            upload_wall = dev.upload_map(onto_grid(built.mrm, w, h, res))
            params = built.controller.params
            dev.set_params(**{name: getattr(params, name) for name in DEVICE_PARAMS})
            dev.set_params(path_dir_x=params.path_dir[0], path_dir_y=params.path_dir[1],
                           path_centerline=int(params.path_centerline))
            if "spring" in sc:
                dev.set_params(zone_mm=float(sc["spring"].get("zone_mm", 12.0)),
                               zone_method=0 if sc["spring"].get("method", "distance") == "distance" else 1)
            dev.move_to(*built.start, speed_mm_s=100.0, wait_s=60.0)
            t0_us = rig.now_us()
            rig.set_patient(make_patient(sc, built, t0_us / 1e6))
            for f in sc.get("faults", []):
                from emulator import faults as F

                until = f.get("until_s")
                rig.faults.at(t0_us + int(f["at_s"] * 1e6), getattr(F, f["kind"])(**f.get("args", {})),
                              None if until is None else t0_us + int(until * 1e6))
            dev.run(sc["mode"]["name"])
            if progress:
                progress(f"{sc['name']}: running {sc['duration_s']} s of {sc['mode']['name']} over CANopen")
            end_us = t0_us + float(sc["duration_s"]) * 1e6
            t = dev.record(until=lambda: rig.now_us() >= end_us)
            final = dev.state
            faults = dev.faults
    tel = _DeviceTelemetry(t_s=np.arange(len(t)) * 0.01, true_pos_mm=t.pos_mm, vel_mm_s=t.vel_mm_s,
                           desired_mm_s=t.target_mm_s, force_n=t.force_n, state=t.state)
    res_ = evaluate(sc, built, tel, None, lag=0)
    res_.update({"name": sc["name"], "via": "device", "boot_and_home_s": boot_s, "final_state": final,
                 "faults": faults, "map_upload_wall_s": upload_wall, "telemetry_rows": len(t)})
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "metrics.json").write_text(json.dumps(res_, indent=1, default=float))
        t.save(out_dir / "telemetry.npz")
    res_["_telemetry"] = tel
    res_["_built"] = built
    return res_


def _hold_points(sc, built, tel) -> dict:
    """Fig. 10: at the end of each hold, the distance from the permitted
    centre and the hand force (the emulator's true force)."""
    p = sc["patient"]
    move_s, hold_s = float(p.get("move_s", 1.5)), float(p.get("hold_s", 2.0))
    t = tel.t_s - tel.t_s[0]
    centre = np.asarray(sc["mode"].get("start", E.CENTER), dtype=float)
    dist, force = [], []
    for i in range(len(p["points"])):
        t_end = (i + 1) * (move_s + hold_s)
        sel = (t > t_end - 0.4 * hold_s) & (t <= t_end)
        if not np.any(sel):
            continue
        dist.append(float(np.mean(np.hypot(*(tel.true_pos_mm[sel] - centre).T))))
        force.append(float(np.mean(np.hypot(*tel.force_n[sel].T))))
    r2, k, b = metrics.hooke_r2(dist, force) if len(dist) >= 3 else (float("nan"),) * 3
    return {"hold_distance_mm": dist, "hold_force_n": force, "hooke_r2": r2, "k_fit_n_per_mm": k}
