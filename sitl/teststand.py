"""A motor and rotor on a test stand: the speed-loop step of the plant issue and `step-response`.

The whole plant is used, held on the ground (the stand), with one rotor driven and the others
still: motor, rotor load, ESC and battery are exactly those of flight.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .airframe import N_ROTORS
from .params import EscGains, Params
from .plant import Plant
from .stepinfo import StepFigures, step_figures
from .trim import hover_trim


@dataclass(frozen=True, slots=True)
class MotorStep:
    figures: StepFigures
    t_s: tuple[float, ...]
    speed_rad_s: tuple[float, ...]
    start_rad_s: float
    target_rad_s: float


def with_esc_gains(params: Params, gain_set: str) -> Params:
    return replace(params, esc=replace(params.esc, gain_set=gain_set))


def with_custom_esc_gains(params: Params, gains: EscGains) -> Params:
    table = dict(params.esc.gains)
    table["custom"] = gains
    return replace(params, esc=replace(params.esc, gains=table, gain_set="custom"))


def motor_step(params: Params, rotor: int = 1, step_fraction: float = 0.10, duration_s: float = 6.0) -> MotorStep:
    """Step rotor `rotor` (1..12) from its hover-trim speed by `step_fraction`, on the stand."""
    trim = hover_trim(params)
    i = rotor - 1
    w0 = trim.speed_rad_s[i]
    w1 = w0 * (1.0 + step_fraction)
    plant = Plant(params)
    speeds = [0.0] * N_ROTORS
    volts = [0.0] * N_ROTORS
    speeds[i] = w0
    volts[i] = trim.voltage_v[i]
    plant.reset((0.0, 0.0, 0.0), motor_speed_rad_s=tuple(speeds), motor_voltage_v=tuple(volts))
    cmd = [0.0] * N_ROTORS
    cmd[i] = w1
    n = int(duration_s * params.rates.physics_hz)
    ts, ws = [0.0], [w0]
    for k in range(n):
        plant.step_unchecked(cmd)
        ts.append((k + 1) * plant.dt_s)
        ws.append(plant.x[13 + i])
    return MotorStep(step_figures(ts, ws, w0, w1), tuple(ts), tuple(ws), w0, w1)
