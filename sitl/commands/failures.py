"""`dodeca-sitl failures`: the motor-failure cases (issue 3, item 9) and their table."""

from __future__ import annotations

import argparse
import json
import sys

from ..params import load_params

HELP = (
    "motor failures from hover at 10 m, MTOW, GUIDED: each single rotor and whole arm "
    "(--pairs: the 66 rotor pairs); hold 20 s, land; prints the table"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )
    p.add_argument(
        "--pairs", action="store_true", help="the 66 pairs of rotors instead of singles and arms"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from ..autopilot.failcases import LIMITS, pair_cases, run_case, single_cases

    params = load_params(args.params)
    cases = pair_cases() if args.pairs else single_cases()
    results = []
    for k, rotors in enumerate(cases, start=1):
        if not args.json:
            print(f"\rcase {k}/{len(cases)}: rotors {rotors}", end="", file=sys.stderr, flush=True)
        results.append(run_case(params, rotors))
    if not args.json:
        print("\r" + " " * 40 + "\r", end="", file=sys.stderr)
    if args.json:
        print(
            json.dumps(
                {
                    "limits": LIMITS,
                    "cases": [r.to_dict() for r in results],
                    "passed": sum(r.passed for r in results),
                    "total": len(results),
                }
            )
        )
        return 0

    def f(v: float, d: int = 2) -> str:
        return f"{v:.{d}f}" if v == v and v not in (float("inf"), float("-inf")) else "-"

    print(
        "| rotors failed | max tilt (deg) | max altitude error (m) | max position error (m) "
        "| detected after (s) "
        "| touchdown (m/s) | result |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in results:
        print(
            f"| {'+'.join(str(x) for x in r.rotors)} | {f(r.max_attitude_deg)} | "
            f"{f(r.max_altitude_err_m)} | "
            f"{f(r.max_position_err_m)} | {f(r.detection_s, 3)} | {f(r.touchdown_m_s)} | "
            f"{'PASS' if r.passed else 'FAIL'} |"
        )
    print(
        f"\n{sum(r.passed for r in results)} of {len(results)} cases pass "
        "(limits: tilt <= 10 deg, altitude "
        "<= 2 m, position <= 5 m for 20 s, touchdown <= 1.5 m/s)"
    )
    return 0
