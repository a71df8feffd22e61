"""The ``gard`` command line (also ``python -m pygard``)."""
from __future__ import annotations

import argparse
import sys


def _cmd_bench(a) -> int:
    from .. import bench

    return bench.main(a.json, a.quick)


def _cmd_demo(a) -> int:
    from ..sim import demo

    return demo.main(quick=a.quick)


def _cmd_sim(a) -> int:
    import json

    from .. import outputs
    from ..sim import scenario

    sc = scenario.load(a.scenario, allow_outside=a.allow_outside)
    if a.plant is not None:  # the rig setting, over the scenario's own
        scenario.set_plant(sc, a.plant)
    if a.out is not None:  # refused before the run, not after it
        outputs.prepare_dir(a.out, scenario.OUTPUTS, force=a.force, what="-o")
    # progress on stderr: stdout is the metrics JSON alone (for jq, or json.load)
    res = scenario.run(sc, a.out, progress=lambda s: print(s, file=sys.stderr, flush=True), via=a.via,
                       force=a.force)
    print(json.dumps({k: v for k, v in res.items() if not k.startswith("_")}, indent=1, default=float))
    return 0


def _cmd_report(a) -> int:
    from ..sim import report

    return report.main(a.out, quick=a.quick, via=a.via, force=a.force, plant=a.plant, budget=not a.no_budget,
                       jobs=a.jobs, docs=a.docs)


# `gard device record` collects the telemetry stream into memory (100 Hz x
# 10 values): an hour is 360 000 rows, a few tens of MB.
RECORD_MAX_S = 3600.0


def _record_args(a) -> tuple:
    if len(a.arg) != 2:
        raise ValueError("record needs SECONDS and an output .npz")
    text, out = a.arg
    try:
        seconds = float(text)
    except ValueError:
        raise ValueError(f"record SECONDS: {text!r} is not a number") from None
    if not (0 < seconds <= RECORD_MAX_S):  # (also NaN and inf)
        raise ValueError(f"record SECONDS must be a number of seconds in (0, {RECORD_MAX_S:g}], got {text}")
    return seconds, out


def _cmd_device(a) -> int:
    import json

    import can
    from canopen.nmt import NmtError
    from canopen.sdo.exceptions import SdoError

    from .. import outputs
    from ..core import MotionRestrictionMap
    from ..device import GardDevice
    from ..errors import GardIOError

    # The libraries' own log lines would be a second line on stderr: their
    # errors reach the user as the one-line message below.
    import logging

    for name in ("canopen", "can"):
        logging.getLogger(name).addHandler(logging.NullHandler())
        logging.getLogger(name).propagate = False
    # Everything the user typed is checked before the bus is opened.
    if a.interface not in can.interfaces.VALID_INTERFACES:
        raise ValueError(f"--interface {a.interface}: not a python-can interface; one of "
                         f"{', '.join(sorted(can.interfaces.VALID_INTERFACES))}")
    if not (isinstance(a.timeout, float) and 0 < a.timeout <= 3600):
        raise ValueError(f"--timeout must be in (0, 3600] s, got {a.timeout}")
    record = None
    if a.action == "record":
        record = _record_args(a)
        outputs.check_file(record[1], a.force, ".npz", "record OUT")
    mrm = None
    if a.action == "upload":
        if not a.arg:
            raise ValueError("upload needs a map file (.npz, from 'gard map make')")
        mrm = MotionRestrictionMap.load(a.arg[0])
    if a.action == "run" and not a.arg:
        raise ValueError("run needs a mode: powered transparent aan_hard aan_soft guided")
    try:
        with GardDevice.connect(a.interface, a.channel, bitrate=a.bitrate) as dev:
            if a.action == "status":
                print(json.dumps({"state": dev.state, "homed": dev.homed, "faults": dev.faults,
                                  "map": dev.map_info(), "position_mm": list(dev.position_mm),
                                  "platform": dev.platform(), "tick_timing": dev.tick_timing()}, indent=1))
            elif a.action == "home":
                dev.home()
                print(dev.wait_state("ready", "protective_stop", timeout_s=a.timeout))
            elif a.action == "upload":
                dt = dev.upload_map(mrm)
                print(json.dumps({"upload_s": dt, "map": dev.map_info()}))
            elif a.action == "run":
                dev.run(a.arg[0])
                print(dev.state)
            elif a.action in ("halt", "reset", "estop", "tare"):
                {"halt": dev.halt, "reset": dev.reset_fault, "estop": dev.estop, "tare": dev.tare}[a.action]()
                print(dev.state)
            elif a.action == "record":
                tel = dev.record(record[0])
                with outputs.open_file(record[1], a.force, ".npz", "record OUT") as f:
                    tel.save(f)
                print(json.dumps({"rows": len(tel), "file": record[1]}))
    except (can.CanError, SdoError, NmtError) as e:
        raise GardIOError(f"device on {a.interface} {a.channel}: {type(e).__name__}: {e}") from None
    return 0


