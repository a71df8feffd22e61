"""``gard sim SCENARIO``: one experiment from a scenario file, run hardware-in-the-loop.

A scenario is a TOML (or JSON) file; the firmware runs on the emulated device
(pygard.sim.hil), boots, homes, moves to the start, runs the mode with the
patient model and faults given, and the runner writes metrics (JSON) and the
per-tick telemetry (NPZ). The format (``SCHEMA`` below is the whole of it:
an unknown key, a value of the wrong type — a bool is not a number, a float
not a whole number — or out of its range is refused with its key path):

    name = "powered-circle"            # required
    seed = 1                           # whole number 0 .. 2^32 - 1
    duration_s = 20.0                  # required: time in the mode, (0, 3600] s
    plant = "ideal"                    # the emulated plant (gard_emulator.plant): "ideal", "hardware",
                                       #   or a profile with +name / -name imperfections

    [map]                              # required: exactly one source
    shape = "circle"                   # a pygard.sim.experiments shape (lemniscate, circle,
                                       #   hand_closed, hand_line), or one of:
    # curve = "x**2 + y**2 - 100**2"   #   trajectory f = 0 (mm, pygard/expr.py), with band_mm, extent
    # area = "..."                     #   F < 0, or a condition; with extent
    # rom = "path.csv"                 #   recorded trace x,y (mm): rom_method = "polygon"
                                       #   (default) | "fan", rom_trace = "auto" | "closed" | "open"
    # rom_stroke = 3                   #   a seeded 'hand-drawn' ROM trace, size_mm
    # image = "map.png"                #   permitted = "dark" | "light", threshold, origin_mm
    # file = "map.npz"                 #   a saved map
    # workspace = true                 #   every cell permitted
    band_mm = 0.5
    res_mm = 0.25
    extent = [0, 650, 0, 550]
    # Files (rom, image, file) are relative to the scenario's folder and must
    # lie inside its folder tree (gard sim --allow-outside lifts this).

    [spring]                           # optional Spring Force Map
    zone_mm = 12.0
    method = "distance"                # or "paper"
    shift = 0                          # 0 .. 4

    [mode]
    name = "powered"                   # required: powered transparent aan_hard aan_soft guided
    start = [425.0, 275.0]             # default: the shape's start, else the map centre

    [params]                           # any pygard.core.ControlParams field, its type
    path_speed_mm_s = 50.0

    [patient]
    kind = "none"                      # none | constant | follow | circle | hold | lissajous
    # constant:  force_n = [fx, fy]
    # follow:    the shape's ideal curve, lap_s, lead (fraction of a lap ahead)
    # circle:    center_mm, radius_mm, period_s, phase_lead
    # hold:      points = [[x, y], ...] (required), move_s, hold_s
    # lissajous: center_mm, amplitude_mm, freq_hz = [fx, fy]
    stiffness_n_per_mm = 0.3               # hand impedance (follow, circle, hold, lissajous)
    damping_n_s_per_mm = 0.0
    max_force_n = 40.0
    tremor_n = 0.0
    noise_n = 0.0                      # injected load-cell noise (Table 3): uniform +-N per axis

    [[faults]]                         # any gard_emulator.faults class, at a time after the mode starts
    kind = "CanDrop"
    at_s = 1.0
    until_s = 1.5
    args = { cob_ids = [0x181] }       # the class's arguments (numbers, text, lists of numbers)

    [metrics]                          # what to compute (default: all that apply)
    skip_s = 0.0                       # ignore the first seconds (spin-up), < duration_s
"""
from __future__ import annotations

import dataclasses
import inspect
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from . import experiments as E
from .. import expr, inputs, maps, metrics, outputs
from .. import schema as S
from ..core import MODES, SPRING_METHODS, ControlParams, Controller, MotionRestrictionMap, SpringForceMap
from ..errors import GardError, GardInvalidArgument

DEFAULT_EXTENT = E.EXTENT
MAX_DURATION_S = 3600.0             # a scenario's time in the mode (telemetry is kept in memory)
MAX_SCENARIO_BYTES = 1 << 20        # a scenario file larger than this is refused unread
OUTPUTS = ("metrics.json", "telemetry.npz")  # what run() writes into its out_dir

