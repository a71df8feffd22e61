"""The game API: what a game is, in one small contract.

A game is a class with a name, the device modes it can run in and its
options, and two methods:

* ``setup() -> Setup``: the map (on the device's grid) the device restricts
  motion with, the mode and its parameters, where the handle starts, and
  what the page needs to draw once;
* ``step(sample) -> Step``: called with every telemetry set (100 Hz of device
  time), returns the state for the page to draw, the score, events, live
  map edits and the game target for the device.

The logic is pure Python on the telemetry: deterministic in the device's
time (``Sample.t_s``) and the game's seed, testable without a device or a
browser; the browser only draws ``Step.state``. Walls are the device's:
the firmware enforces the map at 1 kHz, the game changes it with live map
edits (the paper's dynamic Motion Restriction Map interaction) and draws
what the telemetry says.

Difficulty is a level 1..10 that each game turns into its own sizes, speeds
and assistance; the therapist sets it, and a :class:`Staircase` can adapt it
from the success rate (every change logged as an event).
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import ClassVar, Optional

import numpy as np

from ..core import MotionRestrictionMap, Rect
from ..errors import GardInvalidArgument
from .library import Grid, LibraryMap
from .modes import MODE_ASSISTANCE
from .telemetry import Sample

LEVELS = range(1, 11)
SUCCESS_RATE = 0.5   # a trial succeeded when at least this share of its attempts (outcomes) did


@dataclass(frozen=True)
class Edit:
    """A live map edit (device object 0x2320): paint (permit) or erase."""

    shape: str                 # "rect" (x0, y0, x1, y1) | "disc" (cx, cy, r) | "polyline"
    permitted: bool
    params: tuple = ()
    points: tuple = ()         # polyline: ((x, y), ...), at most 64 per edit (0x2321)
    width_mm: float = 0.0      # polyline band width

    def apply(self, m: MotionRestrictionMap) -> Rect:
        """The same edit on a local map (the app's mirror of the device's)."""
        if self.shape == "rect":
            return m.rect(*self.params, permitted=self.permitted)
        if self.shape == "disc":
            return m.disc(*self.params, permitted=self.permitted)
        if self.shape == "polyline":
            return m.polyline(np.asarray(self.points, dtype=np.float32), self.width_mm, permitted=self.permitted)
        raise GardInvalidArgument(f"edit shape {self.shape!r}: rect, disc or polyline")

    def send(self, dev) -> None:
        """The edit on the device (pygard.device.GardDevice), waiting until it is in the map."""
        if self.shape == "rect":
            dev.edit_rect(*self.params, permitted=self.permitted)
        elif self.shape == "disc":
            dev.edit_disc(*self.params, permitted=self.permitted)
        elif self.shape == "polyline":
            dev.edit_polyline(self.points, self.width_mm, permitted=self.permitted)
        else:
            raise GardInvalidArgument(f"edit shape {self.shape!r}: rect, disc or polyline")

    def to_json(self) -> dict:
        return {"shape": self.shape, "permitted": self.permitted, "params": list(self.params),
                "points": [list(p) for p in self.points], "width_mm": self.width_mm}


def polyline_edits(points, width_mm: float, permitted: bool = True, per_edit: int = 64) -> list[Edit]:
    """A long polyline as device edits of at most ``per_edit`` points, each
    starting where the last ended (so the band has no gap)."""
    pts = [tuple(map(float, p)) for p in points]
    out = []
    i = 0
    while i < len(pts) - 1 or (i == 0 and len(pts) == 1):
        chunk = pts[i:i + per_edit]
        out.append(Edit("polyline", permitted, (), tuple(chunk), float(width_mm)))
        i += per_edit - 1
    return out


@dataclass
class Setup:
    """What the device needs before the game starts, and the page's static view."""

    mode: str
    params: dict                    # device mode parameters (pygard.device.PARAMS names)
    map: LibraryMap
    start_mm: tuple
    view: dict = field(default_factory=dict)
    zone_mm: Optional[float] = None  # soft-zone width (0x2100:14) for aan_soft


@dataclass
class Step:
    """One step's result."""

    state: dict
    score: float
    events: list = field(default_factory=list)     # dicts with a "kind"; "outcome" ones feed adaptation
    edits: list = field(default_factory=list)      # Edit, applied in order, live
    target_mm: Optional[tuple] = None              # the device's game target (RPDO2), when it changes
    done: bool = False


@dataclass
class Context:
    """What a game may know of the patient and the device."""

    grid: Grid
    rom: LibraryMap                      # the patient's ROM (the clinician workspace until one is kept)
    path: Optional[LibraryMap] = None    # the therapist's trajectory (path tracing)
    current: Optional[LibraryMap] = None  # the map on the device now (a drawn maze level)


def outcome(success: bool, **info) -> dict:
    """An event that counts for the success rate."""
    return {"kind": "outcome", "success": bool(success), **info}


