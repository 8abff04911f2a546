"""`dodeca-sitl failures`: the motor-failure cases (issue 3, item 9) and their table."""

from __future__ import annotations

import argparse
import json
import sys

from sitl.params import load_params

HELP = (
    "motor failures from hover at 10 m, MTOW, GUIDED: each single rotor and whole arm "
    "(--pairs: the 66 rotor pairs); hold 20 s, land; prints the table. --triples: the 220 "
    "three-rotor sets with their static margin and outcome (holds, lands, crashes)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--pairs", action="store_true", help="the 66 pairs of rotors instead of singles and arms"
    )
    which.add_argument(
        "--triples",
        action="store_true",
        help="the 220 sets of three rotors: static margin (linear program) and outcome",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print JSON (--triples: a list of one object per set)",
    )
    p.add_argument(
        "--rotors",
        metavar="A,B,C",
        action="append",
        help="with --triples: fly only this set (paper numbers; repeatable)",
    )


def _parse_set(text: str) -> tuple[int, ...]:
    from sitl.errors import InputError

    try:
        rotors = tuple(sorted(int(x) for x in text.split(",")))
    except ValueError:
        raise InputError(f"--rotors {text!r}: expected three rotor numbers like 1,2,7") from None
    if len(rotors) != 3 or len(set(rotors)) != 3 or not all(1 <= r <= 12 for r in rotors):
        raise InputError(f"--rotors {text!r}: expected three different rotors in 1..12")
    return rotors


def run(args: argparse.Namespace) -> int:
    from sitl.app.failcases import LIMITS, pair_cases, run_case, single_cases

    if args.rotors and not args.triples:
        from sitl.errors import InputError

        raise InputError("--rotors: only with --triples")
    params = load_params(args.params)
    from sitl.app.status import load_kernels_first

    load_kernels_first(sys.stderr)
    if args.triples:
        return _run_triples(params, args)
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


def _run_triples(params: object, args: argparse.Namespace) -> int:
    import time

    from sitl.app.failcases import OUTCOME_LIMITS, run_triple, triple_cases

    sets = [_parse_set(t) for t in args.rotors] if args.rotors else triple_cases()
    results = []
    t0 = time.monotonic()
    for k, rotors in enumerate(sets, start=1):
        print(
            f"\rset {k}/{len(sets)}: rotors {rotors} ({time.monotonic() - t0:.0f} s)",
            end="",
            file=sys.stderr,
            flush=True,
        )
        results.append(run_triple(params, rotors))  # type: ignore[arg-type]
    print(
        f"\r{len(sets)} sets flown in {time.monotonic() - t0:.0f} s" + " " * 20,
        file=sys.stderr,
    )
    if args.json:
        print(json.dumps([r.to_dict() for r in results]))
        return 0

    def f(v: float | None, d: int = 2) -> str:
        return "-" if v is None or v != v or v in (float("inf"), float("-inf")) else f"{v:.{d}f}"

    print(
        "| rotors | static margin (yaw) | static margin (no yaw) | outcome | max tilt (deg) "
        "| altitude lost (m) | touchdown (m/s) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in results:
        print(
            f"| {'+'.join(str(x) for x in r.rotors)} | {f(r.static_margin_yaw, 3)} | "
            f"{f(r.static_margin_no_yaw, 3)} | {r.outcome} | {f(r.max_tilt_deg, 1)} | "
            f"{f(r.altitude_lost_m)} | {f(r.touchdown_m_s)} |"
        )
    counts = {o: sum(r.outcome == o for r in results) for o in ("holds", "lands", "crashes")}
    worst_tilt = max(results, key=lambda r: r.max_tilt_deg)
    landed = [r for r in results if r.touchdown_m_s is not None]
    lim = OUTCOME_LIMITS
    print(
        f"\n{counts['holds']} hold, {counts['lands']} land, {counts['crashes']} crash of "
        f"{len(results)} sets; worst tilt {worst_tilt.max_tilt_deg:.1f} deg "
        f"({'+'.join(map(str, worst_tilt.rotors))})"
        + (
            f", hardest touchdown {max(r.touchdown_m_s or 0.0 for r in landed):.2f} m/s"
            if landed
            else ""
        )
        + f" (holds: altitude within {lim['hold_altitude_m']:g} m and tilt under "
        f"{lim['max_tilt_deg']:g} deg; lands: tilt under {lim['max_tilt_deg']:g} deg, "
        f"touchdown under {lim['max_touchdown_m_s']:g} m/s)"
    )
    return 0
