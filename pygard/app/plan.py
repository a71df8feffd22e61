"""Prescriptions the console makes and runs: a plan of exercises, each a game
or a mode on a map, with its parameters, for a duration or a number of
repetitions (pygard.store.Exercise; docs/app.md, "Prescriptions").

What an exercise means when the app runs it:

* a **game** (``activity`` one of the games): ``mode`` one of the game's
  modes, ``map_ref`` ``game:NAME`` (the game places its own field, maze or
  targets inside the patient's ROM), ``params`` the difficulty ``level``
  (1..10), ``seed``, ``adapt`` (automatic difficulty) and the game's options;
* a **mode** (``activity`` = ``mode``): the mode alone on ``map_ref`` (a
  bundled shape ``shape:NAME``, one of the patient's maps ``map:M-...``, or
  none: the whole workspace), ``params`` the mode's device parameters
  (modes.MODE_PARAMS) and, on a shape, ``band_mm`` (the band's width);
* ``duration_s``: each trial of the exercise ends after that much running
  time (a pause does not count; a game may end sooner by itself);
  ``repetitions``: the exercise is that many trials, each ending by itself
  (a game's end) or by the therapist's Stop/Halt.

Every value is checked here, before the store checks its own: a plan the
app could not run is never kept.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from ..errors import GardInvalidArgument
from ..store import Exercise
from .game import check_level, coerce_option
from .games import GAMES
from .library import BUNDLED
from .modes import MODE_PARAMS

GAME_PARAMS = ("level", "seed", "adapt")       # besides the game's own options
DEFAULT_BAND_MM = 4.0                           # a shape's band when the plan gives none (the console's default)


@dataclass(frozen=True)
class Run:
    """What running one exercise does."""

    activity: str                  # the game, or the mode
    mode: str
    game: Optional[str]            # None: the mode alone
    map_ref: Optional[str]
    params: dict                   # game: level, seed, adapt, options; mode: device parameters
    options: dict                  # the game's options (game only)
    band_mm: float                 # the band of a shape (mode only)
    duration_s: Optional[float]
    repetitions: Optional[int]


def _number(v, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise GardInvalidArgument(f"{what} must be a finite number, got {v!r}")
    return float(v)


def check(ex) -> Exercise:
    """An exercise from the console (a dict of Exercise's fields) checked
    for what the app can run; the store's Exercise."""
    if not isinstance(ex, dict):
        raise GardInvalidArgument(f"an exercise is an object of activity, mode, map_ref, params, duration_s or "
                                  f"repetitions; got {type(ex).__name__}")
    unknown = set(ex) - {"activity", "mode", "map_ref", "params", "duration_s", "repetitions"}
    if unknown:
        raise GardInvalidArgument(f"unknown exercise field(s) {sorted(unknown)}")
    act = ex.get("activity") or ex.get("mode")
    mode = ex.get("mode")
    params = ex.get("params") or {}
    if not isinstance(params, dict):
        raise GardInvalidArgument("exercise params must be an object of names to values")
    if act in GAMES:
        g = GAMES[act]
        mode = mode or g.modes[0]
        if mode not in g.modes:
            raise GardInvalidArgument(f"{g.title} runs in {', '.join(g.modes)}, not {mode!r}")
        ref = ex.get("map_ref")
        if ref not in (None, f"game:{act}"):
            raise GardInvalidArgument(f"{g.title} places its own map inside the patient's ROM: map_ref is "
                                      f"game:{act}, not {ref!r}")
        allowed = set(GAME_PARAMS) | set(g.options)
        bad = set(params) - allowed
        if bad:
            raise GardInvalidArgument(f"{g.title} has no parameter {sorted(bad)}; it takes {sorted(allowed)}")
        if "level" in params:
            check_level(params["level"])
        if "seed" in params and (isinstance(params["seed"], bool) or not isinstance(params["seed"], int)):
            raise GardInvalidArgument(f"seed {params['seed']!r}: a whole number")
        if "adapt" in params and not isinstance(params["adapt"], bool):
            raise GardInvalidArgument(f"adapt {params['adapt']!r}: true or false")
        for k in set(params) & set(g.options):
            coerce_option(act, k, params[k], g.options[k][0])
        ref = f"game:{act}"
    elif act in MODE_PARAMS:
        if mode not in (None, act):
            raise GardInvalidArgument(f"a mode exercise's activity is its mode: {act!r}, not mode {mode!r}")
        mode = act
        ref = ex.get("map_ref")
        if ref is not None and not isinstance(ref, str):
            raise GardInvalidArgument(f"map_ref {ref!r}: shape:NAME, map:M-... or none")
        if ref is not None and ref.startswith("shape:") and ref[6:] not in BUNDLED:
            raise GardInvalidArgument(f"{ref}: the bundled shapes are {sorted(set(BUNDLED) - {'workspace'})}")
        if ref is not None and not ref.startswith(("shape:", "map:")):
            raise GardInvalidArgument(f"{ref}: a mode runs on a bundled shape (shape:NAME), one of the patient's "
                                      "maps (map:M-...) or the whole workspace (none); a map made only in the "
                                      "console is not kept, so a plan cannot name it")
        allowed = set(MODE_PARAMS[mode]) | ({"band_mm"} if ref and ref.startswith("shape:") else set())
        bad = set(params) - allowed
        if bad:
            raise GardInvalidArgument(f"{mode} does not use {sorted(bad)}; it uses {sorted(allowed)}")
        for k, v in params.items():
            _number(v, k)
        if "band_mm" in params and not 0.25 <= params["band_mm"] <= 100:
            raise GardInvalidArgument(f"band_mm {params['band_mm']}: 0.25..100 mm")
    else:
        raise GardInvalidArgument(f"activity {act!r}: a game ({', '.join(GAMES)}) or a mode "
                                  f"({', '.join(MODE_PARAMS)})")
    return Exercise(mode, act, ref, dict(params), ex.get("duration_s"), ex.get("repetitions")).checked()


def run_of(e: Exercise) -> Run:
    """What the app does for a stored exercise (checked again: a plan made
    elsewhere, by the store's API, may hold what the app cannot run)."""
    e = check({"activity": e.activity, "mode": e.mode, "map_ref": e.map_ref, "params": dict(e.params),
               "duration_s": e.duration_s, "repetitions": e.repetitions})
    p = dict(e.params)
    if e.activity in GAMES:
        opts = {k: v for k, v in p.items() if k not in GAME_PARAMS}
        return Run(e.activity, e.mode, e.activity, e.map_ref, p, opts, DEFAULT_BAND_MM, e.duration_s,
                   e.repetitions)
    band = float(p.pop("band_mm", DEFAULT_BAND_MM))
    return Run(e.activity, e.mode, None, e.map_ref, p, {}, band, e.duration_s, e.repetitions)


def describe(e: Exercise) -> str:
    """One line for the console: what, how, how long."""
    what = GAMES[e.activity].title if e.activity in GAMES else e.mode.replace("_", " ")
    how = e.mode.replace("_", " ") if e.activity in GAMES else (e.map_ref or "the whole workspace")
    p = ", ".join(f"{k} {v}" for k, v in sorted(e.params.items()))
    amount = f"{e.duration_s:g} s" if e.duration_s is not None else f"{e.repetitions} ×"
    return f"{what} ({how}{'; ' + p if p else ''}), {amount}"
