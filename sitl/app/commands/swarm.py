"""`dodeca-sitl swarm --count K`: K of our vehicles at once, one `dodeca-sitl run -I i` child each.

Vehicle i (instance 0..K-1) gets sysid i + 1, the listening port of `--listen` + 10 i (the same
shift as `run -I i`), the seed `--seed` + i, its own MCAP log named with its instance and sysid,
and a home i * `--spacing` metres east of the parameter file's (or `--home`'s) on the local
tangent plane of `sitl.geo`. Every vehicle sends to the same `--out` addresses (default
127.0.0.1:14550 and :14540), where a ground station tells them apart by sysid.

Why K processes and not one process stepping K runners: a vehicle's loop is single-threaded
Python around compiled kernels, so one process would run all K on one core (the GIL) and need a
scheduler of its own to pace K sockets; K children use both cores of the target machine, keep a
vehicle's crash to itself, and make each vehicle exactly a lone `dodeca-sitl run -I i` (the same
log, which `dodeca-sitl rerun` re-simulates unchanged). The cost is one interpreter per vehicle
(memory and start-up), which is why `--count` stops at 20.

Each child runs in its own process group, so a terminal's Ctrl-C reaches only the swarm, which
then ends each child by its PID (SIGTERM: the child closes its log; SIGKILL after a timeout). On
Linux a child also gets SIGTERM if the swarm itself is killed (PR_SET_PDEATHSIG), so no vehicle is
left running without it. The swarm ends when every vehicle has ended; one that fails ends all.
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from sitl.errors import SitlError
from sitl.geo import Home
from sitl.params import HomeParams, load_params

HELP = (
    "run K of our vehicles at once (instance i: sysid i + 1, port + 10 i, seed + i, home "
    "i * spacing m east), one `run -I i` process each"
)

MAX_COUNT = 20  # one interpreter per vehicle on a 2-core machine: more is not useful
DEFAULT_SPACING_M = 10.0  # the vehicle spans about 5 m over the rotor tips
PORT_STEP = 10  # as `run -I N` and ArduPilot's -I
START_TIMEOUT_S = 120.0  # K interpreters importing numpy, numba and scipy on a loaded machine
STOP_TIMEOUT_S = 15.0  # SIGTERM -> exit: the child closes its MCAP log first
_LISTENING = "listening on udp:"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--count", required=True, metavar="K", help=f"how many vehicles: 1..{MAX_COUNT}")
    p.add_argument(
        "--spacing",
        default=str(DEFAULT_SPACING_M),
        metavar="M",
        help=f"metres east between neighbours' homes (default {DEFAULT_SPACING_M:g})",
    )
    p.add_argument(
        "--speed", default="1", metavar="1|N|max", help="as `run --speed`, for every vehicle"
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="every vehicle stops after S simulated seconds (exit 0)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="N",
        help="vehicle i runs with seed N + i (default 0)",
    )
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )
    p.add_argument(
        "--home",
        default=None,
        metavar="LAT,LON,ALT_M,HEADING_DEG",
        help="vehicle 0's home; the others are east of it (default: the parameter file's)",
    )
    p.add_argument(
        "--listen",
        default="127.0.0.1:14555",
        metavar="HOST:PORT",
        help="vehicle 0's listening address; vehicle i listens on PORT + 10 i (port 0: any free one)",
    )
    p.add_argument(
        "--out",
        action="append",
        default=None,
        metavar="udp:HOST:PORT",
        help="where every vehicle sends telemetry (repeatable; default udp:127.0.0.1:14550 and "
        "udp:127.0.0.1:14540)",
    )
    p.add_argument(
        "--log-dir",
        default="logs",
        metavar="DIR",
        help="directory of the logs, one per vehicle: <time>_<airframe>_I<i>_sysid<i+1>.mcap",
    )
    p.add_argument("--no-log", action="store_true", help="write no logs")


@dataclass(frozen=True, slots=True)
class Member:
    """One vehicle of the swarm: what its `run` child is given."""

    instance: int
    sysid: int
    seed: int
    east_m: float  # of vehicle 0's home
    home: HomeParams
    log: Path | None


def parse_count(text: str) -> int:
    try:
        count = int(text)
    except ValueError:
        count = 0
    if not 1 <= count <= MAX_COUNT:
        raise SitlError(f"--count {text!r}: expected a whole number of vehicles 1..{MAX_COUNT}")
    return count


def parse_spacing(text: str) -> float:
    try:
        spacing_m = float(text)
    except ValueError:
        spacing_m = math.nan
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise SitlError(f"--spacing {text!r}: expected a positive finite number of metres")
    return spacing_m


def plan(
    count: int,
    spacing_m: float,
    home: HomeParams,
    seed: int,
    log_stem: Path | None,
) -> list[Member]:
    """The K members: instance i is i * spacing_m metres east of `home` (same altitude and
    heading), seed + i, and (with a log stem `DIR/<time>_<airframe>`) the log
    `<stem>_I<i>_sysid<i+1>.mcap`."""
    origin = Home(home.lat_deg, home.lon_deg, home.alt_m)
    members = []
    for i in range(count):
        east_m = i * spacing_m
        lat, lon, _ = origin.to_geodetic(0.0, east_m, 0.0)
        log = (
            None
            if log_stem is None
            else log_stem.with_name(f"{log_stem.name}_I{i}_sysid{i + 1}.mcap")
        )
        members.append(
            Member(
                instance=i,
                sysid=i + 1,
                seed=seed + i,
                east_m=east_m,
                home=HomeParams(
                    lat_deg=lat, lon_deg=lon, alt_m=home.alt_m, heading_deg=home.heading_deg
                ),
                log=log,
            )
        )
    return members


def child_argv(member: Member, args: argparse.Namespace) -> list[str]:
    """The `dodeca-sitl run` command line of one member."""
    h = member.home
    argv = [
        sys.executable,
        "-m",
        "sitl.app.cli",
        "run",
        "--instance",
        str(member.instance),
        "--seed",
        str(member.seed),
        "--speed",
        args.speed,
        "--listen",
        args.listen,  # `run` adds 10 * instance to its port (0 stays any free port)
        # repr: the exact double, so the offset home is the one computed here; `=` because a
        # southern latitude starts with "-", which argparse would take for an option
        f"--home={h.lat_deg!r},{h.lon_deg!r},{h.alt_m!r},{h.heading_deg!r}",
    ]
    for out in args.out or ():
        argv += ["--out", out]
    if args.params:
        argv += ["--params", args.params]
    if args.duration is not None:
        argv += ["--duration", repr(args.duration)]
    argv += ["--no-log"] if member.log is None else ["--log", str(member.log)]
    return argv


def die_with_parent() -> Callable[[], None] | None:
    """A `preexec_fn` that makes the child get SIGTERM when this process ends (Linux's
    PR_SET_PDEATHSIG), or None where there is no such call. libc is loaded here, in the parent:
    between fork and exec the child must not import or load anything."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent_pid = os.getpid()

    def preexec() -> None:
        prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
        if os.getppid() != parent_pid:  # the swarm died before the call: no signal will come
            os._exit(1)

    return preexec


