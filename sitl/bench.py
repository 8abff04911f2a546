"""`dodeca-sitl bench`: timings of the simulator, medians over repeats, with the machine named.

Figures (keys of the JSON object): plant_us_per_step (the default kernel, one call per physics
tick as the runner steps it), plant_ref_us_per_step (the pure-Python reference). Later parts add
their own keys.
"""

from __future__ import annotations

import platform
import statistics
import sys
import time
from typing import Any

from .params import Params
from .plant import Kernel, Plant, PythonKernel
from .trim import hover_trim


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def plant_us_per_step(params: Params, kernel: Kernel, seconds: float, repeats: int = 5) -> float:
    """Median wall microseconds per physics step, hovering on trim, over `repeats` runs."""
    trim = hover_trim(params)
    steps = max(1, int(seconds * params.rates.physics_hz))
    cmd = list(trim.speed_rad_s)
    times = []
    for _ in range(repeats):
        plant = Plant(params, kernel=kernel)
        plant.reset((0.0, 0.0, -10.0), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
        plant.step_unchecked(cmd)  # warm-up (and compilation, for a compiled kernel)
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step_unchecked(cmd)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(times)


def machine_info() -> dict[str, Any]:
    import numpy
    import scipy

    return {
        "cpu": cpu_name(),
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "platform": platform.platform(),
    }


def run_bench(params: Params, seconds: float, repeats: int = 5) -> dict[str, Any]:
    ref = plant_us_per_step(params, PythonKernel(), seconds, repeats)
    result: dict[str, Any] = dict(machine_info())
    result["repeats"] = repeats
    result["seconds"] = seconds
    result["kernel"] = PythonKernel.name
    result["plant_us_per_step"] = ref
    result["plant_ref_us_per_step"] = ref
    return result
