"""The downward rangefinder: the distance along the body's down axis to flat ground,

    h_s = h_agl - (R r)_down,   d = h_s / R_22 + sigma n,   R_22 = cos(roll) cos(pitch)

(h_agl the CG's height above the ground, r the sensor's place from the CG in FRD, R body -> NED),
with ArduPilot's RangeFinder status: OUT_OF_RANGE_LOW under `rng_min`, OUT_OF_RANGE_HIGH over
`rng_max` (or tilted so far, R_22 <= 0.01, that the beam meets no ground), else GOOD. The
distance is reported as measured (held at 0 or more; at rng_max when the beam misses). RNG_DRAWS
= 1 normal a sample.
"""

from __future__ import annotations

import numpy as np

from sitl.physics.jit import inner
from sitl.physics.sensors.layout import (
    P_RNG_MAX,
    P_RNG_MIN,
    P_RNG_NOISE,
    P_RNG_PERIOD,
    P_RNG_POS,
    RNG_DRAWS,
    U_HAGL,
    U_TIME,
    Y_COUNT,
    Y_NEW,
    Y_RNG_DIST,
    Y_RNG_STATUS,
    Y_RNG_T,
    RangefinderStatus,
    Sensor,
)

_RNG = int(Sensor.RANGEFINDER)
_LOW = float(RangefinderStatus.OUT_OF_RANGE_LOW)
_HIGH = float(RangefinderStatus.OUT_OF_RANGE_HIGH)
_GOOD = float(RangefinderStatus.GOOD)
MIN_COS_TILT = 0.01  # R_22 at or under which the beam is taken to miss the ground


@inner
def rangefinder_tick(
    u: np.ndarray, p: np.ndarray, y: np.ndarray, rnd: np.ndarray, at: np.ndarray, k: int,
    r: tuple[float, float, float, float, float, float, float, float, float],
) -> bool:  # fmt: skip
    """The rangefinder's part of tick k (r: body -> NED, row-major): True if a sample came."""
    if k % int(p[P_RNG_PERIOD]) != 0:
        return False
    j = at[_RNG]
    at[_RNG] = j + RNG_DRAWS
    n = rnd[_RNG, j]
    down = r[6] * p[P_RNG_POS] + r[7] * p[P_RNG_POS + 1] + r[8] * p[P_RNG_POS + 2]
    h_sensor = u[U_HAGL] - down
    if r[8] <= MIN_COS_TILT:
        dist = p[P_RNG_MAX]
        status = _HIGH
    else:
        dist = max(h_sensor / r[8] + p[P_RNG_NOISE] * n, 0.0)
        if dist < p[P_RNG_MIN]:
            status = _LOW
        elif dist > p[P_RNG_MAX]:
            status = _HIGH
        else:
            status = _GOOD
    y[Y_RNG_DIST] = dist
    y[Y_RNG_STATUS] = status
    y[Y_RNG_T] = u[U_TIME]
    y[Y_NEW + _RNG] = 1.0
    y[Y_COUNT + _RNG] += 1.0
    return True
