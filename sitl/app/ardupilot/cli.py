"""`dodeca-sitl run --autopilot ardupilot`: the JSON backend from the command line."""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
from pathlib import Path
from typing import Any

from sitl.app.ardupilot.backend import FailAt, JsonBackend
from sitl.app.ardupilot.motors import PwmCurve
from sitl.app.options import build_hooks, parse_home, parse_hostport
from sitl.app.runner import DEFAULT_OUTS
from sitl.errors import SitlError
from sitl.params import default_params_dir, load_params

#: the shipped ArduCopter parameters (params/ardupilot/, packaged as sitl/_params/ardupilot/)
DEFAULT_PARM = default_params_dir() / "ardupilot" / "dodeca_pav.parm"


def _wind(text: str | None) -> tuple[tuple[str, float], ...]:
    if text is None:
        return ()
    try:
        speed, frm = (float(x) for x in text.split(","))
    except ValueError:
        speed = frm = math.nan
    if not (math.isfinite(speed) and 0.0 <= speed <= 50.0 and math.isfinite(frm)):
        raise SitlError(f"--wind {text!r}: expected SPEED,FROM_DEG with a speed of 0..50 m/s")
    return (("SIM_WIND_SPD", speed), ("SIM_WIND_DIR", frm % 360.0))


def run_ardupilot(args: argparse.Namespace) -> int:
    params = load_params(args.params)
    if args.home:
        params = dataclasses.replace(params, home=parse_home(args.home))
    parm = [Path(f) for f in args.ardupilot_params] if args.ardupilot_params else [DEFAULT_PARM]
    curve = PwmCurve.from_parm(parm)
    fails = tuple(FailAt.parse(f) for f in args.fail)
    turb = args.turbulence
    if not (math.isfinite(turb) and 0.0 <= turb <= 50.0):
        raise SitlError(f"--turbulence {turb!r}: expected a 20 ft wind of 0..50 m/s")
    sim = _wind(args.wind) + ((("SIM_WIND_TURB", turb),) if turb else ())
    recorder = next(iter(build_hooks(args, params.vehicle.name)), None)
    backend = JsonBackend(
        params,
        instance=args.instance,
        seed=args.seed,
        curve=curve,
        failures=fails,
        sim_params=sim,
        recorder=recorder,
        argv=tuple(sys.argv),
    )

    from sitl.app.ardupilot.simport import SimPort

    def logged(tick: int, item: Any, result: Any) -> None:
        if backend.recorder is not None:
            backend.recorder.on_input(tick, item, result)

    outs = [parse_hostport(o, "--out", True) for o in args.out] if args.out else list(DEFAULT_OUTS)
    sysid = args.sysid if args.sysid_given else None
    try:
        port = SimPort(
            lambda: backend.vehicle, args.instance, sysid=sysid, outs=tuple(outs), on_input=logged
        )
    except OSError as exc:
        backend.close()
        raise SitlError(f"SIM_* port: {exc.strerror or exc}") from None

    def _stop(signum: int, frame: Any) -> None:
        backend.stop()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    h = params.home
    host, json_port = backend.addr
    print(
        f"dodeca-sitl: {params.vehicle.name} as ArduPilot's physics on udp:{host}:{json_port} "
        f"(lockstep). Start ArduCopter with --model JSON:127.0.0.1 -I {args.instance} "
        f"--home {h.lat_deg},{h.lon_deg},{h.alt_m},{h.heading_deg}; our SIM_* parameters on "
        f"udp:{port.addr[0]}:{port.addr[1]} (sysid {port.sysid})",
        flush=True,
    )
    if recorder is not None:
        print(f"dodeca-sitl: logging to {recorder.path}", flush=True)
    try:
        c = backend.serve(args.duration, poll=port.poll)
    finally:
        port.close()
        backend.close()
        for s, handler in old.items():
            signal.signal(s, handler)
    print(
        f"dodeca-sitl: stopped after {backend.time_s:.3f} simulated s: {c.frames} frames, "
        f"{c.replies} replies, {c.resent} resent, {c.lost} lost, {c.resets} restarts, "
        f"{c.bad} bad datagrams" + (f"; log {recorder.path}" if recorder is not None else ""),
        flush=True,
    )
    return 0
