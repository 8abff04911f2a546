"""The IMU: gyro and accelerometer sampled every physics tick at the IMU's place.

Per axis i (body FRD), with x the true rate (gyro) or the specific force at the IMU (accel):

    f_imu = f_cg + alpha x r + omega x (omega x r)            (r: `imu.pos_frd_m`, lever arm)
    x'    = x + v_i                                          (rotor vibration, below)
    y     = (1 + s_i) x' + b_on,i + b_gm,i + b_fault,i + sigma_d n_i + a_rnd e_i
    y_f   = y_f + g (y - y_f),  g = 1 - exp(-2 pi f_bw dt)     (sampling filter, exact 1st order)
    out   = LSB round(clip(y_f, +-range) / LSB)               (saturation, quantisation)

sigma_d = N sqrt(f_s) is the white noise per sample of density N; b_gm is a first-order
Gauss-Markov bias (`noise.gm_coefficients`, the reference's tau and driving density: for tau
much longer than the averaging times it is the reference's random walk); b_on is drawn once at
start; b_fault is SIM_ACC1_BIAS_* / SIM_GYR1_BIAS_*. The fault noise a_rnd (SIM_ACC1_RND /
SIM_GYR1_RND) is ArduPilot's: uniform in [-a, a] (e_i = `uniform_of` a normal), or, on an axis
whose SIM_VIB_FREQ_* is set, a sine a sin(2 pi f t) instead, as ArduPilot's IMU does.

Vibration: rotor j (angle phi_j integrated from its speed, started spread out, spin sense
d_j = +1 upper, -1 lower)
with amplitude A_j = imbalance_j k T_j (T_j its thrust) adds

    accel: A_j^a (cos phi_j, d_j sin phi_j, axial sin phi_j),  gyro: A_j^g (sin phi_j, d_j cos phi_j, 0)

(a rotating imbalance force in the rotor plane, at the rotor's own frequency).

The biases step every `imu_bias_period` ticks (IMU_BIAS_HZ, 100 Hz: exact at those instants,
held between; they change over minutes). Draws (fixed): IMU_DRAWS = 6 a sample (gyro white 3,
accel white 3), IMU_BIAS_DRAWS = 6 a bias step (gyro 3, accel 3) from the bias stream (row
IMU_BIAS_STREAM), and while SIM_ACC1_RND or SIM_GYR1_RND is set 6 a sample (gyro 3, accel 3)
from the fault stream (row IMU_FAULT_STREAM), so that the fault does not shift the IMU's noise.

Vibration metric and clipping (ArduPilot's AP_InertialSensor::calc_vibration_and_clipping), per
axis on each output sample a (after saturation and quantisation):

    f  = f + g_f (a - f)                    (the floor: a low-passed at VIBE_FLOOR_HZ, 5 Hz)
    s2 = s2 + g_v ((a - f)^2 - s2)          (the square of the rest, low-passed at VIBE_HZ, 2 Hz)
    vibe = sqrt(s2)                         (m/s^2: VIBRATION.vibration_x/y/z)

with ArduPilot's filter gains g = dt / (dt + 1 / (2 pi f_c)); a sample with an axis at the
range (before quantisation) counts one clip (VIBRATION.clipping_0).
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.airframe import N_ARMS, N_ROTORS
from sitl.physics.jit import inner
from sitl.physics.sensors.layout import (
    IMU_BIAS_DRAWS,
    IMU_BIAS_STREAM,
    IMU_DRAWS,
    IMU_FAULT_DRAWS,
    IMU_FAULT_STREAM,
    P_A_BIAS_X,
    P_A_DRIVE,
    P_A_LP,
    P_A_LSB,
    P_A_PHI,
    P_A_RANGE,
    P_A_RND,
    P_A_SCALE,
    P_A_WHITE,
    P_BIAS_PERIOD,
    P_DT,
    P_DT_US,
    P_G_BIAS_X,
    P_G_DRIVE,
    P_G_LP,
    P_G_LSB,
    P_G_PHI,
    P_G_RANGE,
    P_G_RND,
    P_G_SCALE,
    P_G_WHITE,
    P_IMBALANCE,
    P_IMU_POS,
    P_VIB_A,
    P_VIB_AXIAL,
    P_VIB_FREQ,
    P_VIB_G,
    P_VIBE_FLOOR_GAIN,
    P_VIBE_GAIN,
    U_ALPHA,
    U_RATES,
    U_SF,
    U_SPEED,
    U_THRUST,
    U_TIME,
    Y_ACCEL,
    Y_CLIPS,
    Y_COUNT,
    Y_DANGLE,
    Y_DVEL,
    Y_GYRO,
    Y_IMU_DT,
    Y_IMU_T,
    Y_NEW,
    Z_A_GM,
    Z_A_LP,
    Z_A_ON,
    Z_G_GM,
    Z_G_LP,
    Z_G_ON,
    Z_ROTOR_CS,
    Z_STARTED,
    Z_VIBE_FLOOR,
    Z_VIBE_SQ,
    Sensor,
)  # fmt: skip
from sitl.physics.sensors.noise import digitise, uniform_of

TWO_PI = 2.0 * math.pi
SPREAD_RAD = TWO_PI * 0.618034  # the rotors' starting angles: j x this
_IMU = int(Sensor.IMU)


@inner
def _vibration(
    u: np.ndarray, p: np.ndarray, z: np.ndarray, dt: float, start: bool
) -> tuple[float, float, float, float, float, float]:
    """The twelve rotors' vibration (accel x, y, z in m/s^2, gyro x, y, z in rad/s); turns
    each rotor's (cos, sin) in z by its speed x dt. On `start` the rotors' angles are set to
    j x 2 pi x 0.618 (spread, so that twelve rotors at one speed do not add up in phase)."""
    ka = p[P_VIB_A]
    kg = p[P_VIB_G]
    axial = p[P_VIB_AXIAL]
    ax = ay = az = gx = gy = gz = 0.0
    for j in range(N_ROTORS):
        at = Z_ROTOR_CS + 2 * j
        if start:
            z[at] = math.cos(j * SPREAD_RAD)
            z[at + 1] = math.sin(j * SPREAD_RAD)
        # turn by d = w dt: cos d and sin d from their series (to d^8 and d^9: 1e-9 at 0.8
        # rad), then (c, s) brought back to unit length to first order; no sin/cos per tick
        d = u[U_SPEED + j] * dt
        d2 = d * d
        cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0 - d2 / 40320.0)))
        sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0 - d2 / 362880.0))))
        c0 = z[at]
        s0 = z[at + 1]
        c = c0 * cd - s0 * sd
        s = s0 * cd + c0 * sd
        norm = 0.5 * (3.0 - (c * c + s * s))
        c *= norm
        s *= norm
        z[at] = c
        z[at + 1] = s
        amp = p[P_IMBALANCE + j] * u[U_THRUST + j]
        if amp == 0.0:
            continue
        sense = 1.0 if j < N_ARMS else -1.0
        ax += ka * amp * c
        ay += ka * amp * sense * s
        az += ka * amp * axial * s
        gx += kg * amp * s
        gy += kg * amp * sense * c
    return ax, ay, az, gx, gy, gz


@inner
def imu_tick(
    u: np.ndarray, p: np.ndarray, z: np.ndarray, y: np.ndarray, rnd: np.ndarray, at: np.ndarray,
    k_tick: int,
) -> bool:  # fmt: skip
    """One IMU sample from the truth `u` (TRUTH layout) into `y` (OUTPUT layout): latest
    sample, the autopilot's sums, flags, on tick `k_tick`. Takes its normals from its rows of
    `rnd` at `at` (the caller makes sure the blocks hold them). Returns True (the IMU samples
    every tick)."""
    dt = p[P_DT]
    wx, wy, wz = u[U_RATES], u[U_RATES + 1], u[U_RATES + 2]
    rx, ry, rz = p[P_IMU_POS], p[P_IMU_POS + 1], p[P_IMU_POS + 2]
    alx, aly, alz = u[U_ALPHA], u[U_ALPHA + 1], u[U_ALPHA + 2]
    # omega x r, then the specific force at r: f_cg + alpha x r + omega x (omega x r)
    cx = wy * rz - wz * ry
    cy = wz * rx - wx * rz
    cz = wx * ry - wy * rx
    fx = u[U_SF] + (aly * rz - alz * ry) + (wy * cz - wz * cy)
    fy = u[U_SF + 1] + (alz * rx - alx * rz) + (wz * cx - wx * cz)
    fz = u[U_SF + 2] + (alx * ry - aly * rx) + (wx * cy - wy * cx)
    if p[P_VIB_A] != 0.0 or p[P_VIB_G] != 0.0:
        vax, vay, vaz, vgx, vgy, vgz = _vibration(u, p, z, dt, z[Z_STARTED] == 0.0)
        fx += vax
        fy += vay
        fz += vaz
        wx += vgx
        wy += vgy
        wz += vgz
    t_s = u[U_TIME] * 1e-6
    started = z[Z_STARTED] != 0.0
    row = rnd[_IMU]
    k = at[_IMU]
    at[_IMU] = k + IMU_DRAWS
    g_rnd = p[P_G_RND]
    a_rnd = p[P_A_RND]
    faulty = g_rnd != 0.0 or a_rnd != 0.0
    fault_row = rnd[IMU_FAULT_STREAM]
    kf = at[IMU_FAULT_STREAM]
    if faulty:
        at[IMU_FAULT_STREAM] = kf + IMU_FAULT_DRAWS
    clipped = False
    bias_step = k_tick % int(p[P_BIAS_PERIOD]) == 0
    bias_row = rnd[IMU_BIAS_STREAM]
    kb = at[IMU_BIAS_STREAM]
    if bias_step:
        at[IMU_BIAS_STREAM] = kb + IMU_BIAS_DRAWS
    for i in range(3):
        g_true = wx if i == 0 else (wy if i == 1 else wz)
        a_true = fx if i == 0 else (fy if i == 1 else fz)
        bg = z[Z_G_GM + i]
        ba = z[Z_A_GM + i]
        if bias_step:  # Gauss-Markov step
            bg = p[P_G_PHI] * bg + p[P_G_DRIVE] * bias_row[kb + i]
            ba = p[P_A_PHI] * ba + p[P_A_DRIVE] * bias_row[kb + 3 + i]
            z[Z_G_GM + i] = bg
            z[Z_A_GM + i] = ba
        g = (
            (1.0 + p[P_G_SCALE + i]) * g_true
            + z[Z_G_ON + i] + bg + p[P_G_BIAS_X + i]
            + p[P_G_WHITE] * row[k + i]
        )  # fmt: skip
        a = (
            (1.0 + p[P_A_SCALE + i]) * a_true
            + z[Z_A_ON + i] + ba + p[P_A_BIAS_X + i]
            + p[P_A_WHITE] * row[k + 3 + i]
        )  # fmt: skip
        if faulty:
            f_vib = p[P_VIB_FREQ + i]
            if f_vib > 0.0:
                s = math.sin(TWO_PI * f_vib * t_s)
                g += g_rnd * s
                a += a_rnd * s
            else:
                g += g_rnd * uniform_of(fault_row[kf + i])
                a += a_rnd * uniform_of(fault_row[kf + 3 + i])
        # sampling filter (the first sample starts it in its steady state)
        if started:
            g = z[Z_G_LP + i] + p[P_G_LP] * (g - z[Z_G_LP + i])
            a = z[Z_A_LP + i] + p[P_A_LP] * (a - z[Z_A_LP + i])
        z[Z_G_LP + i] = g
        z[Z_A_LP + i] = a
        if a >= p[P_A_RANGE] or a <= -p[P_A_RANGE]:
            clipped = True
        g = digitise(g, p[P_G_RANGE], p[P_G_LSB])
        a = digitise(a, p[P_A_RANGE], p[P_A_LSB])
        # vibration metric on the sample the autopilot gets: the floor (accel low-passed),
        # then the low-passed square of the sample's difference from it (sqrt: `SensorBank`)
        if started:
            floor = z[Z_VIBE_FLOOR + i] + p[P_VIBE_FLOOR_GAIN] * (a - z[Z_VIBE_FLOOR + i])
            d = a - floor
            z[Z_VIBE_SQ + i] += p[P_VIBE_GAIN] * (d * d - z[Z_VIBE_SQ + i])
        else:  # the first sample is the floor: no start-up step reads as vibration
            floor = a
            z[Z_VIBE_SQ + i] = 0.0
        z[Z_VIBE_FLOOR + i] = floor
        y[Y_GYRO + i] = g
        y[Y_ACCEL + i] = a
        y[Y_DANGLE + i] += g * dt
        y[Y_DVEL + i] += a * dt
    if clipped:
        y[Y_CLIPS] += 1.0
    y[Y_IMU_DT] += dt
    y[Y_IMU_T] = u[U_TIME]
    y[Y_NEW + _IMU] = 1.0
    y[Y_COUNT + _IMU] += 1.0
    return True


@inner
def imu_average(y: np.ndarray) -> tuple[float, float, float, float, float, float, float]:
    """The IMU's mean rates (rad/s) and specific force (m/s^2, FRD) since the reader last
    zeroed its sums (`imu_clear`), and the time they cover (s): what an autopilot at a lower
    rate takes as one sample. Zeros if no sample has come."""
    t = y[Y_IMU_DT]
    if t <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    inv = 1.0 / t
    return (
        y[Y_DANGLE] * inv, y[Y_DANGLE + 1] * inv, y[Y_DANGLE + 2] * inv,
        y[Y_DVEL] * inv, y[Y_DVEL + 1] * inv, y[Y_DVEL + 2] * inv,
        t,
    )  # fmt: skip


@inner
def imu_clear(y: np.ndarray) -> None:
    """Zero the IMU's sums (delta angle, delta velocity, their time) and its sample count."""
    for i in range(3):
        y[Y_DANGLE + i] = 0.0
        y[Y_DVEL + i] = 0.0
    y[Y_IMU_DT] = 0.0
    y[Y_COUNT + _IMU] = 0.0


@inner  # compiled at its first call (the Allan test's), not whenever the module is imported
def imu_run_binned(
    n: int,
    tick0: int,
    bin_ticks: int,
    u: np.ndarray,
    p: np.ndarray,
    z: np.ndarray,
    y: np.ndarray,
    rnd: np.ndarray,
    at: np.ndarray,
    bins: np.ndarray,
) -> int:
    """`n` IMU ticks on the fixed truth `u` (its time advanced by dt each tick), the first
    being the run's tick `tick0`: each sample's gyro (3) and accel (3) added to row
    (tick // bin_ticks) of `bins` (the Allan-deviation test's averages, kept on the fly).
    Returns the ticks run (n; fewer if the bins end)."""
    dt_us = p[P_DT] * 1e6
    rows = bins.shape[0]
    for i in range(n):
        r = (tick0 + i) // bin_ticks
        if r >= rows:
            return i
        u[U_TIME] += dt_us
        imu_tick(u, p, z, y, rnd, at, int(u[U_TIME] / p[P_DT_US] + 0.5))
        z[Z_STARTED] = 1.0
        for c in range(3):
            bins[r, c] += y[Y_GYRO + c]
            bins[r, 3 + c] += y[Y_ACCEL + c]
    return n
