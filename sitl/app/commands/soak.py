"""`dodeca-sitl soak`: a long run at --speed max under a scripted client, checked for leaks and errors.

A simulator runs in this process (a `Runner` on a thread, flat out, loopback only, the battery
unlimited unless `--battery`), with the MCAP recorder on. A scripted pymavlink-level client,
seeded, drives it over UDP in sim time: take-off cycles (GUIDED, arm, take off to 5..30 m),
guided targets within 60 m, mode changes (LOITER, ALT_HOLD, GUIDED, RTL, LAND), parameter sets
(stream rates, waypoint speed, wind and turbulence; with `--rotor-failures` also a rotor
failure set and cleared 10 s later), manual
control, stream-interval and message requests, and landings, after which it re-arms.

At the end: the run raised nothing, no handler or encoder failed, resident memory grew less than
10 MB between the first tenth of the run and its end, and the log reads back complete. One line
of figures; exit 0 if all held, 1 otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import random
import shutil
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from sitl.errors import SitlError

HELP = "a long run at --speed max with random commands, modes and parameter sets: no exception, memory flat, log valid"
MAX_GROWTH_MB = 10.0

# (parameter, low, high, integer): values a scripted ground station may set during a soak
SOAK_PARAMS: tuple[tuple[str, float, float, bool], ...] = (
    ("SR_VFR_HUD", 1.0, 10.0, False),
    ("SR_ATTITUDE", 10.0, 50.0, False),
    ("WPNAV_SPEED", 2.0, 10.0, False),
    ("SIM_WIND_SPD", 0.0, 8.0, False),
    ("SIM_WIND_DIR", 0.0, 359.0, False),
    ("SIM_WIND_TURB", 0.0, 10.0, False),  # W20 (m/s): up to light-to-moderate turbulence
)
_MODES = (2, 4, 5, 6, 9)  # ALT_HOLD, GUIDED, LOITER, RTL, LAND


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--minutes", type=float, default=120.0, metavar="M", help="simulated minutes (default 120)"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="N",
        help="seed of the run and of the client (default 0)",
    )
    p.add_argument(
        "--log",
        metavar="PATH",
        help="the MCAP log (default: a temporary file, removed if all held)",
    )
    p.add_argument(
        "--rotor-failures",
        action="store_true",
        help="also fail a rotor now and then (SIM_MOT_FAIL, cleared 10 s later); the autopilot "
        "takes it back once it tracks again in flight",
    )
    p.add_argument(
        "--battery",
        action="store_true",
        help="keep the battery as the parameter file has it (default: unlimited; landings re-arm)",
    )
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )


def rss_mb() -> float:
    """This process's resident memory (MB), from /proc."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


