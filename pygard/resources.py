"""The files pygard ships with it (package data), found through importlib.resources.

An installed wheel holds them under ``pygard/data/``: the device's EDS
(``gard.eds``, written by firmware/od/gen_od.py) and the paper's experiments as
scenario files (``scenarios/*.toml``). In the repository ``pygard/data/`` holds
links to ``firmware/gard.eds`` and ``scenarios/``, so each file exists once and
an editable install and a wheel find it the same way — never through a path
relative to the repository (docs/architecture.md, "Package layout").
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import GardInvalidArgument, GardIOError

_PACKAGE = "pygard.data"


def _file(*parts: str) -> Path:
    """A shipped file as a filesystem path (canopen and the scenario loader
    open paths): GardIOError when the installation lacks it."""
    res = resources.files(_PACKAGE).joinpath(*parts)
    path = Path(str(res))
    if not path.exists():
        raise GardIOError(f"pygard's package data has no {'/'.join(parts)} ({path}); "
                          "reinstall pygard (pip install .)")
    return path


def eds_path() -> Path:
    """The controller's EDS (CiA 306), the object dictionary canopen reads."""
    return _file("gard.eds")


def scenarios_dir() -> Path:
    """The folder of the bundled scenarios (the paper's experiments)."""
    return _file("scenarios")


def scenario_names() -> list[str]:
    """The bundled scenarios' names, sorted (``powered_circle``, ...)."""
    return sorted(p.stem for p in scenarios_dir().glob("*.toml"))


def scenario_path(name: str) -> Path:
    """A bundled scenario file by name (without ``.toml``); GardInvalidArgument
    names the known ones when there is none of that name."""
    names = scenario_names()
    if not isinstance(name, str) or name not in names:
        raise GardInvalidArgument(f"no bundled scenario {name!r}; bundled: {', '.join(names)}")
    return scenarios_dir() / f"{name}.toml"