def _cmd_map(a) -> int:
    from . import mapcli

    return mapcli.main(a)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gard", description="GARD rehabilitation robot control stack")
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bench", help="benchmark the control core (step time, spring map, edits, memory)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    b.set_defaults(func=_cmd_bench)
    d = sub.add_parser("demo", help="run every mode on the simulated device and print its errors")
    d.add_argument("--quick", action="store_true", help="shorter runs")
    d.set_defaults(func=_cmd_demo)
    sm = sub.add_parser("sim", help="run one scenario file hardware-in-the-loop; metrics JSON + telemetry NPZ")
    sm.add_argument("scenario", help="scenario file (.toml or .json), see pygard/sim/scenario.py")
    sm.add_argument("-o", "--out", default=None, help="folder for metrics.json and telemetry.npz")
    sm.add_argument("--via", choices=["hil", "device"], default="hil",
                    help="hil: drive the firmware directly (default); device: over CANopen")
    sm.add_argument("--force", action="store_true", help="overwrite metrics.json and telemetry.npz in -o")
    sm.add_argument("--allow-outside", action="store_true",
                    help="let the scenario read files (rom, image, map) outside its own folder tree")
    sm.add_argument("--plant", default=None, metavar="PLANT",
                    help="emulated plant: ideal, hardware, or a profile with +name/-name imperfections "
                         "(default: the scenario's, else ideal)")
    sm.set_defaults(func=_cmd_sim)
    rp = sub.add_parser("report", help="the paper's experiments HIL, with a Markdown/PNG report")
    rp.add_argument("-o", "--out", default="out/report", help="report folder")
    rp.add_argument("--quick", action="store_true", help="shorter runs")
    rp.add_argument("--via", choices=["hil", "device"], default="hil",
                    help="hil: drive the firmware directly, deterministic (default); device: over CANopen with "
                         "pygard.device (ideal plant only)")
    rp.add_argument("--force", action="store_true", help="overwrite an existing report in -o")
    rp.add_argument("--plant", default="both", metavar="PLANT",
                    help="both (default: ideal and hardware side by side, with the error budget), or one plant")
    rp.add_argument("--no-budget", action="store_true", help="skip the error budget (one run per imperfection)")
    rp.add_argument("--jobs", type=int, default=None,
                    help="parallel processes (default: the CPU count); results are the same for any number")
    rp.add_argument("--docs", default=None, metavar="FILE",
                    help="also write the findings (table, budget) into FILE between its 'gard report --docs' "
                         "marker lines (docs/experiments.md); needs the whole report with the budget")
    rp.set_defaults(func=_cmd_report)
    dv = sub.add_parser("device", help="talk to a GARD controller over CANopen (any python-can interface)")
    dv.add_argument("action", choices=["status", "home", "upload", "run", "halt", "reset", "estop", "tare",
                                       "record"])
    dv.add_argument("arg", nargs="*", help="upload: MAP.npz; run: MODE; record: SECONDS OUT.npz")
    dv.add_argument("--interface", default="socketcan", help="python-can interface (socketcan, pcan, virtual, ...)")
    dv.add_argument("--channel", default="can0")
    dv.add_argument("--bitrate", type=int, default=1_000_000)
    dv.add_argument("--timeout", type=float, default=60.0, help="seconds to wait (home)")
    dv.add_argument("--force", action="store_true", help="record: overwrite OUT.npz")
    dv.set_defaults(func=_cmd_device)
    from . import mapcli

    mapcli.add_parser(sub)
    from ..app import cli as appcli

    appcli.add_parser(sub)

    from ..store import cli as storecli

    storecli.add_parser(sub)
    return p


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"gard: warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    import warnings

    from ..errors import GardError
    from ..maps import GardMapWarning

    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():  # (restores the warning machinery on return)
        warnings.simplefilter("always", GardMapWarning)
        warnings.showwarning = _show_warning
        try:
            return args.func(args)
        except (GardError, OSError, ValueError) as e:  # a user's mistake: one line, exit 2
            msg = " ".join(str(e).split()) or type(e).__name__
            print(f"gard: error: {msg}", file=sys.stderr)
            return 2


if __name__ == "__main__":
    sys.exit(main())
