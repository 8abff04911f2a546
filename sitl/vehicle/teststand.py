"""A motor and rotor on a test stand: the speed-loop step of the plant issue and `step-response`.

The whole plant is used, held on the ground (the stand), with one rotor driven and the others
still: motor, rotor load, ESC and battery are exactly those of flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from sitl.params import EscGains, Params
from sitl.physics.airframe import N_ROTORS
from sitl.physics.layout import X_MOTOR
from sitl.physics.plant import Plant
from sitl.physics.trim import hover_trim
from sitl.vehicle.stepinfo import StepFigures, step_figures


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


def motor_step(
    params: Params, rotor: int = 1, step_fraction: float = 0.10, duration_s: float = 6.0
) -> MotorStep:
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
        ws.append(plant.x[X_MOTOR + i])
    return MotorStep(step_figures(ts, ws, w0, w1), tuple(ts), tuple(ws), w0, w1)


# --- closed-loop steps of the autopilot (issue 3, item 10) ---------------------------------

#: Each axis: (step size in degrees or metres, record length s, settling limit s, overshoot limit %)
AXIS_STEPS: dict[str, tuple[float, float, float, float]] = {
    "roll": (5.0, 6.0, 2.0, 1.0),
    "pitch": (5.0, 6.0, 2.0, 1.0),
    "yaw": (10.0, 6.0, 3.0, 1.0),
    "altitude": (1.0, 10.0, 4.0, 2.0),
}
#: The paper's motor criterion (settling < 2 s, overshoot <= 1 %, steady-state error < 1 %) and,
#: for the default ESC gains, settling < 0.3 s.
MOTOR_SETTLING_S = {"paper": 2.0, "default": 0.3}
SSE_LIMIT_PCT = 1.0


@dataclass(frozen=True, slots=True)
class AxisStep:
    axis: str
    figures: StepFigures
    passed: bool
    t_s: tuple[float, ...]
    response: tuple[float, ...]  # deg for angles, m for altitude
    setpoint: tuple[float, ...]  # the shaped setpoint, same units
    start: float
    target: float


def with_gain_set(params: Params, gains: str, esc: bool = False) -> Params:
    """The autopilot's gains switched to the named set ("default" or "paper"); with esc, the ESC
    speed loops too. (The paper's printed ESC gains leave a 66 % steady-state speed error on this
    motor: with them the vehicle cannot hold hover, so the attitude and altitude steps of the
    paper's gain set run on the default ESC loop; only the motor step uses the paper's ESC gains.)
    """
    p = with_esc_gains(params, gains) if esc else params
    return replace(p, autopilot=replace(p.autopilot, gain_set=gains))


def axis_step(params: Params, axis: str, alt_m: float = 10.0) -> AxisStep:
    """A step on one axis from hover trim at alt_m, on the full nonlinear plant, on truth.

    roll / pitch / yaw: the attitude loop closed on a step of its Euler angle target, altitude
    held, the horizontal position loop open (the vehicle accelerates away). altitude: a step of
    the altitude target with attitude held level. The setpoint is shaped by the autopilot's input
    shaping (ATC_INPUT_TC and ATC_ACCEL_*_MAX for angles, PSC_POSZ_P and PSC_ACCZ_MAX for
    altitude); times run from the step command.
    """
    from sitl.autopilot.control import XyMode, YawMode, ZMode
    from sitl.vehicle.facade import Vehicle

    if axis not in AXIS_STEPS:
        raise ValueError(f"axis {axis!r}: expected one of {sorted(AXIS_STEPS)}")
    size, duration, settle_lim, over_lim = AXIS_STEPS[axis]
    v = Vehicle(params)
    v.start_hover(alt_m)
    v.hold_setpoints = True
    c = v.cascade
    c.xy_mode, c.z_mode, c.yaw_mode = XyMode.ANGLE, ZMode.ALTITUDE, YawMode.ANGLE
    c.roll_cmd = c.pitch_cmd = c.yaw_cmd = 0.0
    c.alt_cmd = alt_m
    rad = math.pi / 180.0
    if axis == "roll":
        c.roll_cmd = size * rad
    elif axis == "pitch":
        c.pitch_cmd = size * rad
    elif axis == "yaw":
        c.yaw_cmd = size * rad
    else:
        c.alt_cmd = alt_m + size
    start = alt_m if axis == "altitude" else 0.0
    target = start + size
    n = int(duration * params.rates.physics_hz)
    i_axis = ("roll", "pitch", "yaw").index(axis) if axis != "altitude" else -1
    ts, ys, ss = [], [], []
    for k in range(n):
        v.step()
        # the response measured on the plant's true state (the autopilot may fly on the estimate)
        st = v.plant.state()
        ts.append((k + 1) / params.rates.physics_hz)
        if axis == "altitude":
            ys.append(-st.pos_ned_m[2])
            ss.append(c.ref_z.x)
        else:
            ys.append(st.euler_rad[i_axis] / rad)
            ss.append({"roll": c.ref_roll, "pitch": c.ref_pitch, "yaw": c.ref_yaw}[axis].x / rad)
    fig = step_figures(ts, ys, start, target)
    ok = fig.meets(settle_lim, over_lim, SSE_LIMIT_PCT)
    return AxisStep(axis, fig, ok, tuple(ts), tuple(ys), tuple(ss), start, target)


def motor_axis(params: Params, gains: str) -> tuple[MotorStep, bool]:
    """The motor step of `step-response` with its PASS/FAIL."""
    m = motor_step(params)
    ok = m.figures.meets(2.0, 1.0, SSE_LIMIT_PCT) and m.figures.settling_s < MOTOR_SETTLING_S.get(
        gains, 2.0
    )
    return m, ok
