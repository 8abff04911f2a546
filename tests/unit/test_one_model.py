"""The plant's one model: compiled, and the same functions uncompiled, agree; the battery
against its published table; the compiled functions load from numba's disk cache.

"Uncompiled" is numba's own NUMBA_DISABLE_JIT=1 in a child interpreter (tests/unit/flights.py):
the same source runs as plain Python. The two agree within 1e-9 (relative, floor 1) at every
10 ms sample of a 10 s flight that covers hover, manoeuvres, wind, a touchdown, a lift-off and
rotor failures, with the same events at the same ticks.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import flights
import numba
import pytest

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.physics.battery import cell_ocv_v, state_of_charge, terminal_voltage_v

TOL = 1e-9
ROOT = Path(__file__).resolve().parents[2]


def _worst(a, b):
    return max(abs(u - v) / max(1.0, abs(v)) for u, v in zip(a, b, strict=True))


def test_the_plant_runs_the_compiled_kernel(params):
    assert Plant(params).kernel.name == "numba"


@pytest.mark.physics
def test_ten_seconds_of_flight_compiled_and_uncompiled_agree_within_1e_9():
    here, there = flights.run_here_and_uncompiled("ten_seconds")
    assert len(here["xs"]) == len(there["xs"]) == 1000
    worst = max(_worst(a, b) for a, b in zip(here["xs"], there["xs"], strict=True))
    assert worst <= TOL
    assert [e[:2] for e in here["events"]] == [e[:2] for e in there["events"]]
    for a, b in zip(here["events"], there["events"], strict=True):
        assert a[2] == pytest.approx(b[2], rel=TOL, abs=TOL)
    kinds = [e[1] for e in here["events"]]
    assert "touchdown" in kinds and "liftoff" in kinds  # the flight did what it says
    a, b = here["final"], there["final"]
    for name in ("battery_v", "charge_used_ah"):
        assert a[name] == pytest.approx(b[name], rel=TOL), name
    assert a["charge_used_ah"] > 0.5  # the battery drained, so its voltage model was exercised
    for name in ("x", "last_volts", "esc_integ", "motor_current_a", "rotor_thrust_n"):
        assert _worst(a[name], b[name]) <= TOL, name


@pytest.mark.physics
def test_the_battery_follows_its_table_and_its_resistance(params):
    b = params.battery
    for soc, v in zip(b.ocv_soc, b.ocv_cell_v, strict=True):  # the published points
        assert cell_ocv_v(b, soc) == pytest.approx(v, rel=1e-12)
    for k in range(len(b.ocv_soc) - 1):  # linear between them
        s0, s1, v0, v1 = b.ocv_soc[k], b.ocv_soc[k + 1], b.ocv_cell_v[k], b.ocv_cell_v[k + 1]
        mid = 0.5 * (s0 + s1)
        assert cell_ocv_v(b, mid) == pytest.approx(0.5 * (v0 + v1), rel=1e-12)
    assert cell_ocv_v(b, 1.5) == b.ocv_cell_v[-1]  # held above the table
    low = b.ocv_soc[0]
    assert cell_ocv_v(b, 0.5 * low) == pytest.approx(0.5 * b.ocv_cell_v[0], rel=1e-12)
    assert cell_ocv_v(b, 0.0) == 0.0 and cell_ocv_v(b, -0.1) == 0.0
    if not b.unlimited:
        assert state_of_charge(b, 0.25 * b.capacity_ah) == pytest.approx(b.initial_soc - 0.25)
        assert state_of_charge(b, 10.0 * b.capacity_ah) == 0.0
    soc = 0.6
    ocv = b.cells_series * cell_ocv_v(b, soc)
    assert terminal_voltage_v(b, soc, 200.0) == pytest.approx(
        ocv - 200.0 * b.internal_resistance_ohm, rel=1e-12
    )
    assert terminal_voltage_v(b, soc, 1e9) == 0.0  # never below 0 V


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="numba's cache: compiled runs only")
def test_the_compiled_kernel_is_cached_on_disk():
    # This process has compiled (or loaded) the kernel; a fresh process must load the functions
    # the plant calls at import from the on-disk cache and compile nothing (the helpers that
    # only `tick` calls come inside it and are not even loaded).
    from sitl.physics import step

    code = (
        "from sitl.physics import battery, dynamics, integrator, step\n"
        "for f in (step.tick, dynamics.derivative_into, integrator.rk4_into, battery.pack_v):\n"
        "    print(sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))\n"
    )
    for _ in range(2):  # the first run writes the cache if another process changed it meanwhile
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
            cwd=ROOT,
        )
        rows = [tuple(int(v) for v in line.split()) for line in out.stdout.splitlines()]
    assert rows == [(1, 0), (1, 0), (0, 0), (0, 0)], out.stdout + out.stderr
    assert Path(step.tick.stats.cache_path).is_dir()


def test_state_snapshots_are_cached_per_tick(params):
    trim = hover_trim(params)
    p = Plant(params)
    p.reset((0.0, 0.0, -10.0), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    failures = [RotorFailure()] * 12
    failures[1] = RotorFailure(FailureKind.STOPPED)
    failures[8] = RotorFailure(FailureKind.STUCK)
    p.set_wind((2.0, 1.0, 0.0))
    p.set_failures(failures)
    for _ in range(300):
        p.step(trim.speed_rad_s)
    s = p.state()
    assert s.motor_current_a[1] == 0.0 and s.rotor_thrust_n[8] > 0.0
    assert p.state() is p.state()  # one snapshot per tick
    before = p.state()
    p.step(trim.speed_rad_s)
    assert p.state() is not before and p.state().time_us == before.time_us + 1000
    p.set_wind((0.0, 0.0, 0.0))
    assert p.state().time_us == before.time_us + 1000 and p.state() is not before


def test_bench_prints_one_json_object_with_the_plant_figures():
    cmd = [
        sys.executable,
        "-m",
        "sitl.app.cli",
        "bench",
        "--plant-only",
        "--no-compile",
        "--json",
        "--seconds",
        "0.05",
        "--repeats",
        "1",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True, cwd=ROOT)
    result = json.loads(out.stdout)
    assert result["kernel"] == "numba" and result["versions"]["numba"]
    for key in (
        "plant_us_per_step",
        "plant_ref_us_per_step",
        "sensors_us_per_tick",
        "estimator_us_per_tick",
    ):
        assert math.isfinite(result[key]) and result[key] > 0, key
    # the uncompiled path is the slower one
    assert result["plant_ref_us_per_step"] > result["plant_us_per_step"]
    assert (
        result["kernel_compile_s"] is None and "--no-compile" in result["notes"]["kernel_compile_s"]
    )
    assert result["cpu"] and result["python"].startswith("3.")


@pytest.mark.parametrize("args", [["--seconds", "-1"], ["--seconds", "nan"], ["--repeats", "0"]])
def test_bench_refuses_bad_options_with_one_line(args):
    out = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "bench", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert out.returncode == 2
    assert (
        out.stderr.startswith("dodeca-sitl: --seconds")
        and len(out.stderr.strip().splitlines()) == 1
    )
