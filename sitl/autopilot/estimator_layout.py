"""The estimator's array layouts and its tuning: the state array `est` (nominal state, outputs,
status, scratch, the delay ring and the constants), the error-state order of the covariance, the
measurement row a tick hands in, and `EstimatorParams` with its documented defaults.

The tables use the plant's `Field`/`Layout` (sitl/physics/layout.py); the index constants
(`E_*`, `D_*`, `M_*`, `K_*`) are plain module-level ints so that numba freezes them into the
compiled functions. The error state is 18 elements: attitude error (a rotation vector in NED:
the global error, q_true = Exp(dtheta) * q), velocity, position, gyro bias, accelerometer bias,
baro offset, wind NE; the covariance is a separate 18 x 18 C-contiguous array.

Status bits: `ST_*` are EKF_STATUS_REPORT's `EKF_STATUS_FLAGS` values (ardupilotmega), `H_*`
the estimator's own health and fault bits; both are held as exact integer-valued floats in the
state array and handed out as `EkfStatus` / `EstimatorHealth` flags by the facade.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields

import numpy as np

from sitl.errors import ParamError
from sitl.physics.layout import Field, Layout

GRAVITY_M_S2 = 9.80665  # standard gravity, down (+z NED)
RING = 64  # ticks of the delay ring: lags up to 63 ticks (0.252 s at 250 Hz)


class EkfType(enum.IntEnum):
    """AHRS_EKF_TYPE: where the loops' view of the vehicle (the kernel's S_TRUTH) comes from."""

    NAVEKF3 = 3  # the estimator (ArduPilot's EKF3 number; sitl/autopilot/estimator*.py)
    SITL = 10  # the plant's true state (ArduPilot's SITL 'truth' type)


# --- the error state: the covariance's row and column order ----------------------------------
ERROR = Layout(
    "error",
    (
        Field("att", 3, "rad", "NED", "attitude error: rotation vector in NED (global error)"),
        Field("vel", 3, "m/s", "NED", "velocity error"),
        Field("pos", 3, "m", "NED", "position error"),
        Field("gyro_bias", 3, "rad/s", "FRD", "gyro bias error"),
        Field("accel_bias", 3, "m/s^2", "FRD", "accelerometer bias error"),
        Field("baro_offset", 1, "m", "-", "baro offset error"),
        Field("wind", 2, "m/s", "NE", "wind velocity error (drag fusion)"),
    ),
)
D_ATT, D_VEL, D_POS, D_GB, D_AB, D_BARO, D_WIND = ERROR.starts
N_ERR = ERROR.size

# --- the measurement row of one autopilot tick (`step`, `run`) --------------------------------
MEAS = Layout(
    "meas",
    (
        Field("dang", 3, "rad", "FRD", "IMU delta angle over the tick (gyro integral)"),
        Field(
            "dvel", 3, "m/s", "FRD", "IMU delta velocity over the tick (specific force integral)"
        ),
        Field("gnss_new", 1, "-", "-", "1.0: a GNSS fix arrived this tick"),
        Field("gnss_pos", 3, "m", "NED", "GNSS position from home (lagged by gnss_lag_s)"),
        Field("gnss_vel", 3, "m/s", "NED", "GNSS velocity (lagged by gnss_lag_s)"),
        Field("baro_new", 1, "-", "-", "1.0: a baro sample arrived this tick"),
        Field("baro_h", 1, "m", "-", "baro altitude, up positive (any datum)"),
        Field("mag_new", 1, "-", "-", "1.0: a magnetometer sample arrived this tick"),
        Field("mag", 3, "any", "FRD", "magnetic field in body axes (any unit)"),
        Field("rng_new", 1, "-", "-", "1.0: a rangefinder sample arrived this tick"),
        Field("rng", 1, "m", "FRD", "downward range along body z"),
    ),
)
(
    M_DANG,
    M_DVEL,
    M_GNSS_NEW,
    M_GNSS_POS,
    M_GNSS_VEL,
    M_BARO_NEW,
    M_BARO_H,
    M_MAG_NEW,
    M_MAG,
    M_RNG_NEW,
    M_RNG,
) = MEAS.starts
N_MEAS = MEAS.size

# --- the constants (the tail of the state array, written once from EstimatorParams) -----------
CONST = Layout(
    "const",
    (
        Field("dt", 1, "s", "-", "autopilot tick (one IMU sample each)"),
        Field("cov_every", 1, "ticks", "-", "ticks between covariance predictions"),
        Field("q_gyro", 1, "rad^2/s", "-", "gyro white noise PSD"),
        Field("q_accel", 1, "m^2/s^3", "-", "accelerometer white noise PSD"),
        Field("q_gbias", 1, "rad^2/s^3", "-", "gyro bias random walk PSD"),
        Field("q_abias", 1, "m^2/s^5", "-", "accelerometer bias random walk PSD"),
        Field("q_baro", 1, "m^2/s", "-", "baro offset random walk PSD"),
        Field("r_pos_ne", 1, "m^2", "-", "GNSS horizontal position variance"),
        Field("r_pos_d", 1, "m^2", "-", "GNSS vertical position variance"),
        Field("r_vel_ne", 1, "m^2/s^2", "-", "GNSS horizontal velocity variance"),
        Field("r_vel_d", 1, "m^2/s^2", "-", "GNSS vertical velocity variance"),
        Field("r_baro", 1, "m^2", "-", "baro height variance"),
        Field("r_mag", 1, "rad^2", "-", "magnetic heading variance"),
        Field("r_rng", 1, "m^2", "-", "rangefinder variance at 0 m"),
        Field("r_rng_frac", 1, "-", "-", "rangefinder sigma per metre of range"),
        Field("g_pos", 1, "-", "-", "GNSS position gate (sigmas)"),
        Field("g_vel", 1, "-", "-", "GNSS velocity gate (sigmas)"),
        Field("g_hgt", 1, "-", "-", "height gate (sigmas)"),
        Field("g_mag", 1, "-", "-", "heading gate (sigmas)"),
        Field("g_rng", 1, "-", "-", "rangefinder gate (sigmas)"),
        Field("lag", 1, "ticks", "-", "GNSS lag"),
        Field("decl", 1, "rad", "-", "magnetic declination, east positive"),
        Field("align_n", 1, "ticks", "-", "IMU samples averaged for the levelling"),
        Field("p0_tilt", 1, "rad^2", "-", "initial tilt variance"),
        Field("p0_yaw", 1, "rad^2", "-", "initial heading variance"),
        Field("p0_vel", 1, "m^2/s^2", "-", "initial velocity variance"),
        Field("p0_pos", 1, "m^2", "-", "initial position variance"),
        Field("p0_gb", 1, "rad^2/s^2", "-", "initial gyro bias variance"),
        Field("p0_gb_cal", 1, "rad^2/s^2", "-", "the same after the boot gyro calibration"),
        Field("p0_ab", 1, "m^2/s^4", "-", "initial accelerometer bias variance"),
        Field("p0_level", 1, "rad^2", "-", "level-ground prior on the boot tilt (0: none)"),
        Field("t_gnss", 1, "ticks", "-", "GNSS timeout: dead reckoning after it"),
        Field("t_baro", 1, "ticks", "-", "baro timeout: GNSS height after it"),
        Field("t_mag", 1, "ticks", "-", "magnetometer timeout"),
        Field("t_rng", 1, "ticks", "-", "rangefinder timeout"),
        Field("t_vel_reset", 1, "ticks", "-", "GNSS velocity rejected this long: reset to it"),
        Field("t_pos_reset", 1, "ticks", "-", "GNSS position rejected this long: reset to it"),
        Field("t_hgt_reset", 1, "ticks", "-", "height rejected this long: reset to it"),
        Field("glitch_r2", 1, "m^2", "-", "horizontal variance that resets to GNSS"),
        Field("pos_lim2", 1, "m^2", "-", "horizontal variance limit of a position estimate"),
        Field("vel_lim2", 1, "m^2/s^2", "-", "velocity variance limit of a velocity estimate"),
        Field("hgt_lim2", 1, "m^2", "-", "vertical variance limit of a height estimate"),
        Field("tilt_lim2", 1, "rad^2", "-", "tilt variance limit of an attitude estimate"),
        Field("lpf_a", 1, "-", "-", "gyro low-pass coefficient per tick"),
        Field("rng_min", 1, "m", "-", "rangefinder minimum range"),
        Field("rng_use", 1, "m", "-", "rangefinder used below this range (0: never)"),
        Field("rng_off", 1, "m", "-", "rangefinder height above ground when landed at home"),
        Field("rng_cos", 1, "-", "-", "cosine of the largest tilt the rangefinder is used at"),
        Field("mag_tol", 1, "-", "-", "field norm tolerance, fraction of the aligned norm"),
        Field("hgt_gnss", 1, "-", "-", "1.0: GNSS is the height source (else baro)"),
        Field("r_const", 1, "m^2", "-", "constant-position pseudo-measurement variance"),
        Field("const_every", 1, "ticks", "-", "ticks between constant-position fusions"),
        Field("t_pos_lost", 1, "ticks", "-", "dead reckoning this long: no horizontal position"),
        Field("t_pos_lost_vel", 1, "ticks", "-", "the same with drag aiding the velocity"),
        Field("t_drag_used", 1, "ticks", "-", "a drag group passed within this: velocity aided"),
        Field("t_drag_fail", 1, "ticks", "-", "no drag group passed this long: drag timed out"),
        Field("mag_ofs", 3, "any", "FRD", "compass offset added to the raw field (COMPASS_OFS)"),
        Field("mag_mot", 3, "any/A", "FRD", "added per battery amp (COMPASS_MOT)"),
        Field("mcoef", 1, "1/s", "-", "rotor momentum drag per unit air speed (0: no drag fusion)"),
        Field("bdrag", 2, "1/m", "FRD", "rho / (2 BCOEF) of body x, y (0: no bluff-body drag)"),
        Field("r_drag", 1, "m^2/s^4", "-", "drag specific force variance per fusion"),
        Field("g_drag", 1, "-", "-", "drag gate (sigmas)"),
        Field("q_wind", 1, "m^2/s^3", "-", "wind random walk PSD (while GNSS aids)"),
        Field("p0_wind", 1, "m^2/s^2", "-", "initial wind variance"),
        Field("drag_hmin", 1, "m", "-", "drag fused above this height over home"),
        Field("drag_every", 1, "ticks", "-", "drag window: ticks averaged per fusion"),
        Field("imu_pos", 3, "m", "FRD", "IMU position from the CG (lever arm)"),
    ),
)

# --- the state array -----------------------------------------------------------------------
EST = Layout(
    "est",
    (
        # what the autopilot reads (first, so a kernel can copy one slice)
        Field("quat", 4, "-", "-", "attitude, w first, body (FRD) to NED"),
        Field("vel", 3, "m/s", "NED", "velocity"),
        Field("pos", 3, "m", "NED", "position from home"),
        Field("gyro_bias", 3, "rad/s", "FRD", "gyro bias (subtracted from the gyro)"),
        Field("accel_bias", 3, "m/s^2", "FRD", "accelerometer bias (subtracted)"),
        Field("baro_offset", 1, "m", "-", "baro altitude minus height above home"),
        Field("wind", 2, "m/s", "NE", "wind: the air's velocity over the ground"),
        Field("rates", 3, "rad/s", "FRD", "gyro minus bias over the last tick"),
        Field("rates_lpf", 3, "rad/s", "FRD", "the same, low-passed (gyro_lpf_hz)"),
        Field("accel_ned", 3, "m/s^2", "NED", "kinematic acceleration (gravity included)"),
        Field("status", 1, "-", "-", "EKF_STATUS_FLAGS bits (ST_*)"),
        Field("health", 1, "-", "-", "health and fault bits (H_*)"),
        # reporting
        Field("tick", 1, "ticks", "-", "predictions done"),
        Field("innov_pos", 3, "m", "NED", "last GNSS position innovations"),
        Field("innov_vel", 3, "m/s", "NED", "last GNSS velocity innovations"),
        Field("innov_hgt", 1, "m", "-", "last height innovation (baro, or GNSS D)"),
        Field("innov_mag", 1, "rad", "-", "last heading innovation"),
        Field("innov_rng", 1, "m", "-", "last rangefinder innovation"),
        Field("innov_drag", 2, "m/s^2", "FRD", "last drag innovations (body x, y)"),
        Field("var_pos", 3, "m^2", "NED", "their innovation variances"),
        Field("var_vel", 3, "m^2/s^2", "NED", "..."),
        Field("var_hgt", 1, "m^2", "-", "..."),
        Field("var_mag", 1, "rad^2", "-", "..."),
        Field("var_rng", 1, "m^2", "-", "..."),
        Field("ratio_pos", 1, "-", "-", "GNSS horizontal position test ratio"),
        Field("ratio_vel", 1, "-", "-", "GNSS velocity test ratio"),
        Field("ratio_hgt", 1, "-", "-", "height test ratio"),
        Field("ratio_mag", 1, "-", "-", "heading test ratio"),
        Field("ratio_rng", 1, "-", "-", "rangefinder test ratio"),
        Field("ratio_drag", 1, "-", "-", "drag test ratio"),
        Field("n_drag", 2, "-", "-", "drag groups fused, rejected"),
        Field("n_rej", 5, "-", "-", "rejected: GNSS pos, GNSS vel, height, mag, range"),
        Field("n_reset", 3, "-", "-", "resets to GNSS: position, velocity; height resets"),
        Field("n_fused", 5, "-", "-", "fused: GNSS pos, GNSS vel, height, mag, range"),
        # the timers (ticks of the last event)
        Field("t_last", 11, "ticks", "-", "last tick of each T_* event"),
        # alignment and the covariance accumulators
        Field("align", 7, "-", "-", "samples summed, sums of dvel and dang (FRD)"),
        Field("mag_ref", 4, "-", "-", "last body field before alignment, 1.0 once seen"),
        Field("mag_norm", 1, "any", "-", "field norm at alignment"),
        Field("baro_init", 1, "-", "-", "1.0 once the baro offset is set"),
        Field("acc_n", 1, "ticks", "-", "ticks accumulated since the last covariance step"),
        Field("acc_dt", 1, "s", "-", "their time"),
        Field("acc_r", 9, "s", "-", "sum of R dt (row-major)"),
        Field("acc_dv", 3, "m/s", "NED", "sum of the rotated, bias-corrected delta velocities"),
        Field(
            "drag_acc",
            6,
            "-",
            "FRD",
            "drag window: raw dvel x, y sums (m/s), ticks, rates at its start",
        ),
        Field("dx", N_ERR, "-", "-", "error-state correction of the group being fused"),
        Field("pht", N_ERR, "-", "-", "P H^T scratch"),
        Field("h", N_ERR, "-", "-", "a dense measurement row (the drag fusion's)"),
        Field("ring", 6 * RING, "-", "NED", "per tick: position and velocity increments"),
        Field("const", CONST.size, "-", "-", "constants (CONST layout)"),
    ),
)
(
    E_QUAT,
    E_VEL,
    E_POS,
    E_GB,
    E_AB,
    E_BARO,
    E_WIND,
    E_RATES,
    E_RATES_LPF,
    E_ACC,
    E_STATUS,
    E_HEALTH,
    E_TICK,
    E_IN_POS,
    E_IN_VEL,
    E_IN_HGT,
    E_IN_MAG,
    E_IN_RNG,
    E_IN_DRAG,
    E_VAR_POS,
    E_VAR_VEL,
    E_VAR_HGT,
    E_VAR_MAG,
    E_VAR_RNG,
    E_R_POS,
    E_R_VEL,
    E_R_HGT,
    E_R_MAG,
    E_R_RNG,
    E_R_DRAG,
    E_N_DRAG,
    E_N_REJ,
    E_N_RESET,
    E_N_FUSED,
    E_T_LAST,
    E_ALIGN,
    E_MAG_REF,
    E_MAG_NORM,
    E_BARO_INIT,
    E_ACC_N,
    E_ACC_DT,
    E_ACC_R,
    E_ACC_DV,
    E_DRAG_ACC,
    E_DX,
    E_PHT,
    E_H,
    E_RING,
    E_CONST,
) = EST.starts
N_EST = EST.size
N_OUT = E_TICK + 1  # the head `run` copies per tick: nominal state, outputs, status, the tick

_C = dict(zip((f.name for f in CONST.fields), CONST.starts, strict=True))
K_DT = E_CONST + _C["dt"]
K_COV_EVERY = E_CONST + _C["cov_every"]
K_QG = E_CONST + _C["q_gyro"]
K_QA = E_CONST + _C["q_accel"]
K_QGB = E_CONST + _C["q_gbias"]
K_QAB = E_CONST + _C["q_abias"]
K_QBARO = E_CONST + _C["q_baro"]
K_R_POS_NE = E_CONST + _C["r_pos_ne"]
K_R_POS_D = E_CONST + _C["r_pos_d"]
K_R_VEL_NE = E_CONST + _C["r_vel_ne"]
K_R_VEL_D = E_CONST + _C["r_vel_d"]
K_R_BARO = E_CONST + _C["r_baro"]
K_R_MAG = E_CONST + _C["r_mag"]
K_R_RNG = E_CONST + _C["r_rng"]
K_R_RNG_FRAC = E_CONST + _C["r_rng_frac"]
K_G_POS = E_CONST + _C["g_pos"]
K_G_VEL = E_CONST + _C["g_vel"]
K_G_HGT = E_CONST + _C["g_hgt"]
K_G_MAG = E_CONST + _C["g_mag"]
K_G_RNG = E_CONST + _C["g_rng"]
K_LAG = E_CONST + _C["lag"]
K_DECL = E_CONST + _C["decl"]
K_ALIGN_N = E_CONST + _C["align_n"]
K_P0_TILT = E_CONST + _C["p0_tilt"]
K_P0_YAW = E_CONST + _C["p0_yaw"]
K_P0_VEL = E_CONST + _C["p0_vel"]
K_P0_POS = E_CONST + _C["p0_pos"]
K_P0_GB = E_CONST + _C["p0_gb"]
K_P0_GB_CAL = E_CONST + _C["p0_gb_cal"]
K_P0_AB = E_CONST + _C["p0_ab"]
K_P0_LEVEL = E_CONST + _C["p0_level"]
K_T_GNSS = E_CONST + _C["t_gnss"]
K_T_POS_LOST = E_CONST + _C["t_pos_lost"]
K_T_POS_LOST_VEL = E_CONST + _C["t_pos_lost_vel"]
K_T_DRAG_USED = E_CONST + _C["t_drag_used"]
K_T_DRAG_FAIL = E_CONST + _C["t_drag_fail"]
K_T_BARO = E_CONST + _C["t_baro"]
K_T_MAG = E_CONST + _C["t_mag"]
K_T_RNG = E_CONST + _C["t_rng"]
K_T_VEL_RESET = E_CONST + _C["t_vel_reset"]
K_T_POS_RESET = E_CONST + _C["t_pos_reset"]
K_T_HGT_RESET = E_CONST + _C["t_hgt_reset"]
K_GLITCH_R2 = E_CONST + _C["glitch_r2"]
K_POS_LIM2 = E_CONST + _C["pos_lim2"]
K_VEL_LIM2 = E_CONST + _C["vel_lim2"]
K_HGT_LIM2 = E_CONST + _C["hgt_lim2"]
K_TILT_LIM2 = E_CONST + _C["tilt_lim2"]
K_LPF_A = E_CONST + _C["lpf_a"]
K_RNG_MIN = E_CONST + _C["rng_min"]
K_RNG_USE = E_CONST + _C["rng_use"]
K_RNG_OFF = E_CONST + _C["rng_off"]
K_RNG_COS = E_CONST + _C["rng_cos"]
K_MAG_TOL = E_CONST + _C["mag_tol"]
K_HGT_GNSS = E_CONST + _C["hgt_gnss"]
K_R_CONST = E_CONST + _C["r_const"]
K_CONST_EVERY = E_CONST + _C["const_every"]
K_MAG_OFS = E_CONST + _C["mag_ofs"]
K_MAG_MOT = E_CONST + _C["mag_mot"]
K_MCOEF = E_CONST + _C["mcoef"]
K_R_DRAG = E_CONST + _C["r_drag"]
K_BDRAG = E_CONST + _C["bdrag"]
K_G_DRAG = E_CONST + _C["g_drag"]
K_Q_WIND = E_CONST + _C["q_wind"]
K_P0_WIND = E_CONST + _C["p0_wind"]
K_DRAG_HMIN = E_CONST + _C["drag_hmin"]
K_DRAG_EVERY = E_CONST + _C["drag_every"]
K_IMU_POS = E_CONST + _C["imu_pos"]

# the rejection/fusion counters (offsets into n_rej, n_fused) and the reset counters
N_GNSS_POS, N_GNSS_VEL, N_HGT, N_MAG, N_RNG = 0, 1, 2, 3, 4
R_POS, R_VEL, R_HGT = 0, 1, 2
# the timers (offsets into t_last): the tick each happened last; -1e9 = never
T_GNSS_SEEN, T_POS_OK, T_VEL_OK, T_POS_BAD, T_VEL_BAD = 0, 1, 2, 3, 4
T_BARO_SEEN, T_HGT_OK, T_HGT_BAD, T_MAG_OK, T_RNG_OK = 5, 6, 7, 8, 9
T_DRAG_OK = 10
N_TIMERS = 11
NEVER = -1.0e9

# --- EKF_STATUS_FLAGS (ardupilotmega), the bits EKF_STATUS_REPORT.flags carries ------------------
ST_ATTITUDE = 1
ST_VELOCITY_HORIZ = 2
ST_VELOCITY_VERT = 4
ST_POS_HORIZ_REL = 8
ST_POS_HORIZ_ABS = 16
ST_POS_VERT_ABS = 32
ST_POS_VERT_AGL = 64
ST_CONST_POS_MODE = 128
ST_PRED_POS_HORIZ_REL = 256
ST_PRED_POS_HORIZ_ABS = 512
ST_UNINITIALIZED = 1024
ST_GPS_GLITCHING = 32768

# --- the estimator's own health and fault bits -------------------------------------------------
H_ALIGNED = 1  # attitude initialised from the accelerometer and the magnetometer
H_GNSS_AIDING = 2  # a GNSS position has been fused (absolute aiding started)
H_DEAD_RECKONING = 4  # GNSS timed out: prediction only
H_GNSS_POS_REJECTED = 8  # the last GNSS position failed its gate
H_GNSS_VEL_REJECTED = 16  # the last GNSS velocity failed its gate
H_BARO_TIMEOUT = 32  # no baro sample for baro_timeout_s: GNSS height instead
H_HGT_REJECTED = 64  # the last height measurement failed its gate
H_MAG_TIMEOUT = 128  # no usable magnetometer sample for mag_timeout_s
H_MAG_REJECTED = 256  # the last magnetometer sample failed its gate or its norm check
H_RNG_IN_USE = 512  # the rangefinder was fused within range_timeout_s
H_RNG_REJECTED = 1024  # the last rangefinder sample failed its gate
H_CONST_POS = 2048  # no GNSS yet: holding the position at home (on the ground)
H_GNSS_HEIGHT = 4096  # the height is fused from GNSS (height source GNSS, or baro lost)


class EkfStatus(enum.IntFlag):
    """EKF_STATUS_REPORT.flags (ardupilotmega EKF_STATUS_FLAGS), as the estimator sets them."""

    ATTITUDE = ST_ATTITUDE
    VELOCITY_HORIZ = ST_VELOCITY_HORIZ
    VELOCITY_VERT = ST_VELOCITY_VERT
    POS_HORIZ_REL = ST_POS_HORIZ_REL
    POS_HORIZ_ABS = ST_POS_HORIZ_ABS
    POS_VERT_ABS = ST_POS_VERT_ABS
    POS_VERT_AGL = ST_POS_VERT_AGL
    CONST_POS_MODE = ST_CONST_POS_MODE
    PRED_POS_HORIZ_REL = ST_PRED_POS_HORIZ_REL
    PRED_POS_HORIZ_ABS = ST_PRED_POS_HORIZ_ABS
    UNINITIALIZED = ST_UNINITIALIZED
    GPS_GLITCHING = ST_GPS_GLITCHING


class EstimatorHealth(enum.IntFlag):
    """The estimator's health and fault bits (docs/estimator.md, "Flags")."""

    ALIGNED = H_ALIGNED
    GNSS_AIDING = H_GNSS_AIDING
    DEAD_RECKONING = H_DEAD_RECKONING
    GNSS_POS_REJECTED = H_GNSS_POS_REJECTED
    GNSS_VEL_REJECTED = H_GNSS_VEL_REJECTED
    BARO_TIMEOUT = H_BARO_TIMEOUT
    HGT_REJECTED = H_HGT_REJECTED
    MAG_TIMEOUT = H_MAG_TIMEOUT
    MAG_REJECTED = H_MAG_REJECTED
    RNG_IN_USE = H_RNG_IN_USE
    RNG_REJECTED = H_RNG_REJECTED
    CONST_POS = H_CONST_POS
    GNSS_HEIGHT = H_GNSS_HEIGHT


