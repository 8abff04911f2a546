"""Motors (eq. 25) and their ESC speed loops (eq. 26).

- Motor with its propeller load: J w' = K i - b w - Q(w). The winding's L/R = 1.7 ms is shorter
  than two 1 ms steps, so the current is quasi-static, i = (V - K w)/R, clipped to
  +-current_limit (regenerative braking allowed). FREEWHEEL: i = 0 (spin-down on drag and
  friction). STUCK: w' = 0, the motor supplies whatever torque that takes. The drive torque's
  reaction acts on the body about z (dynamics.derivative_into).
- ESC (eq. 26 form), one per rotor at the physics rate: V = Kp e + Ki integral(e) dt - Kd dw/dt,
  e = w_cmd - w (derivative on measurement, so a speed step does not kick the voltage). The
  ESC limits its current by limiting its voltage to K w +- R I_lim (it knows the speed it
  commutates at) and to [0, V_bus]; the integrator stops while the output is held at a limit
  in the direction of the error (conditional integration), so a current-limited spin-up does
  not wind it up. A COMMAND_SCALE failure scales the command it sees (ArduPilot's
  SIM_ENGINE_MUL). Its output is held over the tick (zero-order hold).
"""

from __future__ import annotations

import numpy as np

from sitl.physics.airframe import N_ROTORS
from sitl.physics.jit import hot
from sitl.physics.layout import (
    C_DT,
    C_ILIM,
    C_KD_DT,
    C_KI,
    C_KP,
    C_MB,
    C_MK,
    C_MR,
    DRIVE,
    FREEWHEEL,
    W_CMD_SCALE,
    W_CUTOFF,
    W_INTEG,
    W_LAST_W,
    W_VOLTS,
    W_X,
    X_MOTOR,
)


@hot
def motor_constants(c: np.ndarray) -> tuple[float, float, float, float]:
    """(K, R, b, I_lim) for `motor`, read once an evaluation (see rotors.rotor_constants)."""
    return c[C_MK], c[C_MR], c[C_MB], c[C_ILIM]


@hot
def motor(
    k: tuple[float, float, float, float], mode: float, v: float, w: float, q_load: float
) -> tuple[float, float, float]:
    """(current A, drive torque N m, electrical power W) of a motor at speed w (rad/s) with
    terminal voltage v (V) and propeller drag torque q_load (N m), in rotor `mode`; k from
    `motor_constants`."""
    mk, mr, mb, ilim = k
    if mode == DRIVE:
        i = (v - mk * w) / mr
        i = ilim if i > ilim else (-ilim if i < -ilim else i)
        return i, mk * i - mb * w, v * i
    if mode == FREEWHEEL:
        return 0.0, -mb * w, 0.0
    i = (q_load + mb * w) / mk  # STUCK: tau = Q, w' = 0
    return i, q_load, (mk * w + mr * i) * i


@hot
def esc_loops(w: np.ndarray, c: np.ndarray, cmd: tuple[float, ...], bus_v: float) -> None:
    """The 12 speed loops for commands `cmd` (rad/s) at the measured speeds of the state in w:
    their output voltages into W_VOLTS (nothing once the pack is cut off), integrators into
    W_INTEG, the speeds into W_LAST_W."""
    kp, ki, kd_dt, dt = c[C_KP], c[C_KI], c[C_KD_DT], c[C_DT]
    mk, ri = c[C_MK], c[C_MR] * c[C_ILIM]
    cut = w[W_CUTOFF] != 0.0
    for i in range(N_ROTORS):
        wi = w[W_X + X_MOTOR + i]
        if cut:  # nothing to drive with
            w[W_VOLTS + i] = 0.0
            w[W_LAST_W + i] = wi
            continue
        acc = w[W_INTEG + i]
        e = cmd[i] * w[W_CMD_SCALE + i] - wi
        v = kp * e + ki * acc - kd_dt * (wi - w[W_LAST_W + i])
        kw = mk * wi
        hi = kw + ri
        if hi > bus_v:
            hi = bus_v
        lo = kw - ri
        if v > hi:
            v = hi
            if e < 0.0:
                w[W_INTEG + i] = acc + e * dt
        elif v < lo or v < 0.0:
            v = lo if lo > 0.0 else 0.0
            if e > 0.0:
                w[W_INTEG + i] = acc + e * dt
        else:
            w[W_INTEG + i] = acc + e * dt
        w[W_VOLTS + i] = v
        w[W_LAST_W + i] = wi
