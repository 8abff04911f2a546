"""`dodeca-sitl demo`: a short headless open-loop hop on trim speeds."""

from __future__ import annotations

import argparse

from sitl.params import load_params

HELP = "fly a short headless open-loop hop and print what happened"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )


def run(args: argparse.Namespace) -> int:
    from sitl.app.demo import hop
    from sitl.app.status import load_kernels_first

    params = load_params(args.params)
    load_kernels_first()
    print(
        f"dodeca-sitl: airframe {params.vehicle.name} ({params.source}), {params.vehicle.mass_kg:g} kg"
    )
    print("open-loop hop: 4 s at 104 % of hover trim, 3 s at trim, then 96 % until touchdown")
    result = hop(params, report=print)
    print(
        f"flew {result.flight_time_s:.1f} s, peak altitude {result.max_altitude_m:.2f} m, "
        f"touchdown at {result.touchdown_speed_m_s:.2f} m/s"
        f"{' (HARD LANDING)' if result.hard_landing else ''}, used {result.battery_used_ah:.2f} Ah"
    )
    return 0
