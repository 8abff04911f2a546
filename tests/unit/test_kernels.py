"""The compiled kernel against the pure-Python reference: the same flight, the same numbers.

Both plants get the same inputs tick for tick; their states must agree within 1e-9 (relative,
floor 1) at every 10 ms sample and their events must be the same, over a 10 s flight that
covers hover, manoeuvres, wind, a touchdown, a lift-off and rotor failures.
"""

import importlib
import json
import logging
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.physics import dynamics
from sitl.physics.dynamics import Model, StepInputs
from sitl.physics.kernel import NumbaKernel
from sitl.physics.plant import PythonKernel, default_kernel

TOL = 1e-9


def _worst(a, b):
    return max(abs(u - v) / max(1.0, abs(v)) for u, v in zip(a, b, strict=True))


def _pair(params, alt_m):
    trim = hover_trim(params)
    plants = (Plant(params, kernel=PythonKernel()), Plant(params, kernel=NumbaKernel()))
    for p in plants:
        p.reset(
            (0.0, 0.0, -alt_m), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v
        )
    return plants, trim


def _fly(plants, seconds, command, inputs=None):
    """Step both plants `seconds` at 1 kHz with command(t) -> 12 speeds; inputs(plant, tick)
    may change failures or wind. Returns the worst state disagreement and the events."""
    ref, fast = plants
    worst = 0.0
    events = ([], [])
    for n in range(int(round(seconds * 1000))):
        for p in plants:
            if inputs is not None:
                inputs(p, n)
            p.step(command(n * 1e-3))
        if n % 10 == 9:
            worst = max(worst, _worst(fast.x, ref.x))
            assert fast.landed == ref.landed
            events[0].extend(ref.drain_events())
            events[1].extend(fast.drain_events())
    return worst, events


def test_default_kernel_is_the_compiled_one(params):
    assert Plant(params).kernel.name == "numba"


def test_ten_seconds_of_flight_agree_within_1e_9(params):
    plants, trim = _pair(params, 2.0)
    w0 = trim.speed_rad_s

    def command(t):
        if t < 3.0:  # hover with roll, pitch and yaw manoeuvres
            return [w * (1.0 + 0.01 * math.sin(3.0 * t + i)) for i, w in enumerate(w0)]
        if t < 6.0:  # let down: touches down from 2 m
            return [0.97 * w for w in w0]
        return [1.06 * w for w in w0]  # lift off again and climb

    def inputs(p, n):
        if n == 1000:
            p.set_wind((4.0, -2.0, 0.5))
        if n == 7500:
            failures = [RotorFailure()] * 12
            failures[3] = RotorFailure(FailureKind.STOPPED)
            failures[7] = RotorFailure(FailureKind.STUCK)
            failures[11] = RotorFailure(FailureKind.THRUST_LOSS, 0.3)
            p.set_failures(failures)

    worst, (ev_ref, ev_fast) = _fly(plants, 10.0, command, inputs)
    assert worst <= TOL
    assert [(e.time_us, e.kind) for e in ev_fast] == [(e.time_us, e.kind) for e in ev_ref]
    for a, b in zip(ev_fast, ev_ref, strict=True):
        assert a.value == pytest.approx(b.value, rel=TOL, abs=TOL)
    kinds = [e.kind for e in ev_ref]
    assert "touchdown" in kinds and "liftoff" in kinds  # the flight did what it says
    ref, fast = plants
    s_ref, s_fast = ref.state(), fast.state()
    assert s_fast.battery_v == pytest.approx(s_ref.battery_v, rel=TOL)
    assert s_fast.charge_used_ah == pytest.approx(s_ref.charge_used_ah, rel=TOL)
    assert s_fast.charge_used_ah > 0.5  # the battery drained, so its voltage model was exercised
    assert _worst(fast.last_volts, ref.last_volts) <= TOL
    assert _worst(fast.esc.integ, ref.esc.integ) <= TOL


def test_a_hard_landing_is_reported_alike(params):
    plants, _ = _pair(params, 6.0)
    for p in plants:
        p.set_failures([RotorFailure(FailureKind.STOPPED)] * 12)
    worst, (ev_ref, ev_fast) = _fly(plants, 1.5, lambda t: [0.0] * 12)
    assert worst <= TOL
    assert [e.kind for e in ev_ref] == ["touchdown", "hard_landing"]  # it started airborne
    assert [(e.time_us, e.kind) for e in ev_fast] == [(e.time_us, e.kind) for e in ev_ref]
    assert ev_fast[-1].value == pytest.approx(ev_ref[-1].value, rel=TOL)
    assert ev_ref[-1].value > params.vehicle.hard_landing_speed_m_s


def test_products_of_inertia_and_wind_agree(params):
    p = replace(
        params, inertia=replace(params.inertia, ixy_kg_m2=5.0, ixz_kg_m2=-3.0, iyz_kg_m2=2.0)
    )
    plants, trim = _pair(p, 50.0)
    for pl in plants:
        pl.set_wind((-3.0, 5.0, 0.0))
        pl.reset(
            (0.0, 0.0, -50.0),
            rates_frd_rad_s=(0.2, -0.1, 0.3),
            motor_speed_rad_s=trim.speed_rad_s,
            motor_voltage_v=trim.voltage_v,
        )
    worst, _ = _fly(
        plants,
        2.0,
        lambda t: [
            w * (1.0 + 0.02 * math.cos(5.0 * t + i)) for i, w in enumerate(trim.speed_rad_s)
        ],
    )
    assert worst <= TOL


