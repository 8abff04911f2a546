"""The sensors' part of the compiled physics tick: the truth they read, from the plant's work
array, then every sensor model's tick (`sitl.physics.sensors.tick.sensors_tick`).

The sensors' arrays live in the tail of the plant's work array (after the constants, from
`w[W_SENS_AT]`: truth, parameters, state, outputs, the next unread index of each random row as
int64 bit patterns, then the random blocks, `SensorBank.place`), so that the plant's compiled
calls (`step.tick`, `tick_n`, `tick_n_tap` and the fused loop that calls them) keep their one
array argument. `W_SENS_LEFT` counts the ticks the blocks still cover: the tick that uses the
last of them returns REFILL, and the caller refills the blocks (`Plant`) before the next tick,
so that the numbers each sensor sees depend only on its seed and the tick, however the ticks
are split into calls.
"""

from __future__ import annotations

import numpy as np

from sitl.physics.airframe import N_ROTORS
from sitl.physics.jit import inner
from sitl.physics.layout import (
    C_G,
    C_GEAR_H,
    O_CURRENT,
    O_RATE_ACC,
    O_SF,
    O_THRUST,
    REFILL,
    W_LANDED,
    W_OUT,
    W_SENS_AT,
    W_SENS_LEFT,
    W_SENS_WIDTH,
    W_TICK,
    W_X,
    X_MOTOR,
    X_POS,
    X_QUAT,
    X_RATES,
    X_VEL,
)
from sitl.physics.sensors.layout import (
    AT_FROM,
    N_STREAMS,
    P_DT_US,
    P_SIZE,
    RND_FROM,
    U_ALPHA,
    U_CURRENT,
    U_HAGL,
    U_POS,
    U_QUAT,
    U_RATES,
    U_SF,
    U_SIZE,
    U_SPEED,
    U_THRUST,
    U_TIME,
    U_VEL,
    Y_FROM,
)
from sitl.physics.sensors.tick import sensors_tick
from sitl.rotations import body_to_ned, dcm_of


@inner
def sense(w: np.ndarray, c: np.ndarray) -> int:
    """Write the truth at the end of the tick just integrated (the plant's tick W_TICK + 1),
    run every sensor's tick on it and count the blocks down: REFILL if they are used up.

    The specific force, angular acceleration, thrusts and currents are the outputs of the
    tick's first RK4 stage (`integrator.rk4_into` keeps them: the start of the tick, with the
    tick's ESC voltages, one tick, 1 ms, behind the attitude and rates); held by the ground,
    the specific force is the ground's reaction, -g along the body's third row, and the angular
    acceleration 0 (as `sample.sample` reports them)."""
    b = int(w[W_SENS_AT])
    u = w[b : b + U_SIZE]
    p = w[b + U_SIZE : b + U_SIZE + P_SIZE]
    z = w[b + U_SIZE + P_SIZE : b + Y_FROM]
    y = w[b + Y_FROM : b + AT_FROM]
    at = w[b + AT_FROM : b + RND_FROM].view(np.int64)
    width = int(w[W_SENS_WIDTH])
    rnd = w[b + RND_FROM : b + RND_FROM + N_STREAMS * width].reshape((N_STREAMS, width))
    u[U_TIME] = (w[W_TICK] + 1.0) * p[P_DT_US]
    qw, qx, qy, qz = w[W_X + X_QUAT], w[W_X + X_QUAT + 1], w[W_X + X_QUAT + 2], w[W_X + X_QUAT + 3]
    rot = dcm_of(qw, qx, qy, qz)
    u[U_VEL], u[U_VEL + 1], u[U_VEL + 2] = body_to_ned(
        rot, w[W_X + X_VEL], w[W_X + X_VEL + 1], w[W_X + X_VEL + 2]
    )
    o = W_OUT
    landed = w[W_LANDED] != 0.0
    g = c[C_G]
    for i in range(3):
        u[U_POS + i] = w[W_X + X_POS + i]
        u[U_RATES + i] = w[W_X + X_RATES + i]
        u[U_SF + i] = -g * rot[6 + i] if landed else w[o + O_SF + i]
        u[U_ALPHA + i] = 0.0 if landed else w[o + O_RATE_ACC + i]
    u[U_QUAT], u[U_QUAT + 1], u[U_QUAT + 2], u[U_QUAT + 3] = qw, qx, qy, qz
    for i in range(N_ROTORS):
        u[U_SPEED + i] = w[W_X + X_MOTOR + i]
        u[U_THRUST + i] = w[o + O_THRUST + i]
        u[U_CURRENT + i] = w[o + O_CURRENT + i]
    u[U_HAGL] = c[C_GEAR_H] - w[W_X + X_POS + 2]
    sensors_tick(u, p, z, y, rnd, at)
    left = w[W_SENS_LEFT] - 1.0
    w[W_SENS_LEFT] = left
    return REFILL if left <= 0.0 else 0
