"""Rotor failures with the real ArduCopter flying our plant: `python -m sitl.app.ardupilot.failtable
ARDUCOPTER [--rotors 1 --rotors 1,7 ...]` prints, per set of rotors stopped on the plant side in a
GUIDED hover at 10 m, the worst tilt, altitude and position errors over 20 s and the outcome by
the failures command's thresholds (`sitl.app.failcases.OUTCOME_LIMITS`). docs/ardupilot.md has
the table beside our own autopilot's.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sitl.app.ardupilot.cli import DEFAULT_PARM
from sitl.app.failcases import outcome

HOME = "-35.363261,149.165230,584,0"
FAIL_AT_S = 70.0  # simulated s: armed at about 42 s, 10 m reached and settled by then
HOLD_S = 20.0


@dataclass(frozen=True, slots=True)
class ApFailure:
    rotors: tuple[int, ...]
    max_tilt_deg: float
    max_altitude_err_m: float
    max_position_err_m: float
    outcome: str


def fly(arducopter: Path, rotors: tuple[int, ...], instance: int, speedup: int = 100) -> ApFailure:
    """One case: take off to 10 m in GUIDED, stop `rotors` at FAIL_AT_S, watch HOLD_S seconds."""
    from pymavlink import mavutil

    ap_dir = arducopter.resolve().parent
    parms = ",".join(
        str(p)
        for p in (
            ap_dir / "copter.parm",
            ap_dir / "copter-dodecahexa.parm",
            DEFAULT_PARM,
        )
    )
    fail = f"{FAIL_AT_S}:{','.join(map(str, rotors))}"
    backend = subprocess.Popen(
        [sys.executable, "-m", "sitl.app.cli", "run", "--autopilot", "ardupilot",
         "-I", str(instance), "--no-log", f"--home={HOME}", "--fail", fail, "--out", "udp:127.0.0.1:9"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    gcs: Any = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    port = gcs.port.getsockname()[1]
    with tempfile.TemporaryDirectory(prefix="dodeca-ap-") as scratch:
        ap = subprocess.Popen(
            [str(arducopter), "--model", "JSON:127.0.0.1", "--speedup", str(speedup),
             f"-I{instance}", "-w", "--defaults", parms,
             "--serial0", f"udpclient:127.0.0.1:{port}", "--home", HOME],
            cwd=scratch, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            return _watch(gcs, rotors)
        finally:
            ap.send_signal(signal.SIGKILL)
            ap.wait()
            backend.send_signal(signal.SIGINT)
            backend.wait(timeout=30)
            gcs.close()


def _watch(gcs: Any, rotors: tuple[int, ...]) -> ApFailure:
    gcs.wait_heartbeat(timeout=60)
    gcs.target_system = 1
    gcs.mav.request_data_stream_send(1, 1, 0, 10, 1)
    sim, last_try, armed = 0.0, -10.0, False
    tilt = alt_err = pos_err = 0.0
    ref: tuple[float, float] | None = None
    deadline = time.monotonic() + 600.0
    while time.monotonic() < deadline:
        msg = gcs.recv_match(blocking=True, timeout=1.0)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "SYSTEM_TIME":
            sim = msg.time_boot_ms / 1000.0
        elif kind == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.base_mode & 128:
            if not armed:
                armed = True
                gcs.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 10.0)
        elif kind == "ATTITUDE" and sim >= FAIL_AT_S:
            tilt = max(tilt, math.degrees(math.acos(math.cos(msg.roll) * math.cos(msg.pitch))))
        elif kind == "LOCAL_POSITION_NED" and sim >= FAIL_AT_S - 1.0:
            if ref is None:
                ref = (msg.x, msg.y)
            if sim >= FAIL_AT_S:
                alt_err = max(alt_err, abs(-msg.z - 10.0))
                pos_err = max(pos_err, math.hypot(msg.x - ref[0], msg.y - ref[1]))
        if not armed and sim - last_try > 2.0:
            last_try = sim
            gcs.set_mode("GUIDED")
            gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        if sim >= FAIL_AT_S + HOLD_S:
            break
    else:
        raise RuntimeError(f"rotors {rotors}: the flight did not reach {FAIL_AT_S + HOLD_S} s")
    return ApFailure(rotors, tilt, alt_err, pos_err, outcome(alt_err, tilt, None))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("arducopter", type=Path)
    p.add_argument("--rotors", action="append", default=None, metavar="A[,B]")
    args = p.parse_args(argv)
    cases = [tuple(int(r) for r in c.split(",")) for c in (args.rotors or ["1", "1,7", "1,2"])]
    print(
        "| rotors stopped | max tilt (deg) | max altitude error (m) | max position error (m) | outcome |"
    )
    print("|---|---|---|---|---|")
    for k, rotors in enumerate(cases):
        r = fly(args.arducopter, rotors, instance=45 + k + 5 * (os.getpid() % 8))
        print(
            f"| {', '.join(map(str, r.rotors))} | {r.max_tilt_deg:.1f} | {r.max_altitude_err_m:.2f} "
            f"| {r.max_position_err_m:.2f} | {r.outcome} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