def test_one_rk4_step_and_derivative_match_the_reference(params):
    trim = hover_trim(params)
    model = Model.from_params(params)
    x = [0.0] * dynamics.N_STATE
    x[2], x[3:6], x[6:10], x[10:13] = (
        -20.0,
        [3.0, -1.0, 0.5],
        [0.99, 0.05, -0.1, 0.07],
        [0.1, -0.2, 0.3],
    )
    n = math.sqrt(sum(v * v for v in x[6:10]))
    x[6:10] = [v / n for v in x[6:10]]
    x[13:25] = [w * (0.9 + 0.02 * i) for i, w in enumerate(trim.speed_rad_s)]
    modes = [dynamics.DRIVE] * 12
    modes[2], modes[9] = dynamics.FREEWHEEL, dynamics.STUCK
    u = StepInputs(
        tuple(v * 1.1 for v in trim.voltage_v),
        tuple(modes),
        (1.0,) * 11 + (0.6,),
        (2.0, 1.0, -0.5),
        90.0,
    )
    assert _worst(NumbaKernel().derivative(x, u, model), dynamics.derivative(x, u, model)) <= 1e-12
    assert (
        _worst(NumbaKernel().rk4_step(x, u, model, 1e-3), dynamics.rk4_step(x, u, model, 1e-3))
        <= 1e-12
    )


def test_without_numba_the_plant_falls_back_to_the_reference_with_a_warning(monkeypatch, caplog):
    monkeypatch.setitem(
        sys.modules, "sitl.physics.kernel", None
    )  # "import sitl.physics.kernel" fails
    with caplog.at_level(logging.WARNING, logger="sitl.physics.plant"):
        kernel = default_kernel()
    assert kernel.name == "python"
    assert any("numba" in r.getMessage() for r in caplog.records)


def test_the_compiled_kernel_is_cached_on_disk():
    # This process has compiled (or loaded) the kernel; a fresh process must load the two
    # functions the plant calls from the on-disk cache and compile nothing (the helpers that
    # only `tick` calls come inside it and are not even loaded).
    kernel_numba = importlib.import_module("sitl.physics.kernel")
    code = (
        "import sitl.physics.kernel as k\n"
        "for f in (k.tick, k.derivative_into, k.rk4_into, k.terminal_voltage):\n"
        "    print(sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))\n"
    )
    root = Path(__file__).resolve().parents[2]
    for _ in range(2):  # the first run writes the cache if another process changed it meanwhile
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
            cwd=root,
        )
        rows = [tuple(int(v) for v in line.split()) for line in out.stdout.splitlines()]
    assert rows == [(1, 0), (1, 0), (0, 0), (0, 0)], out.stdout + out.stderr
    assert Path(kernel_numba.tick.stats.cache_path).is_dir()


def test_state_snapshots_agree_and_are_cached_per_tick(params):
    plants, trim = _pair(params, 10.0)
    failures = [RotorFailure()] * 12
    failures[1] = RotorFailure(FailureKind.STOPPED)
    failures[8] = RotorFailure(FailureKind.STUCK)
    for p in plants:
        p.set_wind((2.0, 1.0, 0.0))
        p.set_failures(failures)
    _fly(plants, 0.3, lambda t: list(trim.speed_rad_s))
    ref, fast = (p.state() for p in plants)
    for name in ref.__slots__:
        a, b = getattr(fast, name), getattr(ref, name)
        a, b = (a, b) if isinstance(a, tuple) else ((a,), (b,))
        assert _worst([float(v) for v in a], [float(v) for v in b]) <= TOL, name
    assert ref.motor_current_a[1] == 0.0 and ref.rotor_thrust_n[8] > 0.0
    for p in plants:
        assert p.state() is p.state()  # one snapshot per tick
        before = p.state()
        p.step(trim.speed_rad_s)
        assert p.state() is not before and p.state().time_us == before.time_us + 1000
        p.set_wind((0.0, 0.0, 0.0))
        assert p.state().time_us == before.time_us + 1000 and p.state() is not before


def test_bench_prints_one_json_object_with_the_plant_figures():
    root = Path(__file__).resolve().parents[2]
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
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True, cwd=root)
    result = json.loads(out.stdout)
    assert result["kernel"] == "numba" and result["versions"]["numba"]
    for key in ("plant_us_per_step", "plant_ref_us_per_step"):
        assert math.isfinite(result[key]) and result[key] > 0, key
    assert (
        result["kernel_compile_s"] is None and "--no-compile" in result["notes"]["kernel_compile_s"]
    )
    assert result["cpu"] and result["python"].startswith("3.")


@pytest.mark.parametrize("args", [["--seconds", "-1"], ["--seconds", "nan"], ["--repeats", "0"]])
def test_bench_refuses_bad_options_with_one_line(args):
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "bench", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=root,
    )
    assert out.returncode == 2
    assert (
        out.stderr.startswith("dodeca-sitl: --seconds")
        and len(out.stderr.strip().splitlines()) == 1
    )
