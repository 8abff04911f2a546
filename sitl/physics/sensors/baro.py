"""The barometer on the ISA standard atmosphere (troposphere, ICAO Doc 7488):

    T(h) = T0 - L h,   p(h) = p0 (T(h) / T0)^(g0 M / (R L)),   h = T0 / L (1 - (p / p0)^(R L / (g0 M)))

with T0 = 288.15 K, p0 = 101325 Pa, L = 0.0065 K/m, g0 M / (R L) = 5.25588 (h geopotential;
at the heights flown here it differs from the geometric height by under 0.02 %).

A sample (every `baro_period` ticks, BARO_DRAWS = 4 normals: pressure, walk, fault noise,
temperature):

    h_read = h_home - pos_d + walk + drift + a_rnd e           (m above MSL)
    p      = p_ISA(h_read) + sigma_p n                        (Pa)
    T      = T_ISA(h_true) + offset + sigma_T x_T             (K; x_T Gauss-Markov, unit variance)

walk is a random walk of density `drift_m_rt_s` (ref 4.6's 0.5 m over 10 min); drift is the fault
SIM_BARO_DRIFT (m/s) integrated; a_rnd e the fault SIM_BARO_RND, uniform in [-a, a] m as
ArduPilot's. SIM_BARO_DISABLE: no samples (the draws still taken). `baro_alt` in the output is
what the autopilot derives: `isa_altitude_m(p)`.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.jit import inner
from sitl.physics.sensors.layout import (
    BARO_DRAWS,
    P_BARO_DISABLE,
    P_BARO_DRIFT_RATE,
    P_BARO_NOISE,
    P_BARO_PERIOD,
    P_BARO_RND,
    P_BARO_T_OFS,
    P_BARO_T_SIGMA,
    P_BARO_T_TAU,
    P_BARO_WALK,
    P_DT,
    P_HOME_ALT,
    U_POS,
    U_TIME,
    Y_BARO_ALT,
    Y_BARO_T,
    Y_BARO_TEMP,
    Y_COUNT,
    Y_NEW,
    Y_PRESS,
    Z_BARO_DRIFT,
    Z_BARO_TEMP,
    Z_BARO_WALK,
    Sensor,
)
from sitl.physics.sensors.noise import uniform_of, unit_gm_step

ISA_T0_K = 288.15
ISA_P0_PA = 101325.0
ISA_LAPSE_K_M = 0.0065
ISA_G0_M_S2 = 9.80665
ISA_M_KG_MOL = 0.0289644
ISA_R_J_MOL_K = 8.31432  # the standard's own gas constant (ICAO Doc 7488, US 1976)
ISA_EXP = ISA_G0_M_S2 * ISA_M_KG_MOL / (ISA_R_J_MOL_K * ISA_LAPSE_K_M)  # 5.25588
_BARO = int(Sensor.BARO)


@inner
def isa_temperature_k(h_m: float) -> float:
    """ISA temperature (K) at `h_m` m above mean sea level (troposphere)."""
    return ISA_T0_K - ISA_LAPSE_K_M * h_m


@inner
def isa_pressure_pa(h_m: float) -> float:
    """ISA static pressure (Pa) at `h_m` m above mean sea level (troposphere)."""
    return ISA_P0_PA * (1.0 - ISA_LAPSE_K_M * h_m / ISA_T0_K) ** ISA_EXP


@inner
def isa_altitude_m(p_pa: float) -> float:
    """The altitude (m above MSL) whose ISA pressure is `p_pa` (Pa): `isa_pressure_pa`'s inverse."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (p_pa / ISA_P0_PA) ** (1.0 / ISA_EXP))


@inner
def baro_tick(
    u: np.ndarray, p: np.ndarray, z: np.ndarray, y: np.ndarray, rnd: np.ndarray, at: np.ndarray,
    k: int,
) -> bool:  # fmt: skip
    """The barometer's part of tick k: True if a sample came (into `y`)."""
    period = int(p[P_BARO_PERIOD])
    if k % period != 0:
        return False
    row = rnd[_BARO]
    j = at[_BARO]
    at[_BARO] = j + BARO_DRAWS
    interval_s = period * p[P_DT]
    walk = z[Z_BARO_WALK] + p[P_BARO_WALK] * math.sqrt(interval_s) * row[j + 1]
    drift = z[Z_BARO_DRIFT] + p[P_BARO_DRIFT_RATE] * interval_s
    x_t = unit_gm_step(z[Z_BARO_TEMP], math.exp(-interval_s / p[P_BARO_T_TAU]), row[j + 3])
    z[Z_BARO_WALK] = walk
    z[Z_BARO_DRIFT] = drift
    z[Z_BARO_TEMP] = x_t
    if p[P_BARO_DISABLE] != 0.0:
        return False
    h_true = p[P_HOME_ALT] - u[U_POS + 2]
    h_read = h_true + walk + drift
    if p[P_BARO_RND] != 0.0:
        h_read += p[P_BARO_RND] * uniform_of(row[j + 2])
    pressure = isa_pressure_pa(h_read) + p[P_BARO_NOISE] * row[j]
    y[Y_PRESS] = pressure
    y[Y_BARO_TEMP] = isa_temperature_k(h_true) + p[P_BARO_T_OFS] + p[P_BARO_T_SIGMA] * x_t
    y[Y_BARO_ALT] = isa_altitude_m(pressure)
    y[Y_BARO_T] = u[U_TIME]
    y[Y_NEW + _BARO] = 1.0
    y[Y_COUNT + _BARO] += 1.0
    return True
