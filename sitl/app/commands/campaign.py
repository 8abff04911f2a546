"""`dodeca-sitl campaign run SPEC.toml --out DIR`: a Monte Carlo campaign on Dask (sitl.app.campaign)."""

from __future__ import annotations

import argparse
import sys

from sitl.errors import SitlError

HELP = (
    "campaigns of many headless flights on dask.distributed: run SPEC.toml --out DIR, "
    "report DIR, case SPEC.toml ID"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    r = sub.add_parser("run", help="fly the spec's cases not yet in DIR; merge DIR/results.parquet")
    r.add_argument("spec", metavar="SPEC.toml")
    r.add_argument("--out", required=True, metavar="DIR", help="results, part files, logs")
    where = r.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="a LocalCluster of N processes (default: the cores)",
    )
    where.add_argument(
        "--scheduler", default=None, metavar="tcp://HOST:PORT", help="an existing Dask scheduler"
    )
    r.add_argument(
        "--params", default=None, metavar="FILE", help="airframe file (default: the shipped one)"
    )
    r.add_argument("--no-dashboard", action="store_true", help="no Dask dashboard")
    r.add_argument(
        "--no-logs", action="store_true", help="no MCAP log of the cases that did not hold"
    )
    rep = sub.add_parser("report", help="figures and an HTML page from DIR/results.parquet")
    rep.add_argument("out", metavar="DIR")
    one = sub.add_parser("case", help="fly one case of a spec alone, here; print its row (JSON)")
    one.add_argument("spec", metavar="SPEC.toml")
    one.add_argument("case_id", metavar="ID")
    one.add_argument("--params", default=None, metavar="FILE", help="airframe file")


def run(args: argparse.Namespace) -> int:
    if args.campaign_command == "report":
        from sitl.app.campaign.report import write_report

        print(f"campaign report: {write_report(args.out)}")
        return 0
    if args.campaign_command == "case":
        return _case(args)
    from sitl.app.campaign.runner import progress_bar, run_campaign

    if args.workers is not None and not 1 <= args.workers <= 256:
        raise SitlError(f"--workers {args.workers}: expected 1..256")
    if args.scheduler is not None and not args.scheduler.startswith(
        ("tcp://", "tls://", "inproc://")
    ):
        raise SitlError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT")
    try:
        res = run_campaign(
            args.spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            params_path=args.params,
            dashboard=not args.no_dashboard,
            logs=not args.no_logs,
            progress=progress_bar(sys.stderr),
        )
    except KeyboardInterrupt:
        print(
            f"campaign: interrupted; run it again with --out {args.out} to resume", file=sys.stderr
        )
        return 130
    print(
        f"campaign {res.spec.name}: {len(res.spec.cases)} cases ({res.flown} flown now, "
        f"{res.skipped} already done) in {res.wall_s:.1f} s: {res.results}"
    )
    return 0


def _case(args: argparse.Namespace) -> int:
    import json
    import sys

    from sitl.app.status import load_kernels_first

    load_kernels_first(sys.stderr)  # before the case's modules import them
    from sitl.app.campaign.cases import fly_case
    from sitl.app.campaign.spec import load_spec
    from sitl.params import load_params

    spec = load_spec(args.spec)
    found = [c for c in spec.cases if c.case_id == args.case_id]
    if not found:
        raise SitlError(
            f"{args.spec}: no case {args.case_id!r} (ids 00000..{len(spec.cases) - 1:05d})"
        )
    row = fly_case(load_params(args.params), spec.scenario, found[0])
    print(json.dumps(row, allow_nan=True))
    return 0
