"""The magnetometer: the Earth's field at home (from declination D, inclination I and
intensity F, as NED: F (cos I cos D, cos I sin D, sin I)) rotated into the body, with the
motors' interference, soft and hard iron and noise:

    m = S (R^T B_ned + k I_total) + h + sigma n                 (mgauss, FRD)

R the body -> NED rotation, I_total the sum of the twelve motor currents (A), k the
interference per ampere (`current_mgauss_per_a`), S the soft-iron matrix, h the hard-iron
offset. MAG_DRAWS = 3 normals a sample. SIM_MAG1_FAIL as ArduPilot's AP_Compass_SITL:
MagFail.NO_DATA gives no samples, MagFail.FROZEN samples that repeat the last good reading.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.airframe import N_ROTORS
from sitl.physics.jit import inner
from sitl.physics.sensors.layout import (
    MAG_DRAWS,
    P_MAG_FAIL,
    P_MAG_FIELD,
    P_MAG_HARD,
    P_MAG_NOISE,
    P_MAG_PER_A,
    P_MAG_PERIOD,
    P_MAG_SOFT,
    U_CURRENT,
    U_TIME,
    Y_COUNT,
    Y_MAG,
    Y_MAG_T,
    Y_NEW,
    Z_MAG_LAST,
    MagFail,
    Sensor,
)

_MAG = int(Sensor.MAG)
_NO_DATA = float(MagFail.NO_DATA)
_FROZEN = float(MagFail.FROZEN)


def earth_field_ned(
    declination_deg: float, inclination_deg: float, intensity: float
) -> tuple[float, float, float]:
    """The field (north, east, down) in the units of `intensity`, from the declination (east
    positive) and inclination (down positive) in degrees."""
    d = math.radians(declination_deg)
    i = math.radians(inclination_deg)
    h = intensity * math.cos(i)
    return (h * math.cos(d), h * math.sin(d), intensity * math.sin(i))


@inner
def mag_tick(
    u: np.ndarray, p: np.ndarray, z: np.ndarray, y: np.ndarray, rnd: np.ndarray, at: np.ndarray,
    k: int, r: tuple[float, float, float, float, float, float, float, float, float],
) -> bool:  # fmt: skip
    """The magnetometer's part of tick k (r: body -> NED, row-major): True if a sample came."""
    if k % int(p[P_MAG_PERIOD]) != 0:
        return False
    row = rnd[_MAG]
    j = at[_MAG]
    at[_MAG] = j + MAG_DRAWS
    fail = p[P_MAG_FAIL]
    if fail == _NO_DATA:
        return False
    if fail != _FROZEN:
        bn, be, bd = p[P_MAG_FIELD], p[P_MAG_FIELD + 1], p[P_MAG_FIELD + 2]
        i_total = 0.0
        for m in range(N_ROTORS):
            i_total += u[U_CURRENT + m]
        # R^T b: the field in body axes, plus the motors' interference
        bx = r[0] * bn + r[3] * be + r[6] * bd + p[P_MAG_PER_A] * i_total
        by = r[1] * bn + r[4] * be + r[7] * bd + p[P_MAG_PER_A + 1] * i_total
        bz = r[2] * bn + r[5] * be + r[8] * bd + p[P_MAG_PER_A + 2] * i_total
        for a in range(3):
            s = P_MAG_SOFT + 3 * a
            z[Z_MAG_LAST + a] = (
                p[s] * bx + p[s + 1] * by + p[s + 2] * bz + p[P_MAG_HARD + a]
                + p[P_MAG_NOISE] * row[j + a]
            )  # fmt: skip
    for a in range(3):
        y[Y_MAG + a] = z[Z_MAG_LAST + a]
    y[Y_MAG_T] = u[U_TIME]
    y[Y_NEW + _MAG] = 1.0
    y[Y_COUNT + _MAG] += 1.0
    return True
