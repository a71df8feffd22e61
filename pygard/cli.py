"""The ``gard`` command line (also ``python -m pygard``)."""
from __future__ import annotations

import argparse
import sys


def _cmd_bench(a) -> int:
    from . import bench

    return bench.main(a.json, a.quick)


def _cmd_demo(a) -> int:
    from . import demo

    return demo.main(quick=a.quick)


def _cmd_sim(a) -> int:
    import json

    from . import scenario

    res = scenario.run(scenario.load(a.scenario), a.out, progress=lambda s: print(s, flush=True), via=a.via)
    print(json.dumps({k: v for k, v in res.items() if not k.startswith("_")}, indent=1, default=float))
    return 0


def _cmd_report(a) -> int:
    from . import report

    return report.main(a.out, quick=a.quick, via=a.via)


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
    sm.add_argument("scenario", help="scenario file (.toml or .json), see pygard/scenario.py")
    sm.add_argument("-o", "--out", default=None, help="folder for metrics.json and telemetry.npz")
    sm.add_argument("--via", choices=["hil", "device"], default="hil",
                    help="hil: drive the firmware directly (default); device: over CANopen")
    sm.set_defaults(func=_cmd_sim)
    rp = sub.add_parser("report", help="the paper's experiments HIL, with a Markdown/PNG report")
    rp.add_argument("-o", "--out", default="out/report", help="report folder")
    rp.add_argument("--quick", action="store_true", help="shorter runs")
    rp.add_argument("--via", choices=["device", "hil"], default="device",
                    help="device: over CANopen with pygard.device (default); hil: drive the firmware directly")
    rp.set_defaults(func=_cmd_report)
    from . import mapcli

    mapcli.add_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Exception as e:  # one clear line for users, not a traceback
        from .errors import GardError

        if isinstance(e, (GardError, OSError, ValueError)):
            print(f"gard: error: {e}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