MAP_SOURCES = ("shape", "curve", "area", "rom", "rom_stroke", "image", "file", "workspace")
# the options each map source takes (any other is refused, not silently ignored)
MAP_OPTIONS = {
    "shape": {"res_mm", "band_mm"},
    "curve": {"band_mm", "res_mm", "extent"},
    "area": {"res_mm", "extent"},
    "rom": {"res_mm", "extent", "rom_method", "rom_trace", "band_mm"},
    "rom_stroke": {"res_mm", "extent", "size_mm", "rom_method"},
    "image": {"res_mm", "origin_mm", "permitted", "threshold"},
    "file": set(),
    "workspace": {"res_mm", "extent"},
}
PATH_KEYS = ("rom", "image", "file")
_IMPEDANCE = {"stiffness_n_per_mm", "damping_n_s_per_mm", "max_force_n", "tremor_n"}
PATIENT_OPTIONS = {
    "none": set(),
    "constant": {"force_n"},
    "follow": {"lap_s", "lead"} | _IMPEDANCE,
    "circle": {"center_mm", "radius_mm", "period_s", "phase_lead"} | _IMPEDANCE,
    "hold": {"points", "move_s", "hold_s"} | _IMPEDANCE,
    "lissajous": {"center_mm", "amplitude_mm", "freq_hz"} | _IMPEDANCE,
}


def _expression(kind):
    def check(v, path):
        if not isinstance(v, str):
            raise S.Refusal(path, f"must be an expression in x, y (text), got {S.show(v)}")
        try:
            expr.parse(v, "expression", kind=kind)
        except expr.ExpressionError as e:
            raise S.Refusal(path, str(e).split(": ", 1)[1]) from None
        return v
    return S.Custom(check)


def _workspace_point(v, path):
    x0, x1, y0, y1 = DEFAULT_EXTENT
    p = S.Vec(2).check(v, path)
    if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1):
        raise S.Refusal(path, f"must lie in the workspace x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] mm, "
                              f"got {S.show(list(v))}")
    return p


def _workspace_true(v, path):
    if v is not True:
        raise S.Refusal(path, f"must be true (every cell permitted), got {S.show(v)}")
    return v


def _plant_spec(v, path):
    from gard_emulator import plant as P

    if not isinstance(v, str):
        raise S.Refusal(path, f"must be a plant profile (text), got {S.show(v)}")
    try:
        P.parse(v)
    except ValueError as e:
        raise S.Refusal(path, str(e)) from None
    return v


def set_plant(sc: dict, spec: str) -> None:
    """Run ``sc`` on plant ``spec`` (checked: GardInvalidArgument names the problem)."""
    try:
        _plant_spec(spec, ("--plant",))
    except S.Refusal as e:
        raise GardInvalidArgument(f"--plant: {e.why}") from None
    sc["plant"] = spec


def plant_of(sc: dict):
    """The scenario's plant (gard_emulator.plant.Plant), "ideal" unless it says otherwise."""
    from gard_emulator import plant as P

    return P.parse(sc.get("plant", "ideal"))


def _fault_kind(v, path):
    from gard_emulator import faults as F

    S.Str(choices=sorted(F.KINDS)).check(v, path)
    return v


def _fault_args(v, path):
    if not isinstance(v, dict):
        raise S.Refusal(path, f"must be a table of the fault's arguments, got {S.show(v)}")
    for k, x in v.items():
        ok = (isinstance(x, (bool, int, float, str)) or
              (isinstance(x, list) and all(isinstance(i, (int, float)) and not isinstance(i, bool) for i in x)))
        if not ok:
            raise S.Refusal((*path, k), f"must be a number, true/false, text or a list of numbers, got {S.show(x)}")
    return dict(v)