class Child:
    """One running member: its process, and the start-up line it printed."""

    def __init__(self, member: Member, argv: list[str], preexec: Callable[[], None] | None) -> None:
        self.member = member
        self.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            process_group=0,  # Ctrl-C goes to the swarm, which ends us by PID
            preexec_fn=preexec,
        )
        self.listen: str | None = None  # "udp:HOST:PORT" once started
        self.done = False  # its output read to the end and its exit status known
        self.tag = f"[I{member.instance} sysid {member.sysid}]"

    def pump(self, out: TextIO, lock: threading.Lock, events: queue.Queue[Child]) -> None:
        """Copy the child's output to `out`, each line tagged; note its listening address."""
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if self.listen is None and _LISTENING in line:
                self.listen = "udp:" + line.split(_LISTENING, 1)[1].split(",", 1)[0].strip()
                events.put(self)
            try:
                with lock:
                    out.write(f"{self.tag} {line}")
                    out.flush()
            except (OSError, ValueError):  # our stdout is gone: keep draining the child's pipe
                pass
        self.proc.wait()
        self.done = True
        events.put(self)

    def end(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)


def stop_all(children: Sequence[Child], timeout_s: float = STOP_TIMEOUT_S) -> None:
    """SIGTERM each child by its PID, wait for all (bounded), SIGKILL any left."""
    for c in children:
        c.end()
    deadline = time.monotonic() + timeout_s
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.proc.kill()
            c.proc.wait(timeout=10)


