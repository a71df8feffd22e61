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
