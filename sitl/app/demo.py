"""A short headless flight without an autopilot: an open-loop vertical hop on trim speeds.

The vehicle is symmetric, so equal speeds on each ring keep it level: spin up 4 % above hover
trim for 4 s, hold trim, then 4 % below until touchdown. Used by `dodeca-sitl demo`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sitl.params import Params
from sitl.physics.layout import X_CHARGE, X_POS
from sitl.physics.plant import Plant
from sitl.physics.trim import hover_trim


@dataclass(frozen=True, slots=True)
class DemoResult:
    max_altitude_m: float
    flight_time_s: float
    touchdown_speed_m_s: float
    hard_landing: bool
    battery_used_ah: float
    samples: tuple[tuple[float, float, float], ...]  # (time s, altitude m, climb m/s)


def hop(params: Params, report: Callable[[str], None] | None = None) -> DemoResult:
    plant = Plant(params)
    trim = hover_trim(params)
    up = [w * 1.04 for w in trim.speed_rad_s]
    down = [w * 0.96 for w in trim.speed_rad_s]
    hold = list(trim.speed_rad_s)
    ticks_per_s = params.rates.physics_hz
    samples = []
    max_alt = 0.0
    t_liftoff = t_touch = None
    touchdown = 0.0
    hard = False
    for tick in range(40 * ticks_per_s):
        t = tick / ticks_per_s
        cmd = up if t < 4.0 else hold if t < 7.0 else down
        plant.step_unchecked(cmd)
        for ev in plant.drain_events():
            if ev.kind == "liftoff" and t_liftoff is None:
                t_liftoff = ev.time_us * 1e-6
            elif ev.kind == "touchdown" and t_liftoff is not None:
                t_touch = ev.time_us * 1e-6
                touchdown = ev.value
            elif ev.kind == "hard_landing":
                hard = True
        alt = -plant.x[X_POS + 2]
        max_alt = max(max_alt, alt)
        if tick % (ticks_per_s // 2) == 0:
            s = plant.state()
            samples.append((t, -s.pos_ned_m[2], -s.vel_ned_m_s[2]))
            if report is not None:
                report(
                    f"t={t:5.1f} s  altitude {-s.pos_ned_m[2]:6.2f} m  climb {-s.vel_ned_m_s[2]:+5.2f} m/s  "
                    f"battery {s.battery_v:5.1f} V {s.battery_a:6.0f} A"
                )
        if t_touch is not None:
            break
    flight = (t_touch - t_liftoff) if (t_touch is not None and t_liftoff is not None) else 0.0
    return DemoResult(max_alt, flight, touchdown, hard, plant.x[X_CHARGE], tuple(samples))
