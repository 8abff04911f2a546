"""The plant's sample: every float of a `PlantState` from one compiled call (SAMPLE layout),
and the recorder's rows made of it (`log_row`, and `tap_write` for the log tap the compiled tick
loop fills, TAP layout).

The sample evaluates the dynamics once at the current state with the inputs held over the last
tick (for the thrusts, currents and accelerations). Landed, the CG does not accelerate and the
accelerometer reads -g along the body's vertical; airborne, d/dt(R v) = R (v' + w x v).
"""

from __future__ import annotations

import numba
import numpy as np

from sitl.physics.airframe import N_ROTORS
from sitl.physics.battery import soc_of
from sitl.physics.dynamics import derivative_into
from sitl.physics.jit import ARR, F64, inner, jit
from sitl.physics.layout import (
    C_G,
    O_ACCEL,
    O_CURRENT,
    O_SF,
    O_THRUST,
    S_ACCEL,
    S_BUS_A,
    S_BUS_V,
    S_CHARGE,
    S_CURRENT,
    S_EULER,
    S_POS,
    S_QUAT,
    S_RATES,
    S_SF,
    S_SIZE,
    S_SOC,
    S_SPEED,
    S_THRUST,
    S_VEL_FRD,
    S_VEL_NED,
    S_VOLTS,
    T_CAP,
    T_COUNT,
    T_DT_US,
    T_LAST_MODE,
    T_MODE,
    T_MODE_ROW,
    T_NSRC,
    T_ROWS,
    T_WIDTH,
    W_BUS_A,
    W_BUS_V,
    W_DIGEST,
    W_K1,
    W_LANDED,
    W_OUT,
    W_SAMPLE,
    W_SIZE,
    W_TICK,
    W_VOLTS,
    W_X,
    X_CHARGE,
    X_QUAT,
    X_RATES,
    X_VEL,
)
from sitl.rotations import body_to_ned, dcm_of, euler_of


@jit(numba.int64(ARR, F64))
def sample(w: np.ndarray, landed: float) -> int:
    """Every float of a PlantState into W_SAMPLE (SAMPLE layout), with `landed` (1.0 / 0.0)
    the plant's landed flag. Returns 0."""
    c = w[W_SIZE:]
    derivative_into(w, c, W_X, W_K1, True)
    s = W_SAMPLE
    o = W_OUT
    vu, vv, vw = w[W_X + X_VEL], w[W_X + X_VEL + 1], w[W_X + X_VEL + 2]
    qw, qx, qy, qz = w[W_X + X_QUAT], w[W_X + X_QUAT + 1], w[W_X + X_QUAT + 2], w[W_X + X_QUAT + 3]
    p, q, r = w[W_X + X_RATES], w[W_X + X_RATES + 1], w[W_X + X_RATES + 2]
    rot = dcm_of(qw, qx, qy, qz)
    r20, r21, r22 = rot[6], rot[7], rot[8]
    for i in range(3):
        w[s + S_POS + i] = w[W_X + i]
        w[s + S_VEL_FRD + i] = w[W_X + 3 + i]
        w[s + S_RATES + i] = w[W_X + 10 + i]
    for i in range(4):
        w[s + S_QUAT + i] = w[W_X + 6 + i]
    w[s + S_VEL_NED], w[s + S_VEL_NED + 1], w[s + S_VEL_NED + 2] = body_to_ned(rot, vu, vv, vw)
    if landed != 0.0:
        g = c[C_G]
        w[s + S_ACCEL] = 0.0
        w[s + S_ACCEL + 1] = 0.0
        w[s + S_ACCEL + 2] = 0.0
        w[s + S_SF] = -g * r20
        w[s + S_SF + 1] = -g * r21
        w[s + S_SF + 2] = -g * r22
    else:
        a0 = w[o + O_ACCEL] + q * vw - r * vv
        a1 = w[o + O_ACCEL + 1] + r * vu - p * vw
        a2 = w[o + O_ACCEL + 2] + p * vv - q * vu
        w[s + S_ACCEL], w[s + S_ACCEL + 1], w[s + S_ACCEL + 2] = body_to_ned(rot, a0, a1, a2)
        for i in range(3):
            w[s + S_SF + i] = w[o + O_SF + i]
    roll, pitch, yaw = euler_of(qw, qx, qy, qz)
    w[s + S_EULER] = roll
    w[s + S_EULER + 1] = pitch
    w[s + S_EULER + 2] = yaw
    for i in range(N_ROTORS):
        w[s + S_SPEED + i] = w[W_X + 13 + i]
        w[s + S_CURRENT + i] = w[o + O_CURRENT + i]
        w[s + S_VOLTS + i] = w[W_VOLTS + i]
        w[s + S_THRUST + i] = w[o + O_THRUST + i]
    w[s + S_BUS_V] = w[W_BUS_V]
    w[s + S_BUS_A] = w[W_BUS_A]
    charge = w[W_X + X_CHARGE]
    w[s + S_SOC] = soc_of(c, charge)
    w[s + S_CHARGE] = charge
    return 0


@jit(numba.int64(ARR, F64, ARR, numba.int64, numba.float64[:, ::1], numba.int64, F64, F64, F64))
def log_row(
    w: np.ndarray,
    landed: float,
    src: np.ndarray,
    n_src: int,
    out: np.ndarray,
    k: int,
    a: float,
    b: float,
    c: float,
) -> int:
    """A recorder's sample in one call: `sample` (the SAMPLE floats), copied to out[k, :S_SIZE],
    then src[:n_src] (the compiled autopilot's state array: setpoints, commands), then a, b, c
    (the caller's: time, mode, arming) and `landed`. Returns 0."""
    sample(w, landed)
    for i in range(S_SIZE):
        out[k, i] = w[W_SAMPLE + i]
    for i in range(n_src):
        out[k, S_SIZE + i] = src[i]
    j = S_SIZE + n_src
    out[k, j] = a
    out[k, j + 1] = b
    out[k, j + 2] = c
    out[k, j + 3] = landed
    return 0


@inner
def tap_write(w: np.ndarray, tap: np.ndarray, src: np.ndarray) -> bool:
    """One row (TAP layout, layout.py) at the end of the tap; True once the tap is full (a
    full tap takes no row: nothing is written past its end). The row's mode and arming are the
    autopilot's, read from src: the recorder's tap is the one place the plant's loop carries
    them, so that a row costs no call back to Python."""
    k = int(tap[T_COUNT])
    if k >= int(tap[T_CAP]):
        return True
    landed = w[W_LANDED]
    sample(w, landed)
    o = T_ROWS + k * int(tap[T_WIDTH])
    for i in range(S_SIZE):
        tap[o + i] = w[W_SAMPLE + i]
    o += S_SIZE
    n = int(tap[T_NSRC])
    for i in range(n):
        tap[o + i] = src[i]
    o += n
    m = int(tap[T_MODE])
    tap[o] = w[W_TICK] * tap[T_DT_US]
    if src[m] != tap[T_LAST_MODE]:
        tap[T_LAST_MODE] = src[m]
        if tap[T_MODE_ROW] < 0.0:
            tap[T_MODE_ROW] = k
    tap[o + 1] = src[m]
    tap[o + 2] = src[m + 1]
    tap[o + 3] = landed
    tap[o + 4] = w[W_DIGEST]  # the bit pattern as it lies (a float64 view of the uint64)
    tap[T_COUNT] = k + 1
    return k + 1 >= int(tap[T_CAP])  # type: ignore[no-any-return]
