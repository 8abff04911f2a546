"""`dodeca-sitl plot LOG [-o DIR]`: PNG figures of a flight.

attitude.png (roll, pitch, yaw against the autopilot's targets), position_velocity.png (NED
position and velocity), altitude.png (altitude above home against the target), rotors.png (the 12
rotor speeds against their commands), battery.png (voltage, current, state of charge) and
timeline.png (flight modes and events). Written with matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from sitl.errors import SitlError

HELP = "write PNG figures of a log (attitude, position, altitude, rotors, battery, timeline)"

FIGURES = (
    "attitude.png",
    "position_velocity.png",
    "altitude.png",
    "rotors.png",
    "battery.png",
    "timeline.png",
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="an MCAP log written by `dodeca-sitl run`")
    p.add_argument(
        "-o",
        "--out",
        metavar="DIR",
        default=None,
        help="directory for the PNG files (default: the log's name without .mcap)",
    )


def _series(run_log: Any, topic: str) -> tuple[list[float], list[dict[str, Any]]]:
    t, recs = [], []
    for m, rec in run_log.decoded(topic):
        t.append(m.time_s)
        recs.append(rec)
    return t, recs


def plot_log(run_log: Any, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SitlError(
            f"-o {out_dir}: cannot create the directory ({exc.strerror or exc})"
        ) from None
    t, st = _series(run_log, "/vehicle/state")
    if not st:
        raise SitlError(f"{run_log.path}: no /vehicle/state records to plot")
    ta, ap = _series(run_log, "/autopilot")
    deg = 180.0 / math.pi
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = out_dir / name
        try:
            fig.savefig(path, dpi=90)
        except OSError as exc:
            raise SitlError(f"{path}: cannot be written ({exc.strerror or exc})") from None
        finally:
            plt.close(fig)
        written.append(path)

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 7))
    for k, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=False)):
        ax.plot(t, [r["euler_rad"][k] * deg for r in st], label=name)
        if ap and ap[0].get("attitude_target_rad"):
            ax.plot(
                ta,
                [
                    r["attitude_target_rad"][k] * deg if r.get("attitude_target_rad") else math.nan
                    for r in ap
                ],
                "--",
                label=f"{name} target",
            )
        ax.set_ylabel("deg")
        ax.legend(loc="upper right")
        ax.grid(True)
    axes[-1].set_xlabel("sim time (s)")
    fig.suptitle("Attitude against the autopilot's targets")
    save(fig, "attitude.png")

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    for k, name in enumerate("NED"):
        axes[0].plot(t, [r["pos_ned_m"][k] for r in st], label=f"{name} (m)")
        axes[1].plot(t, [r["vel_ned_m_s"][k] for r in st], label=f"v{name} (m/s)")
    for ax, label in zip(axes, ("position (m)", "velocity (m/s)"), strict=False):
        ax.set_ylabel(label)
        ax.legend(loc="upper right")
        ax.grid(True)
    axes[-1].set_xlabel("sim time (s)")
    fig.suptitle("Position and velocity, NED about home")
    save(fig, "position_velocity.png")

    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, [-r["pos_ned_m"][2] for r in st], label="altitude")
    if ap:
        ax.plot(
            ta,
            [-r["target_pos_ned_m"][2] if r.get("target_pos_ned_m") else math.nan for r in ap],
            "--",
            label="target",
        )
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("m above home")
    ax.legend(loc="upper right")
    ax.grid(True)
    fig.suptitle("Altitude")
    save(fig, "altitude.png")

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 7))
    for i in range(len(st[0]["motor_speed_rad_s"])):
        ax = axes[0] if i < 6 else axes[1]
        (line,) = ax.plot(t, [r["motor_speed_rad_s"][i] for r in st], label=f"rotor {i + 1}")
        if ap and ap[0].get("motor_cmd_rad_s"):
            ax.plot(ta, [r["motor_cmd_rad_s"][i] for r in ap], ":", color=line.get_color())
    for ax, label in zip(axes, ("upper rotors 1-6 (CW)", "lower rotors 7-12 (CCW)"), strict=False):
        ax.set_ylabel("rad/s")
        ax.set_title(f"{label}; dotted: command", fontsize=9)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
        ax.grid(True)
    axes[-1].set_xlabel("sim time (s)")
    fig.suptitle("Rotor speeds")
    save(fig, "rotors.png")

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 7))
    for ax, key, label in zip(
        axes,
        ("battery_v", "battery_a", "battery_soc"),
        ("voltage (V)", "current (A)", "state of charge"),
        strict=False,
    ):
        ax.plot(t, [r[key] for r in st])
        ax.set_ylabel(label)
        ax.grid(True)
    axes[-1].set_xlabel("sim time (s)")
    fig.suptitle("Battery")
    save(fig, "battery.png")

    fig, ax = plt.subplots(figsize=(9, 4))
    modes = [(m.time_s, rec["name"]) for m, rec in run_log.decoded("/mode")]
    end = t[-1]
    for k, (t0, name) in enumerate(modes):
        t1 = modes[k + 1][0] if k + 1 < len(modes) else end
        ax.axvspan(t0, max(t1, t0 + 1e-3), ymin=0.0, ymax=0.25, alpha=0.35, color=f"C{k % 10}")
        ax.text(t0, 0.06 + 0.12 * (k % 2), name, fontsize=8, va="center")  # staggered: short modes
    events = [(m.time_s, rec["kind"], rec["text"]) for m, rec in run_log.decoded("/events")]
    for k, (te, kind, text) in enumerate(events):
        y = 0.35 + 0.6 * ((k % 8) / 8)
        ax.plot([te], [y], "v", color="k")
        ax.text(te, y + 0.02, f"{kind}: {text}"[:40], fontsize=7)
    ax.set_xlim(t[0], max(end, t[0] + 1e-3))
    ax.set_ylim(0, 1)
    ax.set_yticks([])
    ax.set_xlabel("sim time (s)")
    fig.suptitle("Flight modes (bottom band) and events")
    save(fig, "timeline.png")
    return written


def run(args: argparse.Namespace) -> int:
    from sitl.log.reader import read_log

    log = read_log(args.log)
    out = Path(args.out) if args.out else Path(args.log).with_suffix("")
    for p in plot_log(log, out):
        print(p)
    return 0