class ScriptedClient:
    """A ground station that acts on its own every few simulated seconds (seeded)."""

    def __init__(
        self, addr: tuple[str, int], sock: socket.socket, seed: int, rotor_failures: bool = False
    ) -> None:
        from pymavlink.dialects.v20 import all as dialect  # the runner's dialect, chosen explicitly

        self.C = dialect
        self.mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190, use_native=False)
        self.parser = dialect.MAVLink(None, srcSystem=0, srcComponent=0, use_native=False)
        self.parser.robust_parsing = True
        self.addr, self.sock, self.rng = addr, sock, random.Random(seed)
        self.sim_ms = 0
        self.next_ms = 2000
        self.armed = False
        self.landed = True
        self.mode = 0
        self.fail_until_ms = 0
        # off by default: a rotor still marked failed on landing keeps the vehicle from arming
        # ("Arm: motor failure"; it recovers only where it can be probed, in flight)
        self.rotor_failures = rotor_failures
        self.actions = 0
        self.refused = 0
        self.takeoffs = 0
        self.messages = 0

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))

    def read(self) -> None:
        try:
            data = self.sock.recv(65535)
        except (TimeoutError, BlockingIOError):
            return
        for m in self.parser.parse_buffer(data) or []:
            self.messages += 1
            t = m.get_type()
            if t in ("ATTITUDE", "SYSTEM_TIME", "GLOBAL_POSITION_INT"):
                self.sim_ms = max(self.sim_ms, m.time_boot_ms)
            elif t == "HEARTBEAT" and m.get_srcSystem() == 1:
                self.armed = bool(m.base_mode & self.C.MAV_MODE_FLAG_SAFETY_ARMED)
                self.mode = m.custom_mode
            elif t == "EXTENDED_SYS_STATE":
                self.landed = m.landed_state == self.C.MAV_LANDED_STATE_ON_GROUND
            elif t == "COMMAND_ACK" and m.result != self.C.MAV_RESULT_ACCEPTED:
                self.refused += 1

    def act(self) -> None:
        """One scripted action, if its sim time has come."""
        if self.sim_ms < self.next_ms:
            return
        r, C = self.rng, self.C
        self.next_ms = self.sim_ms + r.randint(2000, 8000)
        self.actions += 1
        if self.fail_until_ms and self.sim_ms >= self.fail_until_ms:
            self._param("SIM_MOT_FAIL", 0.0)
            self.fail_until_ms = 0
        if not self.armed:
            # sticks centred, throttle low: clears a pilot-input failsafe left by an earlier burst
            self.send(self.mav.manual_control_encode(1, 0, 0, 0, 0, 0))
            self.command(C.MAV_CMD_DO_SET_MODE, C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
            self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self.command(C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, r.uniform(5.0, 30.0))
            self.takeoffs += 1
            return
        x = r.random()
        if x < 0.3:
            if self.mode != 4:
                self.command(C.MAV_CMD_DO_SET_MODE, C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
            self.send(
                self.mav.set_position_target_local_ned_encode(
                    0,
                    1,
                    1,
                    C.MAV_FRAME_LOCAL_NED,
                    0b110111111000,
                    r.uniform(-60, 60),
                    r.uniform(-60, 60),
                    -r.uniform(5, 40),
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
        elif x < 0.5:
            self.command(
                C.MAV_CMD_DO_SET_MODE, C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, r.choice(_MODES)
            )
        elif x < 0.7:
            name, lo, hi, is_int = r.choice(SOAK_PARAMS)
            v = r.uniform(lo, hi)
            self._param(name, float(round(v)) if is_int else v)
        elif x < 0.75 and self.rotor_failures and not self.fail_until_ms:
            self._param("SIM_MOT_FAIL", float(1 << r.randrange(12)))  # one rotor of a coaxial pair
            self.fail_until_ms = self.sim_ms + 10_000
        elif x < 0.85:
            for _ in range(5):
                self.send(
                    self.mav.manual_control_encode(
                        1,
                        r.randint(-300, 300),
                        r.randint(-300, 300),
                        r.randint(400, 600),
                        r.randint(-300, 300),
                        0,
                    )
                )
        elif x < 0.95:
            stream = r.choice(
                (C.MAVLINK_MSG_ID_ATTITUDE, C.MAVLINK_MSG_ID_VFR_HUD, C.MAVLINK_MSG_ID_GPS_RAW_INT)
            )
            self.command(
                C.MAV_CMD_SET_MESSAGE_INTERVAL, stream, r.choice((0, 20_000, 100_000, 1_000_000))
            )
            self.command(C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        else:
            self.command(C.MAV_CMD_NAV_LAND)

    def _param(self, name: str, value: float) -> None:
        self.send(
            self.mav.param_set_encode(1, 1, name.encode(), value, self.C.MAV_PARAM_TYPE_REAL32)
        )


@dataclasses.dataclass(frozen=True, slots=True)
class SoakReport:
    sim_s: float
    wall_s: float
    actions: int
    takeoffs: int
    refused: int
    messages: int
    error: str
    handler_errors: int
    encode_errors: int
    rss_growth_mb: float
    log_complete: bool
    log_messages: int

    @property
    def ok(self) -> bool:
        return (
            not self.error
            and self.handler_errors == 0
            and self.encode_errors == 0
            and self.rss_growth_mb < MAX_GROWTH_MB
            and self.log_complete
            and self.log_messages > 0
        )


def soak(
    minutes: float, seed: int, log_path: Path, params: Any, rotor_failures: bool = False
) -> SoakReport:
    """Run the soak; the report says what held."""
    from sitl.app.runner import Runner
    from sitl.log.reader import read_log
    from sitl.log.recorder import McapRecorder

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.02)
    runner = Runner(
        params,
        listen=("127.0.0.1", 0),
        outs=[sock.getsockname()[:2]],
        speed=None,
        seed=seed,
        hooks=[McapRecorder(log_path)],
        argv=["dodeca-sitl", "soak"],
    )
    errors: list[str] = []

    def body() -> None:
        try:
            runner.run(minutes * 60.0)
        except BaseException as exc:  # noqa: BLE001 - the point of a soak is to catch anything
            errors.append(f"{type(exc).__name__}: {exc}")

    client = ScriptedClient(runner.bridge.listen_addr, sock, seed, rotor_failures)
    wall0 = time.perf_counter()
    thread = threading.Thread(target=body, daemon=True)
    thread.start()
    rss0 = None
    end_ms = minutes * 60_000.0
    try:
        while thread.is_alive():
            client.read()
            client.act()
            if rss0 is None and client.sim_ms >= end_ms / 10:
                rss0 = rss_mb()
    finally:
        runner.stop()
        thread.join(timeout=30)
        runner.close()
        sock.close()
    wall = time.perf_counter() - wall0
    growth = rss_mb() - (rss0 if rss0 is not None else rss_mb())
    try:
        log = read_log(log_path)
        complete, n = log.complete, sum(len(c.messages) for c in log.channels.values())
    except SitlError as exc:
        errors.append(f"log: {exc}")
        complete, n = False, 0
    b = runner.bridge
    return SoakReport(
        runner.vehicle.time_us / 1e6,
        wall,
        client.actions,
        client.takeoffs,
        client.refused,
        client.messages,
        "; ".join(errors),
        b.handler_errors,
        b.encode_errors,
        growth,
        complete,
        n,
    )


def run(args: argparse.Namespace) -> int:
    from sitl.params import load_params

    if not (math.isfinite(args.minutes) and 0 < args.minutes <= 10_000):
        raise SitlError(f"--minutes {args.minutes!r}: expected a positive number up to 10000")
    params = load_params(args.params)
    from sitl.app.status import load_kernels_first

    load_kernels_first(sys.stderr)  # before the modules that import them
    if not args.battery:
        params = dataclasses.replace(
            params, battery=dataclasses.replace(params.battery, unlimited=True)
        )
    logging.getLogger("mavlink_bridge").setLevel(logging.WARNING)
    logging.getLogger("sitl").setLevel(logging.WARNING)
    tmp = None
    if args.log:
        path = Path(args.log)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="dodeca-soak-"))
        path = tmp / "soak.mcap"
    rep = soak(args.minutes, args.seed, path, params, args.rotor_failures)
    print(
        f"dodeca-sitl soak: {rep.sim_s / 60:.1f} simulated min in {rep.wall_s:.0f} s ({rep.sim_s / rep.wall_s:.1f}x), "
        f"{rep.actions} actions ({rep.takeoffs} take-offs, {rep.refused} refused), {rep.messages} messages read, "
        f"handler errors {rep.handler_errors}, encode errors {rep.encode_errors}, "
        f"memory growth {rep.rss_growth_mb:.1f} MB, log {'complete' if rep.log_complete else 'INCOMPLETE'} "
        f"({rep.log_messages} messages){', error ' + rep.error if rep.error else ''}: {'OK' if rep.ok else 'FAILED'}",
        flush=True,
    )
    if tmp is not None and rep.ok:
        shutil.rmtree(tmp, ignore_errors=True)
    elif tmp is not None:
        print(f"dodeca-sitl soak: log kept at {path}", flush=True)
    return 0 if rep.ok else 1
