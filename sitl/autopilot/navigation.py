"""The estimator's part of the autopilot tick (compiled): what the sensors gave since the last
tick, into the error-state EKF (`sitl.autopilot.estimator`, `estimator_fuse`).

Each autopilot tick (250 Hz) `estimator_tick` takes the IMU's sums since its last read (delta
angle and delta velocity, `sitl.physics.sensors.imu`; then zeroes them) for `predict`, then
fuses the GNSS fix (with a 3D fix), the baro altitude, the compass field and the range (with
a GOOD status) of each sensor that sampled since the last tick (their counts in the sensors'
outputs `y`, zeroed as they are read). The compass field is calibrated first, as ArduPilot's
AP_Compass does before its EKF sees it: raw + COMPASS_OFS + COMPASS_MOT x the battery current
(`K_MAG_OFS`, `K_MAG_MOT`: the hard iron and the motors' interference removed). The arrays: `y` the sensors' outputs (their OUTPUT
layout, a view of the plant's work array), `est` and `cov` the estimator's (the `Cascade`
owns them). A tick with no IMU sample (the first, before any physics tick) does nothing.
"""

from __future__ import annotations

import numpy as np

from sitl.autopilot.estimator import predict
from sitl.autopilot.estimator_fuse import fuse_baro, fuse_gnss, fuse_mag, fuse_range
from sitl.autopilot.estimator_layout import (
    E_HEALTH,
    E_R_MAG,
    E_R_POS,
    E_R_VEL,
    E_STATUS,
    K_MAG_MOT,
    K_MAG_OFS,
)
from sitl.physics.jit import inner
from sitl.physics.sensors.imu import imu_clear
from sitl.physics.sensors.layout import (
    Y_BARO_ALT,
    Y_COUNT,
    Y_DANGLE,
    Y_DVEL,
    Y_FIX,
    Y_GNSS_POS,
    Y_GNSS_VEL,
    Y_MAG,
    Y_RNG_DIST,
    Y_RNG_STATUS,
    FixType,
    RangefinderStatus,
    Sensor,
)

_IMU, _GNSS, _BARO, _MAG, _RNG = (
    int(s) for s in (Sensor.IMU, Sensor.GNSS, Sensor.BARO, Sensor.MAG, Sensor.RANGEFINDER)
)
_FIX_3D = int(FixType.FIX_3D)
_RNG_GOOD = int(RangefinderStatus.GOOD)


@inner
def estimator_tick(y: np.ndarray, est: np.ndarray, cov: np.ndarray, battery_a: float) -> None:
    """One autopilot tick of the estimator on the sensors' outputs `y` (module docstring);
    `battery_a` the battery current (A) for the compass's motor compensation."""
    if y[Y_COUNT + _IMU] == 0.0:
        return
    predict(
        est, cov, y[Y_DANGLE], y[Y_DANGLE + 1], y[Y_DANGLE + 2],
        y[Y_DVEL], y[Y_DVEL + 1], y[Y_DVEL + 2],
    )  # fmt: skip
    imu_clear(y)
    if y[Y_COUNT + _GNSS] != 0.0:
        y[Y_COUNT + _GNSS] = 0.0
        if y[Y_FIX] >= _FIX_3D:
            g, v = Y_GNSS_POS, Y_GNSS_VEL
            fuse_gnss(est, cov, y[g], y[g + 1], y[g + 2], y[v], y[v + 1], y[v + 2])
    if y[Y_COUNT + _BARO] != 0.0:
        y[Y_COUNT + _BARO] = 0.0
        fuse_baro(est, cov, y[Y_BARO_ALT])
    if y[Y_COUNT + _MAG] != 0.0:
        y[Y_COUNT + _MAG] = 0.0
        fuse_mag(
            est, cov,
            y[Y_MAG] + est[K_MAG_OFS] + est[K_MAG_MOT] * battery_a,
            y[Y_MAG + 1] + est[K_MAG_OFS + 1] + est[K_MAG_MOT + 1] * battery_a,
            y[Y_MAG + 2] + est[K_MAG_OFS + 2] + est[K_MAG_MOT + 2] * battery_a,
        )  # fmt: skip
    if y[Y_COUNT + _RNG] != 0.0:
        y[Y_COUNT + _RNG] = 0.0
        if int(y[Y_RNG_STATUS]) == _RNG_GOOD:
            fuse_range(est, cov, y[Y_RNG_DIST])


@inner
def estimator_word(est: np.ndarray) -> float:
    """The estimator's health bits and EKF_STATUS_FLAGS in one exact float (health * 2^16 +
    status): what the vehicle's estimator checks last saw is kept as one (the kernel's
    S_EST_SEEN; sitl.vehicle.failsafes.check_estimator)."""
    return est[E_HEALTH] * 65536.0 + est[E_STATUS]


@inner
def estimator_needs_python(est: np.ndarray, seen: float, watch: float, r2: float) -> bool:
    """True when a steady tick flying on the estimate must hand over to the vehicle's estimator
    checks: its health or status word changed since the vehicle saw `seen`, the EKF check is
    counting (`watch` non-zero), or a GNSS velocity, position or compass test ratio reached
    `r2` (FS_EKF_THRESH squared; 0: off), the check's inputs."""
    if est.size == 1:
        return False
    if watch != 0.0 or estimator_word(est) != seen:
        return True
    return r2 > 0.0 and (est[E_R_VEL] >= r2 or est[E_R_POS] >= r2 or est[E_R_MAG] >= r2)