class HeightSource(enum.Enum):
    """Where the vertical position comes from (EK3_SRC1_POSZ: 1 baro, 3 GPS)."""

    BARO = 1  # baro, with its offset state; GNSS height only while the baro is lost
    GNSS = 3  # GNSS height; the baro still fused, its offset then observable


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """The estimator's tuning. Noise densities are one-sided PSD square roots. Defaults: the IMU
    figures of ../shared/reference/airframe.md section 4.6 inflated for a 300 kg vehicle's
    vibration and the filter's approximations (marked), measurement noises and gates like
    ArduCopter's EKF3 defaults unless said."""

    # process noise
    gyro_noise_rad_s_rt_hz: float = 5.0e-4  # 1.5x the 3.39e-4 of section 4.6 (vibration, coning)
    accel_noise_m_s2_rt_hz: float = 0.05  # 12x section 4.6's 4.0e-3 (vibration, lever arm)
    gyro_bias_rw_rad_s2_rt_hz: float = 1.0e-4  # 2.6x the 3.88e-5 of section 4.6
    accel_bias_rw_m_s3_rt_hz: float = 6.0e-3  # section 4.6 (its Gauss-Markov over t << 300 s)
    baro_offset_rw_m_s_rt_hz: float = 0.02  # 0.5 m of drift over 10 min (section 4.6)
    # measurement noise (1 sigma)
    gnss_pos_ne_noise_m: float = 0.5  # EK3_POSNE_M_NSE 0.5
    gnss_pos_d_noise_m: float = 0.8  # GNSS vertical class
    gnss_vel_ne_noise_m_s: float = 0.2  # EK3_VELNE_M_NSE is 0.3; the GNSS model's 0.1-0.2
    gnss_vel_d_noise_m_s: float = 0.3  # EK3_VELD_M_NSE is 0.5
    baro_noise_m: float = 0.3  # section 4.6's 0.085 m plus drift and rotor wash (EK3: 2.0)
    # heading sigma per 100 Hz sample: wide, so that the heading error the tilt error causes
    # (tan(inclination) x tilt) does not pull the tilt (docs/estimator.md, "Tuning")
    mag_heading_noise_rad: float = 0.2
    range_noise_m: float = 0.03  # rangefinder sigma (the LIDAR-Lite class's 2.5 cm)
    range_noise_per_m: float = 0.0  # and its growth per metre of range
    # innovation gates (sigmas; EK3_*_I_GATE / 100)
    gnss_pos_gate: float = 5.0
    gnss_vel_gate: float = 5.0
    height_gate: float = 5.0
    mag_gate: float = 3.0
    range_gate: float = 5.0
    # sources and geometry
    gnss_lag_s: float = 0.12  # section 4.6; 0 turns the lag compensation off
    mag_declination_rad: float = 0.0  # east positive; the sensor model's home field sets it
    height_source: HeightSource = HeightSource.BARO  # EK3_SRC1_POSZ default 1 (baro)
    range_use_below_m: float = 10.0  # rangefinder fused below this range (0: never)
    range_min_m: float = 0.2  # the rangefinder's minimum range
    range_offset_m: float = 0.0  # its reading (along the vertical) when landed at home
    range_max_tilt_rad: float = 0.35  # not fused beyond this tilt (20 deg)
    mag_norm_tolerance: float = 0.5  # a field norm off by this fraction is a fault
    # the compass calibration the autopilot applies before the fusion (`navigation`): field =
    # raw + compass_ofs + compass_mot_per_a x battery current (COMPASS_OFS, COMPASS_MOT)
    compass_ofs: tuple[float, float, float] = (0.0, 0.0, 0.0)  # FRD, the field's unit
    compass_mot_per_a: tuple[float, float, float] = (0.0, 0.0, 0.0)  # FRD, unit per A
    # alignment and the initial uncertainty
    align_s: float = 0.1  # accelerometer averaged for the levelling
    init_tilt_sigma_rad: float = 0.01  # beyond what the accelerometer bias explains
    init_heading_sigma_rad: float = 0.1
    init_vel_sigma_m_s: float = 0.5
    init_pos_sigma_m: float = 1.0
    init_gyro_bias_sigma_rad_s: float = 0.01  # turn-on sigma 8.7e-3 (section 4.6)
    # after the boot calibration (the mean rate over align_s at rest): the gyro noise averaged
    # over 0.1 s is 1.1e-3 rad/s (3.39e-4 / sqrt(0.1), section 4.6), doubled
    init_gyro_bias_cal_sigma_rad_s: float = 2.0e-3
    init_accel_bias_sigma_m_s2: float = 0.2  # turn-on sigma 0.196 (section 4.6)
    # a level-pad prior: the vehicle boots standing on its gear with a tilt of this sigma, so
    # the levelling shares the horizontal specific force between the tilt and the accelerometer
    # bias (which a hover without yaw turns cannot separate; docs/estimator.md
    # "Initialisation"); 0 (the default): levelled on the accelerometer alone, as EKF3
    boot_level_sigma_rad: float = 0.0
    const_pos_noise_m: float = 0.5  # before the first fix: position held at home (EKF3 0.5)
    const_pos_s: float = 0.1  # its fusion period
    # timeouts, resets and the limits of a usable estimate
    gnss_timeout_s: float = 1.0  # no fix this long: dead reckoning
    # no GNSS position this long: the absolute horizontal position is no longer claimed
    # (EKF_STATUS_REPORT drops POS_HORIZ_ABS, so the EKF failsafe acts); EKF3's
    # posAidLossCritical (AP_NavEKF3_Control.cpp setAidingMode): posRetryTimeNoVel_ms 7 s
    # without velocity aiding, posRetryTimeUseVel_ms 10 s while drag fusion aids the velocity
    # (a drag group passed within drag_used_s, EKF3's minTestTime_ms = 7 s)
    dead_reckoning_limit_s: float = 7.0
    dead_reckoning_vel_limit_s: float = 10.0
    drag_used_s: float = 7.0
    # no drag group passed this long: dragTimeout (EKF3's dragFailTimeLimit_ms); until then
    # the dead-reckoned position is claimed as relative (POS_HORIZ_REL, EKF3's doingWindRelNav)
    drag_fail_s: float = 5.0
    baro_timeout_s: float = 1.0
    mag_timeout_s: float = 1.0
    range_timeout_s: float = 0.5
    gnss_vel_reset_s: float = 5.0  # velocity rejected this long: reset to GNSS
    gnss_pos_reset_s: float = 15.0  # position: longer than a 10 s glitch (EKF3 waits 7 s)
    height_reset_s: float = 5.0
    glitch_radius_m: float = 25.0  # EK3_GLITCH_RAD: a wider position sigma resets to GNSS
    pos_horiz_limit_m: float = 10.0  # horizontal sigma beyond which there is no position
    vel_limit_m_s: float = 2.0  # velocity sigma beyond which there is no velocity
    height_limit_m: float = 5.0  # vertical sigma beyond which there is no height
    tilt_limit_rad: float = 0.1  # tilt sigma beyond which there is no attitude
    # drag fusion (EKF3's FuseDragForces, momentum drag only): in flight the accelerometer's
    # body-horizontal specific force is the rotors' in-plane drag, -mcoef x the air-relative
    # velocity (body axes), which makes the velocity observable without GNSS through two wind
    # states (learnt while GNSS aids, held while dead reckoning); docs/estimator.md "Drag"
    drag_mcoef_per_s: float = 0.0  # EK3_DRAG_MCOEF (0: off); the airframe's in estimator_view
    # EK3_DRAG_BCOEF_X/Y: the body's ballistic coefficient m / CdA (kg/m^2; 0: off), with
    # the bluff-body drag rho |u| u / (2 BCOEF) per axis beside the momentum drag
    drag_bcoef_kg_m2: tuple[float, float] = (0.0, 0.0)
    drag_noise_m_s2: float = 0.2  # EK3_DRAG_M_NSE 0.5: sigma per fusion
    drag_period_s: float = 0.1  # the specific force averaged over this window per fusion
    imu_pos_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # lever arm, [sensors.imu]
    drag_gate: float = 5.0  # EK3_DRAG_I_GATE 500
    wind_noise_m_s2_rt_hz: float = 0.05  # the wind's random walk while GNSS aids
    init_wind_sigma_m_s: float = 5.0  # at the first GNSS fix (wind unknown)
    drag_min_height_m: float = 1.0  # on the gear the ground, not the air, holds the vehicle
    # cost
    cov_every_ticks: int = 4  # covariance predicted every 4 ticks (62.5 Hz at 250 Hz)
    gyro_lpf_hz: float = 40.0  # the filtered rates (rates_lpf)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (math.isfinite(v) and v >= 0.0):
                raise ParamError("EstimatorParams", f.name, v, "a finite value >= 0")
        if self.cov_every_ticks < 1:
            raise ParamError("EstimatorParams", "cov_every_ticks", self.cov_every_ticks, ">= 1")