def _params_table() -> S.Table:
    fields = {}
    for f in dataclasses.fields(ControlParams):
        d = f.default
        if isinstance(d, bool):
            fields[f.name] = S.Bool()
        elif isinstance(d, float):
            fields[f.name] = S.Num()
        elif isinstance(d, str):
            fields[f.name] = S.Str(max_len=40)
        elif isinstance(d, tuple):
            fields[f.name] = S.Vec(len(d))
        else:  # pragma: no cover - a new ControlParams field of a new type
            raise TypeError(f"ControlParams.{f.name}: no schema for {type(d).__name__}")
    return S.Table(fields)


_SECONDS = S.Num(0, MAX_DURATION_S, lo_open=True, unit="s")
_FORCE = S.Num(0, 1000.0, unit="N")

SCHEMA = S.root(S.Table({
    "name": S.Str(max_len=200),
    "seed": S.Int(0, 2 ** 32 - 1),
    "duration_s": _SECONDS,
    "plant": S.Custom(_plant_spec),
    "map": S.Table({
        "shape": S.Str(choices=E.SHAPES),
        "curve": _expression(expr.NUMBER),
        "area": _expression(None),
        "rom": S.Str(max_len=4096),
        "rom_stroke": S.Int(0, 2 ** 31 - 1),
        "image": S.Str(max_len=4096),
        "file": S.Str(max_len=4096),
        "workspace": S.Custom(_workspace_true),
        "band_mm": S.Num(0, None, lo_open=True, unit="mm"),
        "res_mm": S.Num(0, None, lo_open=True, unit="mm"),
        "extent": S.Vec(4),
        "origin_mm": S.Vec(2),
        "size_mm": S.Num(0, 300.0, lo_open=True, unit="mm"),
        "rom_method": S.Str(choices=maps.ROM_METHODS),
        "rom_trace": S.Str(choices=("auto", "closed", "open")),
        "permitted": S.Str(choices=tuple(maps.IMAGE_PERMITTED)),
        "threshold": S.Num(0, 1, lo_open=True),
    }),
    "spring": S.Table({
        "zone_mm": S.Num(0, None, lo_open=True, unit="mm"),
        "method": S.Str(choices=tuple(SPRING_METHODS)),
        "shift": S.Int(0, 4),
    }),
    "mode": S.Table({
        "name": S.Str(choices=tuple(m for m in MODES if m != "idle")),
        "start": S.Custom(_workspace_point),
    }, required=("name",)),
    "params": _params_table(),
    "patient": S.Table({
        "kind": S.Str(choices=tuple(PATIENT_OPTIONS)),
        "force_n": S.Vec(2, S.Num(-1000.0, 1000.0, unit="N")),
        "lap_s": _SECONDS,
        "lead": S.Num(0, 1),
        "center_mm": S.Custom(_workspace_point),
        "radius_mm": S.Num(0, 1000.0, lo_open=True, unit="mm"),
        "period_s": _SECONDS,
        "phase_lead": S.Num(-100.0, 100.0, unit="rad"),
        "points": S.List(S.Custom(_workspace_point), 1, 1000),
        "move_s": _SECONDS,
        "hold_s": _SECONDS,
        "amplitude_mm": S.Vec(2, S.Num(0, 1000.0, unit="mm")),
        "freq_hz": S.Vec(2, S.Num(0, 100.0, unit="Hz")),
        "stiffness_n_per_mm": S.Num(0, 100.0, unit="N/mm"),
        "damping_n_s_per_mm": S.Num(0, 100.0, unit="N s/mm"),
        "max_force_n": _FORCE,
        "tremor_n": _FORCE,
        "noise_n": _FORCE,
    }),
    "faults": S.List(S.Table({
        "kind": S.Custom(_fault_kind),
        "at_s": S.Num(0, MAX_DURATION_S, unit="s"),
        "until_s": S.Num(0, MAX_DURATION_S, unit="s"),
        "args": S.Custom(_fault_args),
    }, required=("kind", "at_s")), 0, 100),
    "metrics": S.Table({"skip_s": S.Num(0, MAX_DURATION_S, unit="s")}),
}, required=("name", "duration_s", "map", "mode")))

_INTERNAL = ("_dir", "_allow_outside")  # set by load(), not by the file


