"""Command-line values shared by subcommands: parsed with one clear error for a bad one."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from typing import Any

from sitl.errors import SitlError
from sitl.params import HomeParams

log = logging.getLogger(__name__)


def parse_home(text: str) -> HomeParams:
    try:
        lat, lon, alt, hdg = (float(x) for x in text.split(","))
    except ValueError:
        raise SitlError(f"--home {text!r}: expected LAT,LON,ALT_M,HEADING_DEG") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt, hdg)) or not (
        -90 <= lat <= 90 and -180 <= lon <= 180 and -1000 <= alt <= 10000 and -360 <= hdg <= 360
    ):
        raise SitlError(
            f"--home {text!r}: expected latitude -90..90, longitude -180..180, altitude -1000..10000 m, "
            "heading -360..360"
        )
    return HomeParams(lat_deg=lat, lon_deg=lon, alt_m=alt, heading_deg=hdg)


def parse_hostport(text: str, option: str, scheme: bool) -> tuple[str, int]:
    body = text
    if scheme:
        if not text.startswith("udp:"):
            raise SitlError(f"{option} {text!r}: expected udp:HOST:PORT")
        body = text[4:]
    host, sep, port_s = body.rpartition(":")
    try:
        port = int(port_s)
    except ValueError:
        port = -1
    lo = 0 if option == "--listen" else 1
    if not sep or not host or not lo <= port <= 65535:
        raise SitlError(
            f"{option} {text!r}: expected {'udp:' if scheme else ''}HOST:PORT with a port {lo}..65535"
        )
    return host, port


def parse_foxglove(text: str) -> tuple[str, int]:
    """`--foxglove` [HOST:]PORT (HOST 127.0.0.1 when absent)."""
    return parse_hostport(text if ":" in text else f"127.0.0.1:{text}", "--foxglove", False)


def build_hooks(args: argparse.Namespace, airframe: str) -> list[Any]:
    """The run's recorder (--log / --log-dir / --log-rate; none with --no-log or without the
    recorder's dependencies, said once), then the live view with --foxglove
    (`sitl.app.live`, imported only then)."""
    hooks = _recorder_hooks(args, airframe)
    if getattr(args, "foxglove", None):
        if getattr(args, "autopilot", "ours") != "ours":
            log.warning("dodeca-sitl: --foxglove goes with --autopilot ours: no live view")
            return hooks
        from sitl.app.live import live_hooks

        host, port = parse_foxglove(args.foxglove)
        hooks += live_hooks(host, port, str(getattr(args, "speed", "1")))
    return hooks


def _recorder_hooks(args: argparse.Namespace, airframe: str) -> list[Any]:
    if args.no_log:
        return []
    try:
        from sitl.log.recorder import McapRecorder, default_log_path
    except ImportError:
        log.warning("dodeca-sitl: the MCAP recorder is not available: no log")
        return []
    path = Path(args.log) if args.log else Path(default_log_path(args.log_dir, airframe))
    kwargs: dict[str, Any] = {} if args.log_rate is None else {"log_rate_hz": args.log_rate}
    if getattr(args, "log_imu", False):
        kwargs["log_imu"] = True
    return [McapRecorder(path, **kwargs)]
