"""pygard: the GARD control stack from Python.

The front door: the library's public classes are attributes of the package
(``pygard.Controller``, ``pygard.MotionRestrictionMap``, ``pygard.maps``,
``pygard.GardError``...), imported on first use so that ``import pygard``
(and the ``gard`` command line) stays cheap. The layers below it
(docs/architecture.md): the C binding (``pygard._gard``, ``pygard.core``),
maps and metrics, the device front-end (``pygard.device.frontend.Device``, its telemetry
``pygard.device.telemetry``), the CANopen client (``pygard.device``, its named objects
``pygard.device.od``), the package data (``pygard.resources``), simulation (``pygard.sim.hil``, ``pygard.sim.scenario``,
``pygard.sim.experiments``) and the CLI (``pygard.cli``).
"""
import importlib

#: name -> the module that defines it
_EXPORTS = {
    "MotionRestrictionMap": "core", "SpringForceMap": "core", "RingCache": "core", "Controller": "core",
    "ControlParams": "core", "Plant": "core", "Rect": "core", "Trace": "core",
    "GardError": "errors", "GardInvalidArgument": "errors", "GardOutOfRange": "errors",
    "GardOutOfMemory": "errors", "GardStateError": "errors", "GardTimeout": "errors", "GardIOError": "errors",
    "GardDevice": "device", "GardDeviceError": "device",
    "Device": "device.frontend", "Telemetry": "device.telemetry",
}
_MODULES = ("maps", "metrics", "device", "names", "errors", "resources")

__all__ = sorted(_EXPORTS) + list(_MODULES)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'pygard' has no attribute {name!r}")
    globals()[name] = value  # once: later look-ups do not come here
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