AIR_DENSITY_KG_M3 = 1.225  # ISA sea level, for the drag fusion's bluff-body term


def constants(params: EstimatorParams, dt_s: float) -> np.ndarray:
    """The CONST block for `params` at the autopilot tick `dt_s` (s)."""
    p = params
    lag = int(round(p.gnss_lag_s / dt_s))
    if lag >= RING:
        raise ParamError(
            "EstimatorParams", "gnss_lag_s", p.gnss_lag_s, f"at most {(RING - 1) * dt_s:.3f} s"
        )

    def ticks(s: float) -> float:
        return float(max(1, int(round(s / dt_s))))

    vals: dict[str, float | tuple[float, ...]] = {
        "dt": dt_s,
        "cov_every": float(p.cov_every_ticks),
        "q_gyro": p.gyro_noise_rad_s_rt_hz**2,
        "q_accel": p.accel_noise_m_s2_rt_hz**2,
        "q_gbias": p.gyro_bias_rw_rad_s2_rt_hz**2,
        "q_abias": p.accel_bias_rw_m_s3_rt_hz**2,
        "q_baro": p.baro_offset_rw_m_s_rt_hz**2,
        "r_pos_ne": p.gnss_pos_ne_noise_m**2,
        "r_pos_d": p.gnss_pos_d_noise_m**2,
        "r_vel_ne": p.gnss_vel_ne_noise_m_s**2,
        "r_vel_d": p.gnss_vel_d_noise_m_s**2,
        "r_baro": p.baro_noise_m**2,
        "r_mag": p.mag_heading_noise_rad**2,
        "r_rng": p.range_noise_m**2,
        "r_rng_frac": p.range_noise_per_m,
        "g_pos": p.gnss_pos_gate,
        "g_vel": p.gnss_vel_gate,
        "g_hgt": p.height_gate,
        "g_mag": p.mag_gate,
        "g_rng": p.range_gate,
        "lag": float(lag),
        "decl": p.mag_declination_rad,
        "align_n": ticks(p.align_s),
        "p0_tilt": p.init_tilt_sigma_rad**2,
        "p0_yaw": p.init_heading_sigma_rad**2,
        "p0_vel": p.init_vel_sigma_m_s**2,
        "p0_pos": p.init_pos_sigma_m**2,
        "p0_gb": p.init_gyro_bias_sigma_rad_s**2,
        "p0_gb_cal": p.init_gyro_bias_cal_sigma_rad_s**2,
        "p0_ab": p.init_accel_bias_sigma_m_s2**2,
        "p0_level": p.boot_level_sigma_rad**2,
        "t_gnss": ticks(p.gnss_timeout_s),
        "t_baro": ticks(p.baro_timeout_s),
        "t_mag": ticks(p.mag_timeout_s),
        "t_rng": ticks(p.range_timeout_s),
        "t_vel_reset": ticks(p.gnss_vel_reset_s),
        "t_pos_reset": ticks(p.gnss_pos_reset_s),
        "t_hgt_reset": ticks(p.height_reset_s),
        "glitch_r2": p.glitch_radius_m**2,
        "pos_lim2": p.pos_horiz_limit_m**2,
        "vel_lim2": p.vel_limit_m_s**2,
        "hgt_lim2": p.height_limit_m**2,
        "tilt_lim2": p.tilt_limit_rad**2,
        "lpf_a": 1.0 - math.exp(-2.0 * math.pi * p.gyro_lpf_hz * dt_s),
        "rng_min": p.range_min_m,
        "rng_use": p.range_use_below_m,
        "rng_off": p.range_offset_m,
        "rng_cos": math.cos(p.range_max_tilt_rad),
        "mag_tol": p.mag_norm_tolerance,
        "hgt_gnss": 1.0 if p.height_source is HeightSource.GNSS else 0.0,
        "r_const": p.const_pos_noise_m**2,
        "const_every": ticks(p.const_pos_s),
        "t_pos_lost": ticks(p.dead_reckoning_limit_s),
        "t_pos_lost_vel": ticks(p.dead_reckoning_vel_limit_s),
        "t_drag_used": ticks(p.drag_used_s),
        "t_drag_fail": ticks(p.drag_fail_s),
        "mag_ofs": p.compass_ofs,
        "mag_mot": p.compass_mot_per_a,
        "mcoef": p.drag_mcoef_per_s,
        "r_drag": p.drag_noise_m_s2**2,
        "bdrag": tuple(0.5 * AIR_DENSITY_KG_M3 / b if b > 0.0 else 0.0 for b in p.drag_bcoef_kg_m2),
        "g_drag": p.drag_gate,
        "q_wind": p.wind_noise_m_s2_rt_hz**2,
        "p0_wind": p.init_wind_sigma_m_s**2,
        "drag_hmin": p.drag_min_height_m,
        "drag_every": ticks(p.drag_period_s),
        "imu_pos": p.imu_pos_frd_m,
    }
    out = np.zeros(CONST.size)
    for f, at in zip(CONST.fields, CONST.starts, strict=True):
        out[at : at + f.size] = vals[f.name]
    return out
