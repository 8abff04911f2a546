"""`dodeca-sitl bench`: timings of the simulator, medians over repeats, with the machine named.

Figures (keys of the JSON object; a figure that cannot be measured is null, with the reason
under "notes"). Each figure measured more than once has its spread under "spread": half the
range of its repeats (max - min) / 2, in the figure's unit (points for a percentage). A figure
whose spread is larger than the figure itself is not printed: it is null, and its note says
that the run was too short (use a larger --seconds or --repeats). The defaults (60 simulated s
per run, 5 repeats) were chosen so that two benches in a row on a quiet machine agree within
5 % on the real-time factors and within 2 points on the percentages (README, Performance).

- plant_us_per_step: the plant alone (its compiled model), one `step_unchecked` call per
  physics tick as the runner steps it, hovering on trim (median microseconds per tick).
- sensors_us_per_tick: the five sensor models (IMU with vibration, GNSS, barometer,
  magnetometer, rangefinder), compiled, per physics tick, on a hovering vehicle's truth.
- estimator_us_per_tick: the error-state EKF, compiled, per autopilot tick (prediction every
  tick, the fusions as samples arrive), on a hovering vehicle's samples.
- plant_ref_us_per_step: the same model uncompiled (numba's NUMBA_DISABLE_JIT=1, in a child
  interpreter, over at most `UNCOMPILED_STEPS` ticks a run): the cost of the debugging and
  coverage path, reported without a target.
- kernel_compile_s / kernel_load_s: loading both compiled kernels (plant and autopilot) in a
  fresh interpreter with an empty numba cache (the first run on a machine: the two compile in
  parallel, `sitl.jitcache`) and with the warm one: how long a first run waits before it flies.
  fused_loop_ready_s: on that first run, until the fused steady-flight loop, compiled in the
  background after them, is loaded too (the vehicle flies step by step until then, with the
  same result). kernel_compile_cpu_s: the CPU seconds of all of that first run's compilation
  (every process; less sensitive to a loaded machine).
- full_loop_* and the real-time, latency, memory and log figures: `sitl.app.bench_loop`.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from sitl.machine import cpu_name
from sitl.params import Params, params_to_dict
from sitl.physics.plant import Kernel, Plant, default_kernel
from sitl.physics.trim import hover_trim

ROOT = Path(__file__).resolve().parents[2]  # the project root
DEFAULT_SECONDS = 60.0  # simulated seconds per full-loop run (README: two benches agree)
DEFAULT_REPEATS = 5
PLANT_SECONDS_MAX = 10.0  # the plant-alone figures need no more
UNCOMPILED_STEPS = 300  # ticks a run of the uncompiled plant (~0.3 ms a tick)


def spread(samples: list[float]) -> float:
    """Half the range of a figure's repeats (0 for one sample)."""
    return (max(samples) - min(samples)) / 2.0 if samples else 0.0


def settle(result: dict[str, Any], key: str, samples: list[float], notes: dict[str, str]) -> None:
    """Put a repeated figure's median in result[key] and its spread in result["spread"][key];
    a figure whose spread exceeds its own size is withheld (None) with a note instead."""
    if not samples:
        return
    median, half = statistics.median(samples), spread(samples)
    result.setdefault("spread", {})[key] = half
    if len(samples) > 1 and half > abs(median):
        result[key] = None
        notes[key] = (
            f"the run was too short: the spread over {len(samples)} repeats ({half:.3g}) is "
            f"larger than the figure ({median:.3g}); use a larger --seconds or --repeats"
        )
    else:
        result[key] = median


def plant_us_per_step(
    params: Params, kernel: Kernel, seconds: float, repeats: int = 5
) -> list[float]:
    """Wall microseconds per physics step, hovering on trim, one figure per run of `repeats`."""
    trim = hover_trim(params)
    steps = max(1, int(seconds * params.rates.physics_hz))
    cmd = list(trim.speed_rad_s)
    times = []
    for _ in range(repeats):
        plant = Plant(params, kernel=kernel)
        plant.reset(
            (0.0, 0.0, -10.0), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v
        )
        plant.step_unchecked(cmd)  # warm-up (and compilation, for a compiled kernel)
        step = plant.step_unchecked
        t0 = time.perf_counter()
        for _ in range(steps):
            step(cmd)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return times


def sensors_us_per_tick(params: Params, seconds: float, repeats: int = 5) -> list[float]:
    """Wall microseconds per physics tick of all five sensor models (compiled, `SensorBank.run`
    with its block refills), on a hovering vehicle's truth (rotors at hover speed and thrust,
    so the vibration model runs), one figure per run of `repeats`."""
    import numpy as np

    from sitl.physics.sensors.bank import SensorBank

    trim = hover_trim(params)
    ticks = max(1, int(seconds * params.rates.physics_hz))
    thrust = params.vehicle.mass_kg * 9.80665 / len(trim.speed_rad_s)
    times = []
    for k in range(repeats):
        bank = SensorBank.from_seed(
            params.sensors,
            np.random.SeedSequence(k),
            physics_hz=params.rates.physics_hz,
            home_alt_m=params.home.alt_m,
        )
        bank.set_truth(
            time_us=0,
            pos_ned_m=(0.0, 0.0, -10.0),
            rotor_speed_rad_s=trim.speed_rad_s,
            rotor_thrust_n=[thrust] * len(trim.speed_rad_s),
            motor_current_a=[20.0] * len(trim.speed_rad_s),
            height_agl_m=11.05,
        )
        bank.run(10)  # warm-up (and compilation)
        t0 = time.perf_counter()
        bank.run(ticks)
        times.append((time.perf_counter() - t0) / ticks * 1e6)
    return times


