"""The fixed-step integrator: one classic fourth-order Runge-Kutta step of
`dynamics.derivative_into`, the quaternion renormalised after it.

The inputs (ESC voltages, modes, wind, bus voltage) are held over the step. `rk4_step` is its
Python face on a state list (tests and analysis).
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.dynamics import derivative_into, work_for
from sitl.physics.jit import inner
from sitl.physics.layout import (
    N_STATE,
    W_K1,
    W_K2,
    W_K3,
    W_K4,
    W_NEW,
    W_STAGE,
    W_X,
    X_QUAT,
)
from sitl.physics.model import Model, StepInputs, model_const


@inner
def rk4_into(w: np.ndarray, c: np.ndarray, dt_s: float) -> None:
    """One RK4 step of dt_s (s) from the state at W_X into W_NEW, through the scratch rows
    W_K1..W_K4 and W_STAGE; the first stage's outputs (OUTPUT layout) are kept in W_OUT."""
    h = 0.5 * dt_s
    derivative_into(w, c, W_X, W_K1, True)  # its outputs kept: the sensors' truth (sense.py)
    for i in range(N_STATE):
        w[W_STAGE + i] = w[W_X + i] + h * w[W_K1 + i]
    derivative_into(w, c, W_STAGE, W_K2, False)
    for i in range(N_STATE):
        w[W_STAGE + i] = w[W_X + i] + h * w[W_K2 + i]
    derivative_into(w, c, W_STAGE, W_K3, False)
    for i in range(N_STATE):
        w[W_STAGE + i] = w[W_X + i] + dt_s * w[W_K3 + i]
    derivative_into(w, c, W_STAGE, W_K4, False)
    s = dt_s / 6.0
    for i in range(N_STATE):
        w[W_NEW + i] = w[W_X + i] + s * (
            w[W_K1 + i] + 2.0 * (w[W_K2 + i] + w[W_K3 + i]) + w[W_K4 + i]
        )
    qw, qx, qy, qz = (
        w[W_NEW + X_QUAT],
        w[W_NEW + X_QUAT + 1],
        w[W_NEW + X_QUAT + 2],
        w[W_NEW + X_QUAT + 3],
    )
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w[W_NEW + X_QUAT] = qw / n
    w[W_NEW + X_QUAT + 1] = qx / n
    w[W_NEW + X_QUAT + 2] = qy / n
    w[W_NEW + X_QUAT + 3] = qz / n


def rk4_step(
    x: list[float] | tuple[float, ...], u: StepInputs, m: Model, dt_s: float
) -> list[float]:
    """One RK4 step (`rk4_into`) of state x with inputs u held over dt_s (s)."""
    w = work_for(x, u)
    rk4_into(w, model_const(m), dt_s)
    return w[W_NEW : W_NEW + N_STATE].tolist()  # type: ignore[no-any-return]
