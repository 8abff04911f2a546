"""What one autopilot tick costs: the figure the performance issue tracks.

    python3 -c "from sitl.app.autopilot_bench import tick_cost_us; print(tick_cost_us())"

Flies a GUIDED move from hover (position, velocity, attitude, rate loops and the allocator all
working) and times only the autopilot's part of each 250 Hz tick (the plant is stepped outside
the timing). Returns the median and the mean in microseconds.
"""

from __future__ import annotations

import statistics
import time

from sitl.inputs import GuidedTarget
from sitl.params import Params, load_params


def tick_cost_us(params: Params | None = None, seconds: float = 20.0) -> dict[str, float]:
    from sitl.vehicle.facade import Vehicle

    p = params if params is not None else load_params()
    v = Vehicle(p)
    v.start_hover(10.0)
    v.handle(GuidedTarget(pos_ned_m=(30.0, 10.0, -12.0)))
    ticks_att = p.rates.ticks(p.rates.autopilot_hz)
    ticks_pos = p.rates.ticks(p.rates.position_hz)
    plant = v.plant
    times: list[float] = []
    clock = time.perf_counter
    for _ in range(int(seconds * p.rates.physics_hz)):
        tick = plant.tick
        if tick % ticks_att == 0:
            t0 = clock()
            v._autopilot(tick % ticks_pos == 0)
            times.append(clock() - t0)
        plant.step_unchecked(v._cmd)
    return {
        "median_us": statistics.median(times) * 1e6,
        "mean_us": statistics.mean(times) * 1e6,
        "ticks": float(len(times)),
    }
