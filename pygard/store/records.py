"""What the store holds, as plain records, and the checks every value passes
on its way in (a bad value raises GardInvalidArgument naming it; nothing is
written).

Map references (``map_ref``) name the map of an exercise or a trial:

* ``shape:NAME`` — a built-in trajectory of pygard.sim.experiments (``circle``,
  ``lemniscate``, ``hand_closed``, ``hand_line``);
* ``map:M-...`` — one of the patient's stored maps (a recorded ROM or a path);
* ``game:NAME`` — a game's own level map, which only the game can build
  (it hands the path or map to the trial's end for the metrics);
* ``app:NAME`` — a map made in the app's console that the store does not
  keep (an equation, a PNG, a map edited live); the app hands it to the
  trial's end for the metrics, like a game;
* none — the free workspace.
"""
from __future__ import annotations

import datetime as dt
import functools
import json
import math
import re
from dataclasses import dataclass, field
from typing import Optional

from ..core import MODES
from ..errors import GardInvalidArgument
from . import ids

SIDES = ("left", "right", "both")
LIMBS = ("arm", "shoulder", "elbow", "wrist", "hand")
MAP_KINDS = ("rom", "path")
END_REASONS = ("completed", "stopped", "error", "interrupted")
TRAINING_MODES = tuple(m for m in MODES if m != "idle")
_TOKEN = re.compile(r"[a-z][a-z0-9_]{0,39}\Z")
_LABEL_MAX = 64


def utc(at: Optional[dt.datetime], what: str = "time") -> dt.datetime:
    """An aware time (default now) as naive UTC, the database's form."""
    if at is None:
        return dt.datetime.now(dt.timezone.utc).replace(tzinfo=None)
    if not isinstance(at, dt.datetime) or at.tzinfo is None:
        raise GardInvalidArgument(f"{what} must be a timezone-aware datetime, got {at!r}")
    return at.astimezone(dt.timezone.utc).replace(tzinfo=None)


def aware(t: Optional[dt.datetime]) -> Optional[dt.datetime]:
    return None if t is None else t.replace(tzinfo=dt.timezone.utc)


def choice(value, allowed, what: str) -> str:
    if value not in allowed:
        raise GardInvalidArgument(f"{what} must be one of {', '.join(allowed)}; got {value!r}")
    return value


def token(value, what: str) -> str:
    if not (isinstance(value, str) and _TOKEN.match(value)):
        raise GardInvalidArgument(f"{what} must be a name of lower-case letters, digits and _ "
                                  f"(at most 40, starting with a letter); got {value!r}")
    return value


def label(value, what: str = "label") -> str:
    if not isinstance(value, str) or len(value) > _LABEL_MAX or any(ord(c) < 32 for c in value):
        raise GardInvalidArgument(f"{what} must be one line of at most {_LABEL_MAX} characters")
    return value


def number(value, what: str, lo: float = -math.inf, hi: float = math.inf, optional: bool = True):
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        rng = "" if (lo, hi) == (-math.inf, math.inf) else f" in [{lo:g}, {hi:g}]"
        raise GardInvalidArgument(f"{what} must be a finite number{rng}; got {value!r}")
    return float(value)


def _json_value(v, what: str, depth: int = 0):
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, int):
        if abs(v) > 2 ** 53:
            raise GardInvalidArgument(f"{what}: integer {v} is too large to keep exactly")
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            raise GardInvalidArgument(f"{what}: {v!r} is not a finite number")
        return v
    if isinstance(v, str):
        if len(v) > 200:
            raise GardInvalidArgument(f"{what}: text longer than 200 characters")
        return v
    if isinstance(v, (list, tuple)) and depth < 2:
        if len(v) > 10000:
            raise GardInvalidArgument(f"{what}: more than 10000 items")
        return [_json_value(x, what, depth + 1) for x in v]
    raise GardInvalidArgument(f"{what}: {type(v).__name__} values cannot be stored (numbers, true/false, "
                              "text and lists of them can)")


