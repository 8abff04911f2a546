"""The sensors' compiled entry points: one physics tick of every sensor, n ticks on a fixed
truth, and how many ticks the random blocks still cover.

Arrays (sitl/physics/sensors/layout.py): u the truth (TRUTH), p the parameters (PARAMS), z the
state (STATE), y the outputs (OUTPUT), rnd the random blocks (N_STREAMS rows of standard
normals, row s read by sensor s from at[s] on, rows IMU_FAULT_STREAM and IMU_BIAS_STREAM by the IMU's fault noise and biases),
at (N_STREAMS int64) the next unread index of
each row. Sensor s samples on the ticks k = time_us / dt_us that its period (ticks) divides;
the IMU on every tick. Nothing here allocates: `SensorBank` refills the blocks between calls.
"""

from __future__ import annotations

import numpy as np

from sitl.physics.jit import jit
from sitl.physics.sensors.baro import baro_tick
from sitl.physics.sensors.gnss import gnss_record, gnss_tick
from sitl.physics.sensors.imu import imu_tick
from sitl.physics.sensors.layout import (
    DRAWS,
    N_SENSORS,
    N_STREAMS,
    P_BARO_PERIOD,
    P_BIAS_PERIOD,
    P_DT_US,
    P_GNSS_PERIOD,
    P_MAG_PERIOD,
    P_RNG_PERIOD,
    U_QUAT,
    U_TIME,
    Y_NEW,
    Z_STARTED,
    Sensor,
)
from sitl.physics.sensors.magnetometer import mag_tick
from sitl.physics.sensors.rangefinder import rangefinder_tick
from sitl.rotations import dcm_of

_SIG = "(float64[::1], float64[::1], float64[::1], float64[::1], float64[:, ::1], int64[::1])"
_D0, _D1, _D2, _D3, _D4, _D5, _D6 = DRAWS
_BIT_GNSS, _BIT_BARO, _BIT_MAG, _BIT_RANGEFINDER = (
    1 << int(s) for s in (Sensor.GNSS, Sensor.BARO, Sensor.MAG, Sensor.RANGEFINDER)
)


@jit("int64" + _SIG)
def sensors_tick(
    u: np.ndarray, p: np.ndarray, z: np.ndarray, y: np.ndarray, rnd: np.ndarray, at: np.ndarray
) -> int:
    """Every sensor's part of the physics tick that ends at u[U_TIME] (us). Returns a mask of
    the sensors that sampled (bit s for Sensor s); y's `new` flags say the same."""
    k = int(u[U_TIME] / p[P_DT_US] + 0.5)
    for s in range(N_SENSORS):
        y[Y_NEW + s] = 0.0
    gnss_record(u, z, k, z[Z_STARTED] == 0.0)
    mask = 1 if imu_tick(u, p, z, y, rnd, at, k) else 0
    z[Z_STARTED] = 1.0
    if gnss_tick(u, p, z, y, rnd, at, k):
        mask |= _BIT_GNSS
    if baro_tick(u, p, z, y, rnd, at, k):
        mask |= _BIT_BARO
    mag_due = k % int(p[P_MAG_PERIOD]) == 0
    if mag_due or k % int(p[P_RNG_PERIOD]) == 0:
        r = dcm_of(u[U_QUAT], u[U_QUAT + 1], u[U_QUAT + 2], u[U_QUAT + 3])
        if mag_due and mag_tick(u, p, z, y, rnd, at, k, r):
            mask |= _BIT_MAG
        if rangefinder_tick(u, p, y, rnd, at, k, r):
            mask |= _BIT_RANGEFINDER
    return mask


@jit("int64(int64, " + _SIG[1:])
def sensors_run(
    n: int,
    u: np.ndarray,
    p: np.ndarray,
    z: np.ndarray,
    y: np.ndarray,
    rnd: np.ndarray,
    at: np.ndarray,
) -> int:
    """`n` ticks on the truth `u` held fixed but for its time, advanced by dt before each
    tick. Returns the mask of the sensors that sampled in any of them."""
    mask = 0
    for _ in range(n):
        u[U_TIME] += p[P_DT_US]
        mask |= sensors_tick(u, p, z, y, rnd, at)
    return mask


@jit("int64(float64[::1], float64[:, ::1], int64[::1], float64)")
def ticks_until_refill(p: np.ndarray, rnd: np.ndarray, at: np.ndarray, next_time_us: float) -> int:
    """How many ticks, the first ending at `next_time_us`, the blocks' unread normals cover:
    run at most that many before the next refill."""
    k1 = int(next_time_us / p[P_DT_US] + 0.5)
    width = rnd.shape[1]
    best = -1
    for s in range(N_STREAMS):
        d = _D0 if s == 0 else (_D1 if s == 1 else (_D2 if s == 2 else (_D3 if s == 3 else _D4)))
        if s == 5:
            d = _D5  # the IMU's fault stream: taken as read every tick
        elif s == 6:
            d = _D6
        period = 1
        if s == 1:
            period = int(p[P_GNSS_PERIOD])
        elif s == 2:
            period = int(p[P_BARO_PERIOD])
        elif s == 3:
            period = int(p[P_MAG_PERIOD])
        elif s == 4:
            period = int(p[P_RNG_PERIOD])
        elif s == 6:
            period = int(p[P_BIAS_PERIOD])
        left = ((width // d) * d - at[s]) // d  # whole samples left in the row
        m = ((k1 - 1) // period + left + 1) * period - k1
        if best < 0 or m < best:
            best = m
    return max(best, 0)