def load(path, allow_outside: bool = False) -> dict:
    """Read and check a scenario file (TOML, or JSON by its suffix). Files
    it names are resolved against its folder and, unless ``allow_outside``,
    must lie inside that folder's tree."""
    path = Path(path)
    data = inputs.read_bounded(path, MAX_SCENARIO_BYTES, "scenario")
    try:
        text = data.decode("utf-8")
        if path.suffix == ".json":
            raw = json.loads(text)
        else:
            import tomllib

            raw = tomllib.loads(text)
    except (ValueError, RecursionError) as e:  # (UnicodeDecodeError and TOML/JSON errors are ValueErrors)
        raise GardInvalidArgument(f"{path}: not a valid scenario file ({type(e).__name__}: "
                                  f"{_position(e)})") from None
    try:
        sc = check(raw)
    except GardInvalidArgument as e:
        raise type(e)(f"{path}: {e}") from None
    sc["_dir"] = str(path.resolve().parent)
    sc["_allow_outside"] = bool(allow_outside)
    try:
        for k in PATH_KEYS:
            if k in sc["map"]:
                resolve(sc, k)
    except GardInvalidArgument as e:
        raise GardInvalidArgument(f"{path}: {e}") from None
    return sc


def _position(e: Exception) -> str:
    """Where a TOML/JSON error is, without the file's text."""
    if isinstance(e, json.JSONDecodeError):
        return f"{e.msg} at line {e.lineno}, column {e.colno}"
    if isinstance(e, UnicodeDecodeError):
        return f"not UTF-8 text at byte {e.start}"
    return str(e).splitlines()[0][:200] if str(e) else "unreadable"


def check(raw) -> dict:
    """The checked scenario of a parsed file: the schema, then what one key
    implies for another (one map source and its options, the patient's
    options, fault times and arguments, skip_s within the run)."""
    sc = SCHEMA.check(raw)
    m = sc["map"]
    sources = [k for k in MAP_SOURCES if k in m]
    if len(sources) != 1:
        raise S.SchemaError(f"[map]: needs exactly one of {', '.join(MAP_SOURCES)}, got "
                            f"{', '.join(sources) if sources else 'none'}")
    src = sources[0]
    for k in m:
        if k != src and k not in MAP_OPTIONS[src]:
            raise S.SchemaError(f"[map] {k}: does not apply to a {src} map (it takes "
                                f"{', '.join(sorted(MAP_OPTIONS[src])) or 'no options'})")
    p = sc.get("patient", {})
    kind = p.get("kind", "none")
    for k in p:
        if k not in ("kind", "noise_n") and k not in PATIENT_OPTIONS[kind]:
            raise S.SchemaError(f"[patient] {k}: does not apply to patient kind {kind!r} (it takes "
                                f"{', '.join(sorted(PATIENT_OPTIONS[kind] | {'noise_n'}))})")
    if kind == "hold" and "points" not in p:
        raise S.SchemaError("[patient] points: missing (required for kind 'hold')")
    if kind == "follow" and src != "shape":
        raise S.SchemaError("[patient] kind: 'follow' follows a [map] shape; this map has none")
    for i, f in enumerate(sc.get("faults", [])):
        at = f"[[faults]] #{i + 1}"
        if f["at_s"] > sc["duration_s"]:
            raise S.SchemaError(f"{at} at_s: {f['at_s']:g} s is after the run ends (duration_s "
                                f"{sc['duration_s']:g} s)")
        if "until_s" in f and not f["until_s"] > f["at_s"]:
            raise S.SchemaError(f"{at} until_s: must be after at_s ({f['at_s']:g} s), got {f['until_s']:g}")
        make_fault(f, at)
    if sc.get("metrics", {}).get("skip_s", 0.0) >= sc["duration_s"]:
        raise S.SchemaError(f"[metrics] skip_s: must be less than duration_s ({sc['duration_s']:g} s)")
    if "params" in sc:
        try:
            _params(sc)
        except GardError as e:
            raise S.SchemaError(f"[params]: {e}") from None
    return sc


