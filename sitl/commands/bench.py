"""`dodeca-sitl bench`: timings, medians over repeats, with the machine named."""

from __future__ import annotations

import argparse
import json

from ..errors import SitlError
from ..params import load_params

HELP = "time the simulator (medians over repeats); --json for one JSON object"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=float, default=2.0, metavar="S", help="simulated seconds per figure (default 2)")
    p.add_argument("--repeats", type=int, default=5, metavar="N", help="repeats per figure (default 5)")


def run(args: argparse.Namespace) -> int:
    from ..bench import run_bench

    if not args.seconds > 0 or args.repeats < 1:
        raise SitlError(f"--seconds {args.seconds} / --repeats {args.repeats}: expected positive values")
    params = load_params(args.params)
    result = run_bench(params, args.seconds, args.repeats)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"CPU {result['cpu']}, Python {result['python']}, numpy {result['numpy']}, scipy {result['scipy']}")
    print(f"medians of {result['repeats']} runs of {result['seconds']:g} simulated s")
    for key, value in result.items():
        if isinstance(value, float) and key != "seconds":
            print(f"  {key:28s} {value:12.3f}")
    return 0
