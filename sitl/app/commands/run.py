"""`dodeca-sitl [run]`: the simulator, speaking MAVLink 2 over UDP (see docs/mavlink.md)."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import signal
import sys
import tomllib
from pathlib import Path
from typing import Any

from sitl.app.options import build_hooks, parse_home, parse_hostport
from sitl.errors import SitlError
from sitl.params import load_params

HELP = "run the simulator: MAVLink 2 over UDP, ArduCopter-compatible (the default command)"
log = logging.getLogger(__name__)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )
    p.add_argument(
        "--speed",
        default="1",
        metavar="1|N|max",
        help="sim time per wall time: 1 (real time, the default), a factor N, or max (flat out)",
    )
    p.add_argument(
        "--out",
        action="append",
        default=None,
        metavar="udp:HOST:PORT",
        help="send telemetry there (repeatable; default udp:127.0.0.1:14550 and udp:127.0.0.1:14540)",
    )
    p.add_argument(
        "--listen",
        default="127.0.0.1:14555",
        metavar="HOST:PORT",
        help="the UDP address clients may send to first (default 127.0.0.1:14555; port 0: any free port)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S simulated seconds (exit 0)",
    )
    p.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT_M,HEADING_DEG",
        help="home position (degrees, metres above sea level, degrees); default: the parameter file's",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="N", help="the run's random seed (default 0)"
    )
    p.add_argument(
        "--sysid",
        type=int,
        default=None,
        metavar="N",
        help="MAVLink system id (1..255; default: the instance + 1)",
    )
    p.add_argument(
        "-I",
        "--instance",
        type=int,
        default=0,
        metavar="N",
        help="instance 0..99: our listening ports (MAVLink in, ArduPilot's JSON) move by 10 N and "
        "the sysid is N + 1 unless --sysid is given, as ArduPilot's -I and --auto-sysid",
    )
    p.add_argument(
        "--autopilot",
        choices=("ours", "ardupilot"),
        default="ours",
        help="ours (the default: our autopilot, MAVLink on --listen) or ardupilot: our plant as the "
        "physics of ArduPilot's SITL (ArduCopter --model JSON), on udp:127.0.0.1:9002 + 10 N",
    )
    p.add_argument(
        "--ardupilot-params",
        action="append",
        default=None,
        metavar="FILE",
        help="with --autopilot ardupilot: the .parm files ArduCopter runs with, read for the MOT_* "
        "PWM curve (default params/ardupilot/dodeca_pav.parm)",
    )
    p.add_argument(
        "--fail",
        action="append",
        default=[],
        metavar="T:R[,R...]",
        help="with --autopilot ardupilot: at T simulated seconds stop rotors R (paper numbers 1..12)",
    )
    p.add_argument(
        "--wind",
        default=None,
        metavar="SPEED,FROM_DEG",
        help="with --autopilot ardupilot: mean wind (m/s, from the direction in degrees)",
    )
    p.add_argument(
        "--turbulence",
        type=float,
        default=0.0,
        metavar="W20",
        help="with --autopilot ardupilot: Dryden turbulence, the 20 ft wind in m/s (SIM_WIND_TURB)",
    )
    p.add_argument(
        "--save-params",
        metavar="FILE",
        help="TOML file of MAVLink parameters: loaded at start if it exists, written on exit with the changes",
    )
    p.add_argument(
        "--mav-type",
        choices=("dodecarotor", "hexarotor"),
        default="dodecarotor",
        help="HEARTBEAT type: dodecarotor (true) or hexarotor (QGroundControl's ArduCopter plugin)",
    )
    p.add_argument(
        "--peer-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="drop a peer (not an --out address) after S wall seconds of silence (default 10)",
    )
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing: FILE holds 64 hex characters or a passphrase (hashed with SHA-256 as "
        "MAVProxy's `signing setup` does); commanding messages must then be signed, ours are",
    )
    p.add_argument(
        "--foxglove",
        nargs="?",
        const="127.0.0.1:8765",
        default=None,
        metavar="[HOST:]PORT",
        help="serve the run live to Foxglove over its WebSocket protocol, in simulated time "
        "(default 127.0.0.1:8765; docs/live.md)",
    )
    p.add_argument("--log", metavar="PATH", help="write the MCAP log to PATH")
    p.add_argument(
        "--log-dir",
        default="logs",
        metavar="DIR",
        help="directory for automatically named logs (default logs)",
    )
    p.add_argument("--no-log", action="store_true", help="write no log")
    p.add_argument(
        "--log-rate", type=float, default=None, metavar="HZ", help="vehicle state rate in the log"
    )
    p.add_argument(
        "--log-imu",
        action="store_true",
        help="every IMU sample (the physics rate) in /sensors/imu: a larger log, a slower loop",
    )


def parse_speed(text: str) -> float | None:
    if text.strip().lower() == "max":
        return None
    try:
        speed = float(text)
    except ValueError:
        speed = math.nan
    if not (math.isfinite(speed) and 0.01 <= speed <= 10000):
        raise SitlError(f"--speed {text!r}: expected 1, a factor between 0.01 and 10000, or max")
    return speed


def load_saved_params(path: Path) -> dict[str, float]:
    try:
        table = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SitlError(f"--save-params {path}: {exc}") from None
    values = table.get("parameters", {})
    if not isinstance(values, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in values.values()
    ):
        raise SitlError(f"--save-params {path}: expected a [parameters] table of NAME = number")
    return {str(k): float(v) for k, v in values.items()}


def write_saved_params(path: Path, values: dict[str, float]) -> None:
    lines = [
        "# MAVLink parameters set over MAVLink (dodeca-sitl run --save-params)",
        "[parameters]",
    ]
    lines += [f"{name} = {value!r}" for name, value in sorted(values.items())]
    path.write_text("\n".join(lines) + "\n")


def run(args: argparse.Namespace) -> int:
    if not 0 <= args.instance <= 99:
        raise SitlError(f"--instance {args.instance}: expected 0..99")
    args.sysid_given = args.sysid is not None
    if args.sysid is None:
        args.sysid = args.instance + 1
    if args.autopilot == "ardupilot":
        from sitl.app.ardupilot.cli import run_ardupilot

        return run_ardupilot(args)
    if args.fail or args.wind or args.turbulence:
        raise SitlError(
            "--fail, --wind and --turbulence go with --autopilot ardupilot (with ours: "
            "the SIM_* parameters over MAVLink)"
        )
    speed = parse_speed(args.speed)
    outs = [parse_hostport(o, "--out", True) for o in args.out] if args.out else None
    listen = parse_hostport(args.listen, "--listen", False)
    if args.instance and listen[1]:
        listen = (listen[0], listen[1] + 10 * args.instance)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise SitlError(f"--duration {args.duration!r}: expected a positive number of seconds")
    if not (math.isfinite(args.peer_timeout) and args.peer_timeout > 0):
        raise SitlError(
            f"--peer-timeout {args.peer_timeout!r}: expected a positive number of seconds"
        )
    if not 1 <= args.sysid <= 255:
        raise SitlError(f"--sysid {args.sysid}: expected 1..255")
    if args.log_rate is not None and not (math.isfinite(args.log_rate) and args.log_rate > 0):
        raise SitlError(f"--log-rate {args.log_rate!r}: expected a positive rate")
    params = load_params(args.params)
    if args.home:
        params = dataclasses.replace(params, home=parse_home(args.home))
    from mavlink_bridge.signing import signing_from_file

    signing = signing_from_file(args.signing_key)
    if signing is None and not (listen[0].startswith("127.") or listen[0] in ("localhost", "::1")):
        log.warning(
            "dodeca-sitl: WARNING: listening on %s without --signing-key: anyone who can reach it can fly "
            "the vehicle",
            listen[0],
        )
    saved_path = Path(args.save_params) if args.save_params else None
    saved = load_saved_params(saved_path) if saved_path is not None and saved_path.exists() else {}
    from sitl.app.status import StatusLine, load_kernels_first

    # The kernels first (on a cold cache the two compile at once, and the fused loop in the
    # background), then the modules that import them (the runner, the vehicle, the bridge): an
    # import before would compile the autopilot's here, alone, and the plant's after it.
    load_kernels_first()  # on a cold cache: "compiling the kernels", then how long
    from sitl.app.runner import DEFAULT_OUTS, Runner, freeze_startup_objects

    if outs is None:
        outs = list(DEFAULT_OUTS)
    hooks = build_hooks(args, params.vehicle.name)
    log_path = next((str(h.path) for h in hooks if hasattr(h, "path")), "")
    if log_path:
        print(f"dodeca-sitl: logging to {log_path}", flush=True)
    status = StatusLine(sys.stdout, log_path) if sys.stdout.isatty() else None
    try:
        runner = Runner(
            params,
            listen=listen,
            outs=outs,
            sysid=args.sysid,
            mav_type=args.mav_type,
            seed=args.seed,
            speed=speed,
            hooks=[*hooks, status] if status is not None else hooks,
            argv=sys.argv,
            peer_timeout_s=args.peer_timeout,
            signing=signing,
        )
    except OSError as exc:
        where = f"{listen[0]}:{listen[1]}"  # after -I moved it
        raise SitlError(f"--listen {where}: {exc.strerror or exc}") from None
    bridge = runner.bridge
    if status is not None:
        status.peers = lambda: len(bridge.peers)
    for name, value in saved.items():
        bridge.params.set(name, value, None)
    bridge.params.changed.update(
        {k: bridge.params.value(k) for k in saved if k in bridge.params.info}
    )

    def _stop(signum: int, frame: Any) -> None:
        runner.stop()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    host, port = bridge.listen_addr
    sends = ", ".join(f"udp:{h}:{p}" for h, p in outs) or "nowhere (answers whoever sends)"
    print(
        f"dodeca-sitl: {params.vehicle.name} sysid {args.sysid} ({args.mav_type}), speed {args.speed}: "
        f"listening on udp:{host}:{port}, sending to {sends}",
        flush=True,
    )
    freeze_startup_objects()  # full collections in flight then scan only what the run allocates
    try:
        stats = runner.run(args.duration)
    finally:
        runner.close()
        for s, h in old.items():
            signal.signal(s, h)
        if saved_path is not None and bridge.params.changed:
            write_saved_params(saved_path, bridge.params.changed)
    print(
        f"dodeca-sitl: stopped after {stats.sim_s:.3f} simulated s ({stats.rtf:.1f}x real time), "
        f"{stats.messages_in} messages in, {stats.messages_out} out, {stats.errors_comm} refused or bad",
        flush=True,
    )
    if log_path:
        print(f"dodeca-sitl: log {log_path}", flush=True)
    return 0
