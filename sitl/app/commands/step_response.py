"""`dodeca-sitl step-response`: the paper's step tests on the full nonlinear plant (issue 3)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from sitl.errors import SitlError
from sitl.params import load_params

HELP = (
    "step responses from hover at 10 m (motor on a test stand; roll, pitch, yaw, altitude "
    "closed loop), "
    "with PASS/FAIL against the paper's requirements"
)

AXES = ("motor", "roll", "pitch", "yaw", "altitude")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )
    p.add_argument(
        "--gains",
        choices=("default", "paper"),
        default="default",
        help="gain set: default (tuned for this plant) or paper (Table 1, the paper's motor PID)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--plot", metavar="DIR", help="write PNG figures (like the paper's Figs. 9 and 10) into DIR"
    )


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None


def run_steps(params: Any, gains: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the JSON object, the raw step records for plotting)."""
    from sitl.vehicle.teststand import axis_step, motor_axis, with_gain_set

    p_motor = with_gain_set(params, gains, esc=True)
    p_axes = with_gain_set(params, gains)
    axes: dict[str, Any] = {}
    raw: dict[str, Any] = {}
    m, ok = motor_axis(p_motor, gains)
    raw["motor"] = m
    axes["motor"] = {**{k: _num(v) for k, v in m.figures.to_dict().items()}, "pass": ok}
    for axis in AXES[1:]:
        r = axis_step(p_axes, axis)
        raw[axis] = r
        axes[axis] = {**{k: _num(v) for k, v in r.figures.to_dict().items()}, "pass": r.passed}
    return {"gains": gains, "axes": axes}, raw


def _plot(raw: dict[str, Any], gains: str, out: Path) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise SitlError("--plot needs matplotlib (pip install matplotlib)") from exc
    out.mkdir(parents=True, exist_ok=True)
    files = []
    m = raw["motor"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(m.t_s, m.speed_rad_s, label="rotor speed")
    ax.axhline(m.target_rad_s, color="k", ls="--", lw=0.8, label="command")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (rad/s)")
    ax.set_title(f"Motor speed step, 10 % about hover ({gains} gains)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    f = out / f"step_motor_{gains}.png"
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    files.append(f)
    fig, axs = plt.subplots(2, 2, figsize=(10, 7))
    for ax, axis in zip(axs.flat, AXES[1:], strict=True):
        r = raw[axis]
        unit = "m" if axis == "altitude" else "deg"
        ax.plot(r.t_s, r.response, label=axis)
        ax.plot(r.t_s, r.setpoint, "--", lw=0.8, label="shaped setpoint")
        ax.axhline(r.target, color="k", lw=0.5)
        ax.set_title(
            f"{axis}: settling "
            + (
                f"{r.figures.settling_s:.2f} s, "
                if math.isfinite(r.figures.settling_s)
                else "never, "
            )
            + f"overshoot {r.figures.overshoot_pct:.2f} %"
        )
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{axis} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Closed-loop steps from hover at 10 m, MTOW ({gains} gains)")
    fig.tight_layout()
    f = out / f"step_attitude_{gains}.png"
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    files.append(f)
    return files


def run(args: argparse.Namespace) -> int:
    from sitl.app.status import load_kernels_first

    params = load_params(args.params)
    load_kernels_first(sys.stderr if args.json else None)
    result, raw = run_steps(params, args.gains)
    files = _plot(raw, args.gains, Path(args.plot)) if args.plot else []
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"step responses, {args.gains} gains, from hover at 10 m, "
        f"{params.vehicle.mass_kg:g} kg, "
        f"{'on truth' if params.autopilot.ahrs_ekf_type == 10 else 'on the estimate'}"
    )
    print(
        f"  {'axis':9s} {'rise s':>8s} {'settle s':>9s} {'overshoot %':>12s} {'sse %':>8s}  result"
    )

    def fmt(v: float | None, w: int, d: int) -> str:
        return f"{v:{w}.{d}f}" if v is not None else f"{'-':>{w}s}"

    for axis in AXES:
        a = result["axes"][axis]
        print(
            f"  {axis:9s} {fmt(a['rise_s'], 8, 3)} {fmt(a['settling_s'], 9, 3)} "
            f"{fmt(a['overshoot_pct'], 12, 3)} "
            f"{fmt(a['steady_state_error_pct'], 8, 3)}  {'PASS' if a['pass'] else 'FAIL'}"
        )
    for f in files:
        print(f"wrote {f}")
    return 0