def validate(sc: dict, where: str = "scenario") -> None:
    """Check a scenario given as a dict (from code; ``load`` checks files)."""
    try:
        check({k: v for k, v in sc.items() if k not in _INTERNAL})
    except GardInvalidArgument as e:
        raise type(e)(f"{where}: {e}") from None


def make_fault(f: dict, where: str = "[[faults]]"):
    """The emulator fault a [[faults]] entry describes (both runners)."""
    from gard_emulator import faults as F

    cls = F.KINDS.get(f["kind"])
    if cls is None:
        raise GardInvalidArgument(f"{where} kind: unknown fault kind {f['kind']!r}; kinds are "
                                  f"{', '.join(sorted(F.KINDS))}")
    args = f.get("args", {})
    sig = inspect.signature(cls)
    takes = [n for n, q in sig.parameters.items() if "Callable" not in str(q.annotation)]
    for k in args:
        if k not in takes:
            raise GardInvalidArgument(f"{where} args.{k}: {f['kind']} takes {', '.join(takes) or 'no arguments'}")
    try:
        sig.bind(**args)
        return cls(**args)
    except (TypeError, ValueError) as e:
        raise GardInvalidArgument(f"{where} args: {f['kind']}({', '.join(takes)}): {e}") from None


def resolve(sc: dict, key: str) -> Path:
    """The file [map] ``key`` names: relative to the scenario's folder,
    inside its folder tree unless the scenario was loaded with allow_outside."""
    base = Path(sc.get("_dir", ".")).resolve()
    p = (base / sc["map"][key]).resolve()
    if not sc.get("_allow_outside", False) and not p.is_relative_to(base):
        raise GardInvalidArgument(f"[map] {key}: {sc['map'][key]!r} is outside the scenario's folder "
                                  f"{str(base)!r} (gard sim --allow-outside permits it)")
    return p


@dataclass
class Built:
    mrm: MotionRestrictionMap
    shape: Optional[E.Shape]
    spring: Optional[SpringForceMap]
    controller: Controller
    start: tuple


def _params(sc: dict) -> ControlParams:
    """The controller parameters: the device's workspace limits and the plant's
    stopping-guard lag (gard_emulator.plant.device_settings), then the scenario's
    [params]; the C core's refusal names the field."""
    from gard_emulator import plant as P

    lag = P.device_settings(plant_of(sc), int(sc.get("seed", 1)))["lag_s"]
    params = ControlParams(**{"workspace_min_mm": (5.0, 5.0), "workspace_max_mm": (645.0, 545.0),
                              "lag_s": lag, **sc.get("params", {})})
    params.check()
    return params


def _map(sc: dict):
    m = sc["map"]
    res = float(m.get("res_mm", E.RES_MM))
    band = float(m.get("band_mm", E.BAND_MM))
    ext = tuple(m.get("extent", DEFAULT_EXTENT))
    if "shape" in m:
        shape = E.shape(m["shape"], res_mm=res, band_mm=band)
        return shape.mrm, shape
    if "curve" in m:
        return maps.from_implicit(expr.parse(m["curve"], "[map] curve", kind=expr.NUMBER), band, ext, res), None
    if "area" in m:
        return maps.from_area(expr.parse(m["area"], "[map] area"), ext, res), None
    if "rom" in m:
        closed = {"auto": None, "closed": True, "open": False}[m.get("rom_trace", "auto")]
        pts = maps.read_points(resolve(sc, "rom"), "[map] rom")
        return maps.from_rom(pts, ext, res, method=m.get("rom_method", "polygon"), closed=closed,
                             band_mm=m.get("band_mm", maps.ROM_BAND_MM)), None
    if "image" in m:
        return maps.from_image(resolve(sc, "image"), res, tuple(m.get("origin_mm", (0.0, 0.0))),
                               threshold=m.get("threshold", 0.5), permitted=m.get("permitted", "dark")), None
    if "file" in m:
        return MotionRestrictionMap.load(resolve(sc, "file")), None
    if m.get("workspace"):
        return maps.from_area(lambda X, Y: -np.ones_like(X), ext, max(res, 1.0)), None
    if "rom_stroke" in m:  # a seeded 'hand-drawn' ROM recording (pygard.sim.experiments.hand_stroke)
        path = E.hand_stroke(int(m["rom_stroke"]), True, n=600, size_mm=float(m.get("size_mm", 120.0)))
        return maps.from_rom(path, ext, res, method=m.get("rom_method", "polygon")), None
    raise GardInvalidArgument(f"[map] needs one of {', '.join(MAP_SOURCES)}")


