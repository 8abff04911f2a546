"""Flights of the plant for "uncompiled = compiled": each returns plain data (JSON-ready), and
`run_here_and_uncompiled(name)` runs one in this process (compiled, unless this process itself
runs under NUMBA_DISABLE_JIT=1) and in a child interpreter under NUMBA_DISABLE_JIT=1, where the
same functions run as plain Python."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from sitl import FailureKind, Plant, RotorFailure, hover_trim, load_params

ROOT = Path(__file__).resolve().parents[2]


def _state(p: Plant) -> dict[str, Any]:
    s = p.state()
    out: dict[str, Any] = {name: getattr(s, name) for name in s.__slots__}
    out["x"] = list(p.x)
    out["esc_integ"] = list(p.esc.integ)
    out["last_volts"] = list(p.last_volts)
    out["cut_off"] = p.battery_cut_off
    return out


def ten_seconds() -> dict[str, Any]:
    """10 s at 1 kHz from a 2 m hover: manoeuvres, wind, a let-down to a touchdown, a lift-off
    and a climb with a stopped, a stuck and a damaged rotor; x every 10 ms."""
    params = load_params()
    trim = hover_trim(params)
    p = Plant(params)
    p.reset((0.0, 0.0, -2.0), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    w0 = trim.speed_rad_s
    xs, events = [], []
    for n in range(10_000):
        t = n * 1e-3
        if n == 1000:
            p.set_wind((4.0, -2.0, 0.5))
        if n == 7500:
            failures = [RotorFailure()] * 12
            failures[3] = RotorFailure(FailureKind.STOPPED)
            failures[7] = RotorFailure(FailureKind.STUCK)
            failures[11] = RotorFailure(FailureKind.THRUST_LOSS, 0.3)
            p.set_failures(failures)
        if t < 3.0:  # hover with roll, pitch and yaw manoeuvres
            cmd = [w * (1.0 + 0.01 * math.sin(3.0 * t + i)) for i, w in enumerate(w0)]
        elif t < 6.0:  # let down: touches down from 2 m
            cmd = [0.97 * w for w in w0]
        else:  # lift off again and climb
            cmd = [1.06 * w for w in w0]
        p.step(cmd)
        if n % 10 == 9:
            xs.append(list(p.x))
            events += [(e.time_us, e.kind, e.value) for e in p.drain_events()]
    return {"xs": xs, "events": events, "final": _state(p)}


def command_factor_and_cutoff() -> dict[str, Any]:
    """1.5 s from 200 m: rotor 4 at 30 % of its command, then the pack nearly empty (cut off)."""
    params = load_params()
    p = Plant(params)
    fails = [RotorFailure()] * 12
    fails[3] = RotorFailure(FailureKind.COMMAND_SCALE, 0.3)
    p.reset((0.0, 0.0, -200.0), motor_speed_rad_s=(134.0,) * 12)
    p.set_failures(fails)
    for k in range(1500):
        if k == 700:
            p.set_charge_used(0.97 * params.battery.capacity_ah)
        p.step([134.0] * 12)
    out = _state(p)
    out["events"] = [(e.time_us, e.kind, e.value) for e in p.drain_events()]
    return out


FLIGHTS = {"ten_seconds": ten_seconds, "command_factor_and_cutoff": command_factor_and_cutoff}


def run_uncompiled(name: str) -> Any:
    """Flight `name` in a child interpreter with NUMBA_DISABLE_JIT=1, its result read back."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(Path(__file__).parent)])
    code = f"import json, flights; print(json.dumps(flights.FLIGHTS[{name!r}]()))"
    out = subprocess.run(
        [sys.executable, "-W", "ignore::RuntimeWarning", "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=300,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_here_and_uncompiled(name: str) -> tuple[Any, Any]:
    """(flight `name` here, the same uncompiled), both as JSON data."""
    return json.loads(json.dumps(FLIGHTS[name]())), run_uncompiled(name)
