"""The command line: `dodeca-sitl [run] ...`, `dodeca-sitl bench`, ...

Arguments are parsed here only. Errors that a user can fix (a bad parameter file, a bad option)
print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence

from .errors import ParamError, SitlError
from .params import default_params_path, load_params

log = logging.getLogger("dodeca-sitl")

SUBCOMMANDS = ("run", "demo", "bench")


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dodeca-sitl",
        description="Software-in-the-loop simulator of a passenger coaxial dodeca-copter.",
    )
    sub = parser.add_subparsers(dest="command")

    def add_params(p: argparse.ArgumentParser) -> None:
        p.add_argument("--params", metavar="FILE", help=f"airframe parameter file (default: {default_params_path().name})")

    run = sub.add_parser("run", help="run the simulator (the default command)")
    add_params(run)
    demo = sub.add_parser("demo", help="fly a short headless open-loop hop and print what happened")
    add_params(demo)
    bench = sub.add_parser("bench", help="time the simulator (medians over repeats)")
    add_params(bench)
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument("--seconds", type=float, default=2.0, metavar="S", help="simulated seconds per figure (default 2)")
    bench.add_argument("--repeats", type=int, default=5, metavar="N", help="repeats per figure (default 5)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    if not args_list or (args_list[0] not in SUBCOMMANDS and args_list[0] not in ("-h", "--help")):
        args_list.insert(0, "run")
    parser = _build_parser()
    args = parser.parse_args(args_list)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        if args.command in ("run", "demo"):
            return _demo(args)
        if args.command == "bench":
            return _bench(args)
    except ParamError as exc:
        print(f"dodeca-sitl: parameter error: {exc}", file=sys.stderr)
        return 2
    except SitlError as exc:
        print(f"dodeca-sitl: {exc}", file=sys.stderr)
        return 2
    parser.print_help()
    return 2


def _demo(args: argparse.Namespace) -> int:
    from .demo import hop

    params = load_params(args.params)
    print(f"dodeca-sitl: airframe {params.vehicle.name} ({params.source}), {params.vehicle.mass_kg:g} kg")
    print("open-loop hop: 4 s at 104 % of hover trim, 3 s at trim, then 96 % until touchdown")
    result = hop(params, report=print)
    print(
        f"flew {result.flight_time_s:.1f} s, peak altitude {result.max_altitude_m:.2f} m, "
        f"touchdown at {result.touchdown_speed_m_s:.2f} m/s"
        f"{' (HARD LANDING)' if result.hard_landing else ''}, used {result.battery_used_ah:.2f} Ah"
    )
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    if not args.seconds > 0 or args.repeats < 1:
        raise SitlError(f"--seconds {args.seconds} / --repeats {args.repeats}: expected positive values")
    params = load_params(args.params)
    result = run_bench(params, args.seconds, args.repeats)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"CPU {result['cpu']}, Python {result['python']}, numpy {result['numpy']}, scipy {result['scipy']}")
        print(f"medians of {result['repeats']} runs of {result['seconds']:g} simulated s")
        for key, value in result.items():
            if key.endswith(("_us_per_step", "_rtf", "_pct", "_ms", "_s", "_mb", "_per_min")) and key != "seconds":
                print(f"  {key:28s} {value:10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
