"""`dodeca-sitl joystick`: fly a running simulator with a USB joystick or gamepad (sitl.app.joystick)."""

from __future__ import annotations

import argparse
import sys

from sitl.app.options import parse_hostport
from sitl.errors import SitlError

HELP = (
    "fly a running simulator with a USB joystick or gamepad: MANUAL_CONTROL at 25 Hz as a ground "
    "station (sysid 255), buttons arm, disarm and change modes"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--device", type=int, default=0, metavar="N", help="SDL joystick index (default 0)"
    )
    p.add_argument(
        "--map",
        default="twist",
        metavar="NAME|FILE",
        help="stick map: twist (Logitech Extreme 3D Pro class, the default), gamepad (Xbox-style, "
        "mode 2) or a TOML map file (docs/joystick.md)",
    )
    p.add_argument(
        "--to",
        default=None,
        metavar="udp:HOST:PORT",
        help="the simulator's listening address (default udp:127.0.0.1:14555, + 10 N with -I N)",
    )
    p.add_argument(
        "-I", "--instance", type=int, default=0, metavar="N", help="the vehicle's instance"
    )
    p.add_argument(
        "--sysid", type=int, default=None, metavar="N", help="the vehicle's sysid (default N + 1)"
    )
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="stop after S s (wall)"
    )
    p.add_argument("--list", action="store_true", help="list the joysticks SDL sees, then exit")


def run(args: argparse.Namespace) -> int:
    from sitl.app import joystick as js

    if not 0 <= args.instance <= 99:
        raise SitlError(f"--instance {args.instance}: expected 0..99")
    sysid = args.instance + 1 if args.sysid is None else args.sysid
    if not 1 <= sysid <= 255:
        raise SitlError(f"--sysid {sysid}: expected 1..255")
    if args.duration is not None and not args.duration > 0:
        raise SitlError(f"--duration {args.duration!r}: expected a positive number of seconds")
    to = (
        parse_hostport(args.to, "--to", True)
        if args.to
        else ("127.0.0.1", 14555 + 10 * args.instance)
    )
    stick_map = js.load_map(args.map)
    sdl = js.init_sdl()
    n = sdl.SDL_NumJoysticks()
    if args.list:
        for i in range(n):
            name = sdl.SDL_JoystickNameForIndex(i)
            print(f"{i}: {name.decode() if name else '?'}")
        if not n:
            print("no joystick")
        return 0
    if not 0 <= args.device < max(n, 1):
        raise SitlError(f"--device {args.device}: SDL sees {n} joystick(s)")
    link = js.JoystickLink(args.device, stick_map, to, sysid, sdl)
    if not link.connected:
        print("joystick: none plugged in yet; waiting for one", file=sys.stderr)
    tty = sys.stdout.isatty()

    def show(line: str) -> None:
        if tty:
            sys.stdout.write("\r\x1b[2K" + line[:200])
            sys.stdout.flush()

    try:
        link.run(args.duration, show)
    except KeyboardInterrupt:
        pass
    finally:
        link.close()
        if tty:
            sys.stdout.write("\n")
        print(f"joystick: {link.sent} MANUAL_CONTROL sent to {to[0]}:{to[1]}")
    return 0