class Game(abc.ABC):
    """Base class of every game (see the module docstring)."""

    name: ClassVar[str]
    title: ClassVar[str]
    modes: ClassVar[tuple]                  # device modes the game runs in; the first is the default
    options: ClassVar[dict] = {}            # option -> (default, what it is), shown in the console

    def __init__(self, ctx: Context, level: int = 3, seed: int = 0, mode: Optional[str] = None, **options):
        if mode is None:
            mode = self.modes[0]
        if mode not in self.modes:
            raise GardInvalidArgument(f"{self.name} runs in {', '.join(self.modes)}, not {mode!r}")
        unknown = set(options) - set(self.options)
        if unknown:
            raise GardInvalidArgument(f"{self.name}: unknown option(s) {sorted(unknown)}; "
                                      f"options are {sorted(self.options)}")
        self.ctx = ctx
        self.mode = mode
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.opts = {k: v[0] for k, v in self.options.items()}
        for k, v in options.items():
            default = self.options[k][0]
            self.opts[k] = coerce_option(self.name, k, v, default)
        self.level = check_level(level)
        self.final: Optional[Step] = None   # once done, every step answers this

    def finish(self, step: Step) -> Step:
        """Return ``step``; once a step is done, the game stays as it ended."""
        if step.done:
            self.final = Step(step.state, step.score, [], [], None, True)
        return step

    def set_level(self, level: int) -> None:
        """Difficulty for what comes next (the next ball, target, maze)."""
        self.level = check_level(level)

    def assistance_level(self, level: float) -> Optional[float]:
        """How much the device helped at difficulty ``level`` (a trial's mean
        level): 0 none .. 1 all. The mode's own where the mode decides it
        (modes.MODE_ASSISTANCE: Transparent 0, Powered 1), else the level's
        place on the game's scale, 1 for level 1 and 0 for level 10: each
        game's difficulty takes its assistance away as the level rises (a
        softer spring, a narrower band, a faster lead). A relative measure
        of the game's own scale, not a force."""
        if self.mode in MODE_ASSISTANCE:
            return MODE_ASSISTANCE[self.mode]
        return min(1.0, max(0.0, lerp_level(level, 1.0, 0.0)))

    @staticmethod
    def trial_success(outcomes) -> Optional[bool]:
        """A trial's success from its attempts (the outcome events' success
        flags, in order): at least SUCCESS_RATE of them; None without any."""
        outcomes = list(outcomes)
        if not outcomes:
            return None
        return sum(bool(o) for o in outcomes) >= SUCCESS_RATE * len(outcomes)

    @abc.abstractmethod
    def setup(self) -> Setup:
        ...

    @abc.abstractmethod
    def step(self, s: Sample) -> Step:
        ...

    @classmethod
    def describe(cls) -> dict:
        return {"name": cls.name, "title": cls.title, "modes": list(cls.modes),
                "options": {k: {"default": v[0], "help": v[1]} for k, v in cls.options.items()}}


def check_level(level) -> int:
    try:
        lv = int(level)
    except (TypeError, ValueError):
        raise GardInvalidArgument(f"difficulty level {level!r}: a whole number 1..10") from None
    if lv not in LEVELS or lv != level:
        raise GardInvalidArgument(f"difficulty level {level!r}: a whole number 1..10")
    return lv


def coerce_option(game: str, key: str, value, default):
    """An option value of the default's type, refused with a clear message otherwise."""
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):
            v = int(value)
            if v != value:
                raise ValueError
            return v
        if isinstance(default, float):
            v = float(value)
            if not math.isfinite(v):
                raise ValueError
            return v
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
        return value
    except (TypeError, ValueError):
        raise GardInvalidArgument(f"{game}: option {key} = {value!r} must be like {default!r}") from None


def lerp_level(level: int, at1: float, at10: float) -> float:
    """A parameter that moves linearly from its level-1 to its level-10 value."""
    return at1 + (at10 - at1) * (level - 1) / 9.0


class Staircase:
    """Automatic difficulty from the success rate: after every ``window``
    outcomes, one level up if at least ``up`` of them succeeded, one down if
    at most ``down`` did. Each change is returned as an event to log."""

    def __init__(self, window: int = 6, up: float = 0.8, down: float = 0.5):
        if not (window >= 2 and 0 <= down < up <= 1):
            raise GardInvalidArgument(f"staircase: window {window} >= 2 and 0 <= down {down} < up {up} <= 1")
        self.window, self.up, self.down = int(window), float(up), float(down)
        self.outcomes: list = []

    def feed(self, success: bool, level: int) -> Optional[dict]:
        self.outcomes.append(bool(success))
        if len(self.outcomes) < self.window:
            return None
        rate = sum(self.outcomes) / len(self.outcomes)
        self.outcomes = []
        new = level + 1 if rate >= self.up else level - 1 if rate <= self.down else level
        new = min(max(new, LEVELS[0]), LEVELS[-1])
        if new == level:
            return None
        return {"kind": "adapt", "from": level, "to": new, "success_rate": rate, "window": self.window}