def estimator_us_per_tick(seconds: float, repeats: int = 5) -> list[float]:
    """Wall microseconds per autopilot tick of the estimator (compiled: predict and the
    fusions as they arrive, `sitl.autopilot.estimator_view.measure_us_per_tick`)."""
    from sitl.autopilot.estimator_view import measure_us_per_tick

    measure_us_per_tick(0.1, 1)  # warm-up (and compilation)
    return [measure_us_per_tick(seconds, 1) for _ in range(repeats)]


_UNCOMPILED_CHILD = """import json, sys
from sitl.app.bench import plant_us_per_step
from sitl.params import params_from_dict
from sitl.physics.plant import default_kernel
a = json.loads(sys.stdin.read())
print(json.dumps(plant_us_per_step(params_from_dict(a["params"]), default_kernel(),
                                   a["seconds"], a["repeats"])))
"""


def plant_uncompiled_us_per_step(
    params: Params, seconds: float, repeats: int
) -> list[float] | None:
    """`plant_us_per_step` of the same model run uncompiled (NUMBA_DISABLE_JIT=1) in a child
    interpreter, over at most UNCOMPILED_STEPS ticks a run; None if the child fails."""
    seconds = min(seconds, UNCOMPILED_STEPS / params.rates.physics_hz)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    arg = {"params": params_to_dict(params), "seconds": seconds, "repeats": repeats}
    out = subprocess.run(
        [sys.executable, "-c", _UNCOMPILED_CHILD],
        input=json.dumps(arg),
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,
        check=False,
    )
    if out.returncode != 0:
        return None
    return [float(v) for v in json.loads(out.stdout.strip().splitlines()[-1])]


def kernel_import_s(cold: bool) -> tuple[float, float, float] | None:
    """(wall, wall until the fused loop is loaded too, CPU) seconds to load both compiled
    kernels (plant and autopilot, as a first run does: `sitl.jitcache.load_kernels`) in a fresh
    interpreter: with an empty numba cache (cold: the first run's compilation, CPU counting
    every process) or with the normal, warm one."""
    code = (
        "import time; t = time.perf_counter(); from sitl import jitcache; "
        "jitcache.load_kernels(); print(time.perf_counter() - t); "
        "jitcache.fused_loop(wait=True); print(time.perf_counter() - t)"
    )
    env = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="dodeca-numba-cache-") as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=300,
            check=False,
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        return None
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    wall, fused = (float(v) for v in out.stdout.split()[-2:])
    return wall, fused, cpu


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine_info() -> dict[str, Any]:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "cpu": cpu_name(),
        "cpus": os.cpu_count(),
        "load_avg_1m": round(load[0], 2),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "versions": {
            d: _version(d) for d in ("numpy", "scipy", "numba", "llvmlite", "pymavlink", "mcap")
        },
    }


def run_bench(
    params: Params, seconds: float, repeats: int = 5, loop: bool = True, compile_times: bool = True
) -> dict[str, Any]:
    """Every figure, as one JSON-ready dict; `loop=False` times the plant alone, and
    `compile_times=False` skips the kernel's compile and load times (fresh interpreters)."""
    kernel = default_kernel()
    result: dict[str, Any] = dict(machine_info())
    result["repeats"] = repeats
    result["seconds"] = seconds
    result["kernel"] = kernel.name
    notes: dict[str, str] = {}
    result["spread"] = {}
    plant_s = min(seconds, PLANT_SECONDS_MAX)
    result["plant_sim_s"] = plant_s
    settle(result, "plant_us_per_step", plant_us_per_step(params, kernel, plant_s, repeats), notes)
    settle(result, "sensors_us_per_tick", sensors_us_per_tick(params, plant_s, repeats), notes)
    settle(result, "estimator_us_per_tick", estimator_us_per_tick(plant_s, repeats), notes)
    uncompiled = plant_uncompiled_us_per_step(params, plant_s, repeats)
    if uncompiled is None:
        result["plant_ref_us_per_step"] = None
        notes["plant_ref_us_per_step"] = "the uncompiled plant failed in a child interpreter"
    else:
        settle(result, "plant_ref_us_per_step", uncompiled, notes)
    keys = ("kernel_compile_s", "fused_loop_ready_s", "kernel_compile_cpu_s", "kernel_load_s")
    result.update({k: None for k in keys})
    if not compile_times:
        notes.update({k: "not measured (--no-compile)" for k in keys})
    else:
        cold, warm = kernel_import_s(cold=True), kernel_import_s(cold=False)
        if cold is not None and warm is not None:
            (
                result["kernel_compile_s"],
                result["fused_loop_ready_s"],
                result["kernel_compile_cpu_s"],
            ) = cold
            result["kernel_load_s"] = warm[0]
        else:
            notes.update(
                {k: "loading the compiled kernels failed in a fresh interpreter" for k in keys}
            )
    if loop:
        from sitl.app.bench_loop import loop_figures

        figures, loop_notes, samples = loop_figures(params, seconds, repeats)
        result.update(figures)
        notes.update(loop_notes)
        for key, values in samples.items():
            settle(result, key, values, notes)
    result["load_avg_1m_end"] = round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None
    result["notes"] = notes
    return result