def params(value, what: str = "params") -> dict:
    """Exercise or trial parameters: names to numbers, booleans, short text
    or (nested once) lists of them; stored as JSON exactly as given."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise GardInvalidArgument(f"{what} must be a mapping of names to values, got {type(value).__name__}")
    out = {}
    for k, v in value.items():
        token(k, f"{what} name")
        out[k] = _json_value(v, f"{what}[{k!r}]")
    json.dumps(out)  # cannot fail after the checks; keeps the promise explicit
    return out


@functools.lru_cache(maxsize=8)
def shape(name: str):
    """A built-in trajectory of pygard.sim.experiments (cached: building one takes up to 0.5 s)."""
    from ..sim import experiments

    try:
        return experiments.shape(name)
    except ValueError:
        raise GardInvalidArgument(f"unknown shape {name!r} in a map reference "
                                  "(built-in: circle, lemniscate, hand_closed, hand_line)") from None


def map_ref(value) -> Optional[str]:
    """Check a map reference (module docstring); the canonical text."""
    if value is None:
        return None
    if not isinstance(value, str) or ":" not in value:
        raise GardInvalidArgument(f"map reference {value!r} must be shape:NAME, map:M-..., game:NAME, app:NAME "
                                  "or none")
    kind, _, rest = value.partition(":")
    if kind == "shape":
        shape(token(rest, "shape name"))
        return value
    if kind == "map":
        return "map:" + ids.normalize(rest, "M")
    if kind in ("game", "app"):
        return f"{kind}:" + token(rest, f"{kind} map name")
    raise GardInvalidArgument(f"map reference {value!r}: the kind must be shape, map, game or app")


def mode(value) -> str:
    return choice(value, TRAINING_MODES, "mode")


@dataclass(frozen=True)
class Patient:
    id: str
    created_at: dt.datetime
    affected_side: str
    affected_limb: str


@dataclass(frozen=True)
class MapRecord:
    """A patient's map: a recorded range of motion (the closed path traced, as
    the paper makes a ROM map, §6.3) or a prescribed path (a band around a
    polyline). Either is rebuilt exactly from these numbers."""

    id: str
    patient_id: str
    created_at: dt.datetime
    kind: str
    label: str
    points_mm: tuple
    res_mm: float
    extent_mm: tuple
    band_mm: Optional[float]
    closed: bool
    source_trial_id: Optional[str] = None

    def build(self):
        """The MotionRestrictionMap."""
        import numpy as np

        from .. import maps

        pts = np.asarray(self.points_mm, dtype=np.float64)
        if self.kind == "rom":
            return maps.from_rom(pts, self.extent_mm, self.res_mm)
        return maps.from_polyline(pts, self.band_mm, self.extent_mm, self.res_mm, closed=self.closed)


@dataclass(frozen=True)
class Exercise:
    """One entry of a plan: an activity (a game, or the mode itself) in a
    mode, on a map, with parameters, for a duration or a number of repetitions."""

    mode: str
    activity: Optional[str] = None     # default: the mode
    map_ref: Optional[str] = None
    params: dict = field(default_factory=dict)
    duration_s: Optional[float] = None
    repetitions: Optional[int] = None

    def checked(self) -> "Exercise":
        m = mode(self.mode)
        act = token(self.activity if self.activity is not None else m, "activity")
        dur = number(self.duration_s, "exercise duration_s", 0.1, 24 * 3600.0)
        reps = self.repetitions
        if reps is not None and (isinstance(reps, bool) or not isinstance(reps, int) or not 1 <= reps <= 100000):
            raise GardInvalidArgument(f"exercise repetitions must be a whole number 1..100000, got {reps!r}")
        if (dur is None) == (reps is None):
            raise GardInvalidArgument("an exercise needs exactly one of duration_s and repetitions")
        return Exercise(m, act, map_ref(self.map_ref), params(self.params, "exercise params"), dur, reps)


@dataclass(frozen=True)
class Prescription:
    id: str
    patient_id: str
    created_at: dt.datetime
    title: str
    active: bool
    exercises: tuple


@dataclass(frozen=True)
class Session:
    id: str
    patient_id: str
    prescription_id: Optional[str]
    started_at: dt.datetime
    ended_at: Optional[dt.datetime]
    device: str
    end_reason: Optional[str]


@dataclass(frozen=True)
class Event:
    """Something that happened during a trial: its kind (a token), its time
    on the telemetry's clock (or None) and its fields."""

    seq: int
    t_s: Optional[float]
    kind: str
    data: dict


@dataclass(frozen=True)
class Trial:
    id: str
    session_id: str
    exercise: Optional[int]
    started_at: dt.datetime
    ended_at: Optional[dt.datetime]
    activity: str
    mode: str
    map_ref: Optional[str]
    params: dict
    target_mm: Optional[tuple]
    score: Optional[float]
    success: Optional[bool]
    assistance_level: Optional[float]
    end_reason: Optional[str]
    rate_hz: float
    telemetry_sha256: Optional[str]
    telemetry_rows: Optional[int]
    telemetry_bytes: Optional[int]
    metrics_params: Optional[dict]

    @property
    def duration_s(self) -> Optional[float]:
        return None if self.ended_at is None else (self.ended_at - self.started_at).total_seconds()