def build(sc: dict) -> Built:
    """The map, spring field and controller a scenario describes."""
    validate(sc)
    try:
        mrm, shape = _map(sc)
    except GardError as e:
        msg = str(e)
        raise type(e)(msg if msg.startswith("[map]") else f"[map]: {msg}", e.status) from None
    spring = None
    if "spring" in sc:
        s = sc["spring"]
        try:
            spring = SpringForceMap(mrm, float(s.get("zone_mm", 12.0)), shift=int(s.get("shift", 0)),
                                    method=s.get("method", "distance"))
        except GardError as e:
            raise type(e)(f"[spring]: {e}", e.status) from None
    try:
        params = _params(sc)
    except GardError as e:
        raise type(e)(f"[params]: {e}", e.status) from None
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
    from gard_emulator import patient as P

    p = sc.get("patient", {})
    kind = p.get("kind", "none")
    imp = dict(stiffness_n_per_mm=float(p.get("stiffness_n_per_mm", 0.3)),
               damping_n_s_per_mm=float(p.get("damping_n_s_per_mm", 0.0)),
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


def _write_outputs(out_dir, force: bool, res: dict, save_telemetry) -> None:
    """metrics.json and telemetry.npz into out_dir (pygard.outputs: no
    links followed, existing files only with force)."""
    out = outputs.prepare_dir(out_dir, OUTPUTS, force=force)
    public = {k: v for k, v in res.items() if not k.startswith("_")}  # not the telemetry and the built objects
    outputs.write_bytes(out / "metrics.json", json.dumps(public, indent=1, default=float).encode(), force=True)
    with outputs.open_file(out / "telemetry.npz", force=True, what="telemetry") as f:
        save_telemetry(f)


def run(sc: dict, out_dir: Optional[Path] = None, progress=None, via: str = "hil", force: bool = False) -> dict:
    """Run a scenario; returns the metrics (and writes metrics.json +
    telemetry.npz into out_dir when given). ``via="hil"`` drives the
    firmware directly (fast, per-tick telemetry with the emulator's true
    positions); ``via="device"`` drives it as a PC would, over CANopen with
    pygard.device on a python-can virtual bus (TPDO telemetry at 100 Hz)."""
    if via == "device":
        return run_device(sc, out_dir, progress, force=force)
    if via != "hil":
        raise GardInvalidArgument(f"via must be 'hil' or 'device', got {via!r}")
    built = build(sc)
    if out_dir is not None:  # refused before the run, not after it
        outputs.prepare_dir(out_dir, OUTPUTS, force=force)
    return run_on(sc, built, boot(plant_of(sc), int(sc.get("seed", 1))), out_dir, progress, force)


@dataclass
class Booted:
    """A device booted, homed and parked at READY_MM (boot()): what every HIL run starts from."""

    dev: object            # pygard.sim.hil.EmulatedDevice, no controller attached
    boot_s: float          # emulated seconds from power-up to READY


def boot(plant, seed: int) -> Booted:
    """The emulated device of ``plant`` (a gard_emulator.plant.Plant) and ``seed``: powered up,
    booted, homed and moved to READY_MM, with no controller attached. Everything in it is a
    function of (plant, seed) alone — no scenario reaches it — so ``gard report`` boots it once
    per plant and starts each of its runs from a copy (a fork, pygard.sim.report); ``run`` boots it
    for each run. The two give the same run, bit for bit (tests/test_report.py)."""
    from gard_emulator import plant as P
    from gard_emulator.rig import Rig

    from .hil import EmulatedDevice

    rc = P.rig_config(plant, seed)
    rig = Rig(dataclasses.replace(rc, axis_x=dataclasses.replace(rc.axis_x, initial_mm=PARK_MM),
                                  axis_y=dataclasses.replace(rc.axis_y, initial_mm=PARK_MM)))
    # the device configured for the drives it has (their identified lag; the ideal's is known)
    fw = None if plant.drive_identical_to_ideal else {
        "drive_lag_us": P.device_settings(plant, seed)["drive_lag_us"]}
    dev = EmulatedDevice(rig, None, config=fw)
    boot_s = dev.boot_and_home()
    dev.move_to(*READY_MM, speed_mm_s=MOVE_TO_START_MM_S)
    return Booted(dev, boot_s)


def run_on(sc: dict, built: Built, booted: Booted, out_dir: Optional[Path] = None, progress=None,
           force: bool = False) -> dict:
    """The HIL run of a built scenario on a booted device (boot(); it is used up), by run_with;
    metrics.json + telemetry.npz into out_dir when given."""
    if out_dir is not None:  # refused before the run, not after it
        outputs.prepare_dir(out_dir, OUTPUTS, force=force)
    res = run_with(sc, built, booted.dev, booted.dev.rig, progress)
    res.update({"plant": plant_of(sc).spec, "boot_and_home_s": booted.boot_s})
    if out_dir is not None:
        _write_outputs(out_dir, force, res, res["_telemetry"].save)
    return res


def run_with(sc: dict, built: Built, dev, world, progress=None) -> dict:
    """The one scenario runner: a built scenario on any device in READY
    (pygard.device.frontend.Device: the emulated device, or a controller over
    CANopen) in the world it moves in (the emulator's rig: its clock, the
    patient's hand and the injected faults, set up directly as the real world
    would be). The device takes the scenario's controller (Device.load), moves
    to the start, runs the mode with the patient and faults for the
    scenario's duration; returns evaluate()'s metrics with the run's name,
    final state and faults, its telemetry under ``_telemetry``."""
    dev.load(built.controller)
    dev.move_to(*built.start, speed_mm_s=MOVE_TO_START_MM_S, wait_s=60.0)
    t0_us = world.now_us()
    world.set_patient(make_patient(sc, built, t0_us / 1e6))
    _schedule_faults(sc, world, t0_us)
    dev.run(sc["mode"]["name"])
    if progress:
        progress(f"{sc['name']}: running {sc['duration_s']} s of {sc['mode']['name']}")
    tel = dev.record(float(sc["duration_s"]))
    res = evaluate(sc, built, tel)
    res.update({"name": sc["name"], "final_state": dev.state, "faults": dev.faults,
                "_telemetry": tel, "_built": built})
    return res


def evaluate(sc: dict, built: Built, tel) -> dict:
    """The paper's metrics on a run's telemetry, on the positions the paper
    measured: the firmware's, from the motor encoders (HIL: per tick; device:
    per TPDO set). ``handle_*``: the same on the handle's true position (HIL:
    the emulator's, with the plant's lead error, backlash and compliance; the
    device path has none). Velocity MAE compares the target sent with the
    velocity measured ``tel.COMMAND_LAG_ROWS`` rows later (HIL: the next tick;
    device: the same TPDO set)."""
    lag = tel.COMMAND_LAG_ROWS
    t = tel.t_s - tel.t_s[0]
    skip = int(np.searchsorted(t, float(sc.get("metrics", {}).get("skip_s", 0.0))))
    pos = tel.pos_mm[skip:]
    out = {"ticks": len(tel), "duration_s": float(sc["duration_s"])}
    handle = None if tel.true_pos_mm is None else tel.true_pos_mm[skip:]  # None: a device has no such sensor
    for pre, p in (("", pos), ("handle_", handle)):
        if p is None:
            out[pre + "mae_mm"] = out[pre + "max_outside_mm"] = None
            continue
        d = metrics.distance_outside(built.mrm, p)
        # (far from any permitted cell, e.g. in a zone around a point: not a restriction metric)
        out[pre + "mae_mm"] = float(np.mean(d)) if np.all(np.isfinite(d)) else None
        out[pre + "max_outside_mm"] = float(np.max(d)) if np.all(np.isfinite(d)) else None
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


# HIL runs start with the device parked near its home corner (the homing seek takes 0.5 s,
# not 5 s from the emulator's default 100 mm), then travel to the workspace's centre (READY_MM,
# where boot() leaves it) and from there to the scenario's start, at close to v_max: a report
# runs 19 scenarios on up to 9 plants, and the boot is not what it measures.
PARK_MM = 10.0
READY_MM = E.CENTER
MOVE_TO_START_MM_S = 150.0
DEVICE_GRID = (2600, 2200, 0.25)  # the emulated controller's map: 650 x 550 mm at 0.25 mm


def _schedule_faults(sc: dict, rig, t0_us: int) -> None:
    """The scenario's faults on the rig's injector, times from t0_us."""
    for i, f in enumerate(sc.get("faults", [])):
        until = f.get("until_s")
        rig.faults.at(t0_us + int(f["at_s"] * 1e6), make_fault(f, f"[[faults]] #{i + 1}"),
                      None if until is None else t0_us + int(until * 1e6))


def run_device(sc: dict, out_dir: Optional[Path] = None, progress=None, factor: float = 6.0,
               force: bool = False) -> dict:
    """A scenario driven over CANopen (pygard.device), as a clinician's PC
    would: upload the map, set parameters and limits, move to the start, run
    the mode, stream telemetry. The emulated world (patient, faults) is set
    up on the rig directly, as the real world would be."""
    import uuid

    from ..device import EmulatedBench, GardDevice

    if not plant_of(sc).ideal:
        # pygard.device.EmulatedBench builds its own rig (RigConfig(seed)): no plant setting yet
        raise GardInvalidArgument(f"plant {sc['plant']!r}: over CANopen (via device) only the ideal plant "
                                  f"runs; use via hil for other plants")
    built = build(sc)
    if out_dir is not None:  # refused before the run, not after it
        outputs.prepare_dir(out_dir, OUTPUTS, force=force)
    w, h, res = DEVICE_GRID
    dev_map = MotionRestrictionMap(w, h, res)
    zone = sc.get("spring", {})
    spring = SpringForceMap(dev_map, float(zone.get("zone_mm", 12.0)), shift=2,
                            method=zone.get("method", "distance"), build=False)
    ctrl = Controller(dev_map, ControlParams(workspace_min_mm=(5.0, 5.0), workspace_max_mm=(645.0, 545.0)),
                      spring=spring)
    channel = f"gard-{uuid.uuid4().hex[:8]}"
    with EmulatedBench(ctrl, channel=channel, factor=factor, seed=int(sc.get("seed", 1))) as bench:
        with GardDevice.connect("virtual", channel, clock=bench.clock) as dev:  # rows in the rig's time
            dev.wait_state("homing", "ready", timeout_s=60)
            if not dev.homed:
                dev.home()
            dev.wait_state("ready", timeout_s=60)
            boot_s = bench.rig.now_us() / 1e6
            res = run_with(sc, built, dev, bench.rig,
                           progress and (lambda text: progress(text + " over CANopen")))
    res.update({"via": "device", "plant": "ideal", "boot_and_home_s": boot_s,
                "telemetry_rows": len(res["_telemetry"])})
    if out_dir is not None:
        _write_outputs(out_dir, force, res, res["_telemetry"].save)
    return res


def _hold_points(sc, built, tel) -> dict:
    """Fig. 10: at the end of each hold, the distance from the permitted
    centre and the hand force, as the device measures them (encoders, load cell)."""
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
        dist.append(float(np.mean(np.hypot(*(tel.pos_mm[sel] - centre).T))))
        force.append(float(np.mean(np.hypot(*tel.force_n[sel].T))))
    r2, k, b = metrics.hooke_r2(dist, force) if len(dist) >= 3 else (float("nan"),) * 3
    return {"hold_distance_mm": dist, "hold_force_n": force, "hooke_r2": r2, "k_fit_n_per_mm": k}