def _validate(args: argparse.Namespace) -> tuple[int, float]:
    from sitl.app.commands.run import parse_hostport, parse_speed

    count = parse_count(args.count)
    spacing_m = parse_spacing(args.spacing)
    parse_speed(args.speed)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise SitlError(f"--duration {args.duration!r}: expected a positive number of seconds")
    for out in args.out or ():
        parse_hostport(out, "--out", True)
    _, port = parse_hostport(args.listen, "--listen", False)
    if port and port + PORT_STEP * (count - 1) > 65535:
        raise SitlError(
            f"--listen {args.listen!r}: vehicle {count - 1} would listen on port "
            f"{port + PORT_STEP * (count - 1)} (> 65535)"
        )
    return count, spacing_m


def run(args: argparse.Namespace) -> int:
    from sitl.app.commands.run import parse_home

    count, spacing_m = _validate(args)
    params = load_params(args.params)
    home = parse_home(args.home) if args.home else params.home
    log_stem = None
    if not args.no_log:
        from sitl.log.schema import default_log_path

        path = default_log_path(args.log_dir, params.vehicle.name)
        log_stem = path.with_name(path.stem)  # one time stamp for the whole swarm
    members = plan(count, spacing_m, home, args.seed, log_stem)

    stop = threading.Event()
    old = {s: signal.signal(s, _setter(stop)) for s in (signal.SIGINT, signal.SIGTERM)}
    children: list[Child] = []
    try:
        # all started before any reader thread: preexec_fn is unsafe once threads run
        preexec = die_with_parent()
        children = [Child(m, child_argv(m, args), preexec) for m in members]
        return _supervise(children, stop, params.vehicle.name, args, spacing_m)
    finally:
        stop_all(children)
        for s, h in old.items():
            signal.signal(s, h)


def _setter(stop: threading.Event) -> Callable[[int, Any], None]:
    def handler(signum: int, frame: Any) -> None:
        stop.set()

    return handler


def _supervise(
    children: list[Child],
    stop: threading.Event,
    airframe: str,
    args: argparse.Namespace,
    spacing_m: float,
) -> int:
    """Wait for every child's start-up line, print the table, then wait for the end: a stop
    signal, every child done, or one failing. The exit status: 0, or the failed child's."""
    lock = threading.Lock()
    events: queue.Queue[Child] = queue.Queue()
    for c in children:
        threading.Thread(target=c.pump, args=(sys.stdout, lock, events), daemon=True).start()

    deadline = time.monotonic() + START_TIMEOUT_S
    while not stop.is_set() and any(c.listen is None for c in children):
        ended = next((c for c in children if c.done and c.listen is None), None)
        if ended is not None:
            return _report_failure(ended, lock, "before it started")
        if time.monotonic() > deadline:
            raise SitlError(f"the vehicles did not all start within {START_TIMEOUT_S:.0f} s")
        _wait(events, 0.2)
    if stop.is_set():
        return 0

    outs = ", ".join(args.out) if args.out else "udp:127.0.0.1:14550, udp:127.0.0.1:14540"
    with lock:
        print(
            f"dodeca-sitl swarm: {len(children)} x {airframe}, speed {args.speed}, homes "
            f"{spacing_m:g} m apart eastwards, all sending to {outs}",
            flush=True,
        )
        for c in children:
            m = c.member
            print(
                f"dodeca-sitl swarm: I{m.instance} sysid {m.sysid} pid {c.proc.pid} listening on "
                f"{c.listen}, home {m.home.lat_deg:.7f},{m.home.lon_deg:.7f} ({m.east_m:g} m "
                f"east), seed {m.seed}, log {m.log or 'none'}",
                flush=True,
            )

    while not stop.is_set():
        failed = _failed(children)
        if failed is not None:
            return _report_failure(failed, lock, "while running")
        if all(c.done for c in children):
            return 0  # --duration: every vehicle finished
        _wait(events, 0.2)
    return 0


def _wait(events: queue.Queue[Child], timeout_s: float) -> None:
    try:
        events.get(timeout=timeout_s)
    except queue.Empty:
        pass


def _failed(children: Sequence[Child]) -> Child | None:
    return next((c for c in children if c.done and c.proc.returncode != 0), None)


def _report_failure(child: Child, lock: threading.Lock, when: str) -> int:
    code = int(child.proc.returncode)
    with lock:
        print(
            f"dodeca-sitl swarm: I{child.member.instance} sysid {child.member.sysid} ended {when} "
            f"(exit status {code}): stopping the others",
            file=sys.stderr,
            flush=True,
        )
    return code if code > 0 else 1
