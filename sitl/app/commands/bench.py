"""`dodeca-sitl bench`: timings, medians over repeats, with the machine named."""

from __future__ import annotations

import argparse
import json
import math

from sitl.app.bench import DEFAULT_REPEATS, DEFAULT_SECONDS
from sitl.errors import SitlError
from sitl.params import load_params

HELP = "time the simulator (medians and spreads over repeats); --json for one JSON object"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--seconds",
        type=float,
        default=DEFAULT_SECONDS,
        metavar="S",
        help=f"simulated seconds per full-loop run (default {DEFAULT_SECONDS:g}; the plant "
        "alone runs at most 10 s)",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=DEFAULT_REPEATS,
        metavar="N",
        help=f"repeats per figure (default {DEFAULT_REPEATS})",
    )
    p.add_argument(
        "--plant-only", action="store_true", help="time the plant alone (no runner, sockets or log)"
    )
    p.add_argument(
        "--no-compile",
        action="store_true",
        help="skip timing the kernel's first-run compilation and cache load (fresh interpreters)",
    )


def run(args: argparse.Namespace) -> int:
    from sitl.app.bench import run_bench

    if (
        not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600)
        or not 1 <= args.repeats <= 1000
    ):
        raise SitlError(
            f"--seconds {args.seconds} / --repeats {args.repeats}: "
            "expected 0 < S <= 3600 and 1 <= N <= 1000"
        )
    params = load_params(args.params)
    result = run_bench(
        params,
        args.seconds,
        args.repeats,
        loop=not args.plant_only,
        compile_times=not args.no_compile,
    )
    if args.json:
        print(json.dumps(result))
        return 0
    v = result["versions"]
    print(
        f"CPU {result['cpu']} ({result['cpus']} cores, load {result['load_avg_1m']}), "
        f"Python {result['python']}, " + ", ".join(f"{k} {val}" for k, val in v.items() if val)
    )
    print(
        f"kernel {result['kernel']}; medians of {result['repeats']} runs "
        f"of {result['seconds']:g} simulated s"
    )
    spreads = result.get("spread", {})
    for key, value in result.items():
        if key in ("seconds", "repeats", "cpus", "load_avg_1m", "load_avg_1m_end"):
            continue
        if isinstance(value, float):
            half = spreads.get(key)
            print(f"  {key:28s} {value:12.3f}" + (f"  +- {half:.3f}" if half is not None else ""))
        elif value is None:
            print(f"  {key:28s} {'n/a':>12s}  ({result['notes'].get(key, '')})")
    return 0
