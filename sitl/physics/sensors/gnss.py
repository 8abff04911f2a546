"""The GNSS receiver: the truth of `lag` ago plus a slow drift and white noise, at its rate.

Every physics tick the truth (position, velocity NED) goes into a ring buffer (RING ticks);
at a sample (every `gnss_period` ticks) the receiver reads the entry `gnss_lag` ticks old:

    pos = pos_true(t - lag) + sigma_drift d + sigma_w n + glitch + wander
    vel = vel_true(t - lag) + sigma_v n

d is a first-order Gauss-Markov drift of unit variance per axis (correlation `drift_tau_s`,
exact step at the sample interval). Its size comes from the accuracy budget, so that the
reported accuracies are the noise's own:

    hdop_k = hdop sqrt(numsats_ref / numsats),  vdop_k likewise
    h_acc = hdop_k uere (1-sigma radius: sigma_N = sigma_E = h_acc / sqrt 2),  v_acc = vdop_k uere

scaled by the fault `gnss_noise_scale`. sigma_w = density sqrt(f_s) is ref 4.6's white
position noise; sigma_v its velocity noise per sample. `wander` is ArduPilot's SIM_GPS1_NOISE:
a circle of that radius run round at 0.0005 rad/ms. `glitch` is SIM_GPS1_GLTCH_* in metres.

Fix: NO_FIX (position and velocity held at their last values) while the GNSS is disabled
(SIM_GPS1_ENABLE 0), before the lock time, or with fewer than 4 satellites; else FIX_3D.
A sample that is due takes its GNSS_DRAWS = 9 normals (white position 3, drift 3, velocity 3)
whether or not it has a fix, so a fault does not shift the stream.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.jit import inner
from sitl.physics.sensors.layout import (
    GNSS_DRAWS,
    P_DT,
    P_GNSS_ENABLE,
    P_GNSS_GLITCH,
    P_GNSS_HDOP,
    P_GNSS_LAG,
    P_GNSS_LOCK_US,
    P_GNSS_PERIOD,
    P_GNSS_SATS,
    P_GNSS_SATS_REF,
    P_GNSS_SCALE,
    P_GNSS_TAU,
    P_GNSS_UERE,
    P_GNSS_VDOP,
    P_GNSS_VEL_XY,
    P_GNSS_VEL_Z,
    P_GNSS_WANDER,
    P_GNSS_WHITE_XY,
    P_GNSS_WHITE_Z,
    RING,
    U_POS,
    U_TIME,
    U_VEL,
    Y_COUNT,
    Y_FIX,
    Y_GNSS_POS,
    Y_GNSS_T,
    Y_GNSS_VEL,
    Y_HACC,
    Y_HDOP,
    Y_NEW,
    Y_SACC,
    Y_SATS,
    Y_VACC,
    Y_VDOP,
    Z_GNSS_DRIFT,
    Z_GNSS_POS,
    Z_GNSS_VEL,
    Z_RING,
    FixType,
    Sensor,
)
from sitl.physics.sensors.noise import unit_gm_step

_GNSS = int(Sensor.GNSS)
_NO_FIX = float(FixType.NO_FIX)
_FIX_3D = float(FixType.FIX_3D)
SQRT_HALF = math.sqrt(0.5)
WANDER_RAD_PER_MS = 0.0005  # ArduPilot SIM_GPS: the wander circle's angle, rad per ms


@inner
def gnss_record(u: np.ndarray, z: np.ndarray, k: int, fill: bool) -> None:
    """Put tick k's true position and velocity into the ring (every entry if `fill`)."""
    first = 0 if fill else k % RING
    last = RING if fill else first + 1
    for j in range(first, last):
        at = Z_RING + 6 * j
        for i in range(3):
            z[at + i] = u[U_POS + i]
            z[at + 3 + i] = u[U_VEL + i]


@inner
def gnss_tick(
    u: np.ndarray, p: np.ndarray, z: np.ndarray, y: np.ndarray, rnd: np.ndarray, at: np.ndarray,
    k: int,
) -> bool:  # fmt: skip
    """The GNSS's part of tick k: True if a sample came (into `y`). The ring must hold tick k."""
    period = int(p[P_GNSS_PERIOD])
    if k % period != 0:
        return False
    row = rnd[_GNSS]
    j = at[_GNSS]
    at[_GNSS] = j + GNSS_DRAWS
    sats = p[P_GNSS_SATS]
    ref = max(p[P_GNSS_SATS_REF], 1.0)
    dop_scale = math.sqrt(ref / max(sats, 1.0))
    hdop = p[P_GNSS_HDOP] * dop_scale
    vdop = p[P_GNSS_VDOP] * dop_scale
    scale = p[P_GNSS_SCALE]
    uere = p[P_GNSS_UERE]
    h_acc = hdop * uere * scale
    v_acc = vdop * uere * scale
    interval_s = period * p[P_DT]
    phi = math.exp(-interval_s / p[P_GNSS_TAU])
    root_fs = math.sqrt(1.0 / interval_s)
    for i in range(3):
        z[Z_GNSS_DRIFT + i] = unit_gm_step(z[Z_GNSS_DRIFT + i], phi, row[j + 3 + i])
    time_us = u[U_TIME]
    fix = (
        p[P_GNSS_ENABLE] != 0.0 and time_us >= p[P_GNSS_LOCK_US] and sats >= 4.0
    )  # fmt: skip
    if fix:
        old = Z_RING + 6 * ((k - int(p[P_GNSS_LAG])) % RING)
        angle = time_us * 1e-3 * WANDER_RAD_PER_MS
        wander = p[P_GNSS_WANDER]
        for i in range(3):
            if i < 2:
                sd_drift = h_acc * SQRT_HALF
                sd_white = p[P_GNSS_WHITE_XY] * root_fs * scale
                sd_vel = p[P_GNSS_VEL_XY] * scale
            else:
                sd_drift = v_acc
                sd_white = p[P_GNSS_WHITE_Z] * root_fs * scale
                sd_vel = p[P_GNSS_VEL_Z] * scale
            pos = (
                z[old + i] + sd_drift * z[Z_GNSS_DRIFT + i] + sd_white * row[j + i]
                + p[P_GNSS_GLITCH + i]
            )  # fmt: skip
            if i == 0:
                pos += wander * math.sin(angle)
            elif i == 1:
                pos += wander * math.cos(angle)
            z[Z_GNSS_POS + i] = pos
            z[Z_GNSS_VEL + i] = z[old + 3 + i] + sd_vel * row[j + 6 + i]
    for i in range(3):
        y[Y_GNSS_POS + i] = z[Z_GNSS_POS + i]
        y[Y_GNSS_VEL + i] = z[Z_GNSS_VEL + i]
    y[Y_FIX] = _FIX_3D if fix else _NO_FIX
    y[Y_SATS] = sats
    y[Y_HDOP] = hdop
    y[Y_VDOP] = vdop
    y[Y_HACC] = h_acc
    y[Y_VACC] = v_acc
    y[Y_SACC] = p[P_GNSS_VEL_XY] * scale
    y[Y_GNSS_T] = time_us
    y[Y_NEW + _GNSS] = 1.0
    y[Y_COUNT + _GNSS] += 1.0
    return True
