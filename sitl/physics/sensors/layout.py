"""The sensors' array layouts: the truth they read, their parameters (runtime-settable slots,
faults included), their state and their outputs. Index constants are plain module ints, frozen
into the compiled functions as sitl/physics/layout.py's are.

Frames: NED world, FRD body, quaternion w first body -> NED (`sitl.rotations`). Rotor order is
the paper's (1..6 upper, 7..12 lower; index = number - 1).
"""

from __future__ import annotations

from enum import IntEnum

from sitl.physics.airframe import N_ROTORS
from sitl.physics.layout import Field, Layout


class Sensor(IntEnum):
    """The sensors, in the order of their random streams, flags and counters."""

    IMU = 0
    GNSS = 1
    BARO = 2
    MAG = 3
    RANGEFINDER = 4


N_SENSORS = len(Sensor)
# The random streams: one per sensor (row s = Sensor s), then two more of the IMU's: its fault
# noise (SIM_ACC1_RND / SIM_GYR1_RND), read only while that fault is set, so that the fault never
# shifts the IMU's own noise, and its biases' driving noise, read every `imu_bias_period` ticks.
IMU_FAULT_STREAM = N_SENSORS
IMU_BIAS_STREAM = N_SENSORS + 1
N_STREAMS = N_SENSORS + 2
# standard normals each sample takes from its stream (fixed: reruns are identical)
DRAWS = (6, 9, 4, 3, 1, 6, 6)
IMU_DRAWS, GNSS_DRAWS, BARO_DRAWS, MAG_DRAWS, RNG_DRAWS, IMU_FAULT_DRAWS, IMU_BIAS_DRAWS = DRAWS
IMU_BIAS_HZ = 100  # the biases' update rate (they change over minutes: 10 ms steps are exact)
RING = 512  # GNSS ring buffer length in ticks: the lag must be fewer ticks than this
# The vibration metric's two low-pass corners (ArduPilot's AP_InertialSensor:
# AP_INERTIAL_SENSOR_ACCEL_VIBE_FLOOR_FILT_HZ and AP_INERTIAL_SENSOR_ACCEL_VIBE_FILT_HZ)
VIBE_FLOOR_HZ = 5.0
VIBE_HZ = 2.0


class FixType(IntEnum):
    """GNSS fix, as MAVLink's GPS_FIX_TYPE."""

    NO_GPS = 0
    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3


class MagFail(IntEnum):
    """SIM_MAG1_FAIL, as ArduPilot's AP_Compass_SITL: no data, or a frozen reading."""

    OK = 0
    NO_DATA = 1
    FROZEN = 2


class RangefinderStatus(IntEnum):
    """As ArduPilot's RangeFinder::Status."""

    NOT_CONNECTED = 0
    NO_DATA = 1
    OUT_OF_RANGE_LOW = 2
    OUT_OF_RANGE_HIGH = 3
    GOOD = 4


# --- the truth: what the plant passes at the end of each tick --------------------------------
TRUTH = Layout(
    "sensor_truth",
    (
        Field("time_us", 1, "us", "-", "sim time at the end of the tick (a whole number)"),
        Field("pos_ned_m", 3, "m", "NED", "CG position from home"),
        Field("vel_ned_m_s", 3, "m/s", "NED", "CG velocity"),
        Field("q_body_to_ned", 4, "-", "-", "attitude, w first"),
        Field("rates_frd_rad_s", 3, "rad/s", "FRD", "body rates"),
        Field("sf_frd_m_s2", 3, "m/s^2", "FRD", "specific force at the CG (force but gravity / m)"),
        Field("rate_accel_frd_rad_s2", 3, "rad/s^2", "FRD", "angular acceleration"),
        Field("rotor_speed_rad_s", N_ROTORS, "rad/s", "-", "rotor speeds"),
        Field("rotor_thrust_n", N_ROTORS, "N", "-", "rotor thrusts"),
        Field("motor_current_a", N_ROTORS, "A", "-", "motor currents"),
        Field("height_agl_m", 1, "m", "-", "CG height above the ground, up positive"),
    ),
)
U_TIME, U_POS, U_VEL, U_QUAT, U_RATES, U_SF, U_ALPHA, U_SPEED, U_THRUST, U_CURRENT, U_HAGL = (
    TRUTH.starts
)
U_SIZE = TRUTH.size

# --- parameters: derived coefficients and fault slots, written by SensorBank ------------------
PARAMS = Layout(
    "sensor_params",
    (
        Field("dt_s", 1, "s", "-", "physics tick"),
        Field("dt_us", 1, "us", "-", "physics tick"),
        Field("imu_pos", 3, "m", "FRD", "IMU place from the CG"),
        Field("gyro_white", 1, "rad/s", "-", "white noise per sample: N sqrt(f_s)"),
        Field("imu_bias_period", 1, "ticks", "-", "ticks between bias updates"),
        Field("gyro_phi", 1, "-", "-", "bias Gauss-Markov factor exp(-dt_b/tau)"),
        Field("gyro_drive", 1, "rad/s", "-", "bias Gauss-Markov step sigma"),
        Field("gyro_scale", 3, "-", "FRD", "scale factor error"),
        Field("gyro_range", 1, "rad/s", "-", "saturation"),
        Field("gyro_lsb", 1, "rad/s", "-", "quantisation step (0: none)"),
        Field("gyro_lp", 1, "-", "-", "sampling filter gain 1 - exp(-2 pi bw dt)"),
        Field("accel_white", 1, "m/s^2", "-", "white noise per sample"),
        Field("accel_phi", 1, "-", "-", "bias Gauss-Markov factor"),
        Field("accel_drive", 1, "m/s^2", "-", "bias Gauss-Markov step sigma"),
        Field("accel_scale", 3, "-", "FRD", "scale factor error"),
        Field("accel_range", 1, "m/s^2", "-", "saturation"),
        Field("accel_lsb", 1, "m/s^2", "-", "quantisation step (0: none)"),
        Field("accel_lp", 1, "-", "-", "sampling filter gain"),
        Field("vib_accel", 1, "m/s^2/N", "-", "vibration amplitude per N of thrust"),
        Field("vib_gyro", 1, "rad/s/N", "-", "vibration amplitude per N of thrust"),
        Field("vib_axial", 1, "-", "-", "body-z / in-plane vibration amplitude"),
        Field("imbalance", N_ROTORS, "-", "-", "per-rotor imbalance factor"),
        Field("accel_bias_x", 3, "m/s^2", "FRD", "fault: extra bias (SIM_ACC1_BIAS_*)"),
        Field("gyro_bias_x", 3, "rad/s", "FRD", "fault: extra bias (SIM_GYR1_BIAS_*)"),
        Field("accel_rnd", 1, "m/s^2", "-", "fault: uniform noise amplitude (SIM_ACC1_RND)"),
        Field("gyro_rnd", 1, "rad/s", "-", "fault: uniform noise amplitude (SIM_GYR1_RND)"),
        Field(
            "vib_freq", 3, "Hz", "FRD", "fault: sine of *_rnd amplitude per axis (SIM_VIB_FREQ_*)"
        ),
        Field("gnss_period", 1, "ticks", "-", "ticks between samples (SIM_GPS1_HZ)"),
        Field("gnss_lag", 1, "ticks", "-", "latency (SIM_GPS1_LAG_MS)"),
        Field("gnss_lock_us", 1, "us", "-", "no fix before this time (SIM_GPS1_LCKTIME)"),
        Field("gnss_enable", 1, "-", "-", "fault: 0 = GNSS lost (SIM_GPS1_ENABLE)"),
        Field("gnss_glitch", 3, "m", "NED", "fault: position offset (SIM_GPS1_GLTCH_*)"),
        Field("gnss_noise_scale", 1, "-", "-", "fault: noise multiplier"),
        Field("gnss_wander", 1, "m", "-", "fault: circular wander radius (SIM_GPS1_NOISE)"),
        Field("gnss_numsats", 1, "-", "-", "satellites (SIM_GPS1_NUMSATS)"),
        Field("gnss_numsats_ref", 1, "-", "-", "satellites at which hdop, vdop hold"),
        Field("gnss_uere", 1, "m", "-", "user equivalent range error"),
        Field("gnss_hdop", 1, "-", "-", "hdop at numsats_ref"),
        Field("gnss_vdop", 1, "-", "-", "vdop at numsats_ref"),
        Field("gnss_tau", 1, "s", "-", "drift correlation time"),
        Field("gnss_white_xy", 1, "m/rt_Hz", "-", "white position noise density"),
        Field("gnss_white_z", 1, "m/rt_Hz", "-", "white position noise density"),
        Field("gnss_vel_xy", 1, "m/s", "-", "velocity noise per sample"),
        Field("gnss_vel_z", 1, "m/s", "-", "velocity noise per sample"),
        Field("baro_period", 1, "ticks", "-", "ticks between samples"),
        Field("baro_noise", 1, "Pa", "-", "white noise per sample"),
        Field("baro_walk", 1, "m/rt_s", "-", "altitude random-walk density"),
        Field("baro_rnd", 1, "m", "-", "fault: uniform altitude noise (SIM_BARO_RND)"),
        Field("baro_drift_rate", 1, "m/s", "-", "fault: altitude drift rate (SIM_BARO_DRIFT)"),
        Field("baro_disable", 1, "-", "-", "fault: 1 = no samples (SIM_BARO_DISABLE)"),
        Field("baro_temp_offset", 1, "K", "-", "temperature above ISA"),
        Field("baro_temp_sigma", 1, "K", "-", "temperature wander"),
        Field("baro_temp_tau", 1, "s", "-", "its correlation time"),
        Field("home_alt", 1, "m", "-", "home altitude above mean sea level"),
        Field("mag_period", 1, "ticks", "-", "ticks between samples"),
        Field("mag_field", 3, "mgauss", "NED", "Earth's field at home"),
        Field("mag_noise", 1, "mgauss", "-", "white noise per sample"),
        Field("mag_hard", 3, "mgauss", "FRD", "hard-iron offset"),
        Field("mag_soft", 9, "-", "FRD", "soft-iron matrix, row-major"),
        Field("mag_per_amp", 3, "mgauss/A", "FRD", "interference per A of total current"),
        Field("mag_fail", 1, "-", "-", "fault: MagFail (SIM_MAG1_FAIL)"),
        Field("rng_period", 1, "ticks", "-", "ticks between samples"),
        Field("rng_min", 1, "m", "-", "shortest distance"),
        Field("rng_max", 1, "m", "-", "longest distance"),
        Field("rng_noise", 1, "m", "-", "white noise per sample"),
        Field("rng_pos", 3, "m", "FRD", "rangefinder place from the CG"),
        Field("vibe_floor_gain", 1, "-", "-", "vibration floor low-pass gain (VIBE_FLOOR_HZ)"),
        Field("vibe_gain", 1, "-", "-", "vibration low-pass gain of the squares (VIBE_HZ)"),
    ),
)
(
    P_DT, P_DT_US, P_IMU_POS,
    P_G_WHITE, P_BIAS_PERIOD, P_G_PHI, P_G_DRIVE, P_G_SCALE, P_G_RANGE, P_G_LSB, P_G_LP,
    P_A_WHITE, P_A_PHI, P_A_DRIVE, P_A_SCALE, P_A_RANGE, P_A_LSB, P_A_LP,
    P_VIB_A, P_VIB_G, P_VIB_AXIAL, P_IMBALANCE,
    P_A_BIAS_X, P_G_BIAS_X, P_A_RND, P_G_RND, P_VIB_FREQ,
    P_GNSS_PERIOD, P_GNSS_LAG, P_GNSS_LOCK_US, P_GNSS_ENABLE, P_GNSS_GLITCH, P_GNSS_SCALE,
    P_GNSS_WANDER, P_GNSS_SATS, P_GNSS_SATS_REF, P_GNSS_UERE, P_GNSS_HDOP, P_GNSS_VDOP,
    P_GNSS_TAU, P_GNSS_WHITE_XY, P_GNSS_WHITE_Z, P_GNSS_VEL_XY, P_GNSS_VEL_Z,
    P_BARO_PERIOD, P_BARO_NOISE, P_BARO_WALK, P_BARO_RND, P_BARO_DRIFT_RATE, P_BARO_DISABLE,
    P_BARO_T_OFS, P_BARO_T_SIGMA, P_BARO_T_TAU, P_HOME_ALT,
    P_MAG_PERIOD, P_MAG_FIELD, P_MAG_NOISE, P_MAG_HARD, P_MAG_SOFT, P_MAG_PER_A, P_MAG_FAIL,
    P_RNG_PERIOD, P_RNG_MIN, P_RNG_MAX, P_RNG_NOISE, P_RNG_POS, P_VIBE_FLOOR_GAIN, P_VIBE_GAIN,
) = PARAMS.starts  # fmt: skip
P_SIZE = PARAMS.size

# --- state: what the models carry from tick to tick -------------------------------------------
STATE = Layout(
    "sensor_state",
    (
        Field("started", 1, "-", "-", "1.0 after the first tick (filters and ring filled)"),
        Field("gyro_on", 3, "rad/s", "FRD", "turn-on bias (drawn once)"),
        Field("accel_on", 3, "m/s^2", "FRD", "turn-on bias (drawn once)"),
        Field("gyro_gm", 3, "rad/s", "FRD", "Gauss-Markov bias"),
        Field("accel_gm", 3, "m/s^2", "FRD", "Gauss-Markov bias"),
        Field("gyro_lp", 3, "rad/s", "FRD", "sampling filter state"),
        Field("accel_lp", 3, "m/s^2", "FRD", "sampling filter state"),
        Field("rotor_cs", 2 * N_ROTORS, "-", "-", "per rotor cos, sin of its angle (vibration)"),
        Field("gnss_drift", 3, "-", "NED", "GNSS drift, unit stationary variance"),
        Field("gnss_pos", 3, "m", "NED", "last position output (held without a fix)"),
        Field("gnss_vel", 3, "m/s", "NED", "last velocity output"),
        Field("baro_walk", 1, "m", "-", "altitude random walk"),
        Field("baro_drift", 1, "m", "-", "altitude drift from the drift rate"),
        Field("baro_temp", 1, "-", "-", "temperature wander, unit stationary variance"),
        Field("mag_last", 3, "mgauss", "FRD", "last good reading (MagFail.FROZEN holds it)"),
        Field("ring", 6 * RING, "-", "NED", "GNSS truth history: per tick pos (m), vel (m/s)"),
        Field("vibe_floor", 3, "m/s^2", "FRD", "accelerometer low-passed at VIBE_FLOOR_HZ"),
        Field("vibe_sq", 3, "m^2/s^4", "FRD", "(accel - floor)^2 low-passed at VIBE_HZ"),
    ),
)
(
    Z_STARTED, Z_G_ON, Z_A_ON, Z_G_GM, Z_A_GM, Z_G_LP, Z_A_LP, Z_ROTOR_CS, Z_GNSS_DRIFT, Z_GNSS_POS,
    Z_GNSS_VEL, Z_BARO_WALK, Z_BARO_DRIFT, Z_BARO_TEMP, Z_MAG_LAST, Z_RING, Z_VIBE_FLOOR,
    Z_VIBE_SQ,
) = STATE.starts  # fmt: skip
Z_SIZE = STATE.size

# --- outputs: each sensor's latest sample, its flags and counters ------------------------------
OUTPUT = Layout(
    "sensor_output",
    (
        Field("new", N_SENSORS, "-", "-", "1.0 if the sensor sampled on the last tick"),
        Field("count", N_SENSORS, "-", "-", "samples since the reader zeroed it"),
        Field("imu_time_us", 1, "us", "-", "time of the latest IMU sample"),
        Field("gyro", 3, "rad/s", "FRD", "latest gyro sample"),
        Field("accel", 3, "m/s^2", "FRD", "latest accelerometer sample (specific force)"),
        Field("dangle", 3, "rad", "FRD", "sum of gyro x dt since the reader zeroed it"),
        Field("dvel", 3, "m/s", "FRD", "sum of accel x dt since the reader zeroed it"),
        Field("imu_dt", 1, "s", "-", "time those sums cover"),
        Field("gnss_time_us", 1, "us", "-", "time the latest GNSS sample arrived"),
        Field("fix", 1, "-", "-", "FixType"),
        Field("numsats", 1, "-", "-", "satellites used"),
        Field("gnss_pos", 3, "m", "NED", "position from home (the truth of lag ago + errors)"),
        Field("gnss_vel", 3, "m/s", "NED", "velocity"),
        Field("hdop", 1, "-", "-", "horizontal dilution of precision"),
        Field("vdop", 1, "-", "-", "vertical dilution of precision"),
        Field("h_acc", 1, "m", "-", "horizontal accuracy, 1 sigma radius: hdop x uere"),
        Field("v_acc", 1, "m", "-", "vertical accuracy, 1 sigma: vdop x uere"),
        Field("s_acc", 1, "m/s", "-", "speed accuracy, 1 sigma"),
        Field("baro_time_us", 1, "us", "-", "time of the latest baro sample"),
        Field("pressure", 1, "Pa", "-", "static pressure"),
        Field("baro_temp", 1, "K", "-", "sensor temperature"),
        Field("baro_alt", 1, "m", "-", "altitude above MSL from the pressure (inverse ISA)"),
        Field("mag_time_us", 1, "us", "-", "time of the latest magnetometer sample"),
        Field("mag", 3, "mgauss", "FRD", "magnetic field"),
        Field("rng_time_us", 1, "us", "-", "time of the latest rangefinder sample"),
        Field("rng_dist", 1, "m", "-", "distance along the body's down axis"),
        Field("rng_status", 1, "-", "-", "RangefinderStatus"),
        Field("accel_clips", 1, "-", "-", "accelerometer samples with an axis at its range"),
    ),
)
(
    Y_NEW, Y_COUNT, Y_IMU_T, Y_GYRO, Y_ACCEL, Y_DANGLE, Y_DVEL, Y_IMU_DT,
    Y_GNSS_T, Y_FIX, Y_SATS, Y_GNSS_POS, Y_GNSS_VEL, Y_HDOP, Y_VDOP, Y_HACC, Y_VACC, Y_SACC,
    Y_BARO_T, Y_PRESS, Y_BARO_TEMP, Y_BARO_ALT, Y_MAG_T, Y_MAG, Y_RNG_T, Y_RNG_DIST, Y_RNG_STATUS,
    Y_CLIPS,
) = OUTPUT.starts  # fmt: skip
Y_SIZE = OUTPUT.size

# The sensors' arrays in the tail of the plant's work array (sitl.physics.sense), from its
# W_SENS_AT: truth, parameters, state, then these
Y_FROM = U_SIZE + P_SIZE + Z_SIZE  # the outputs' offset
AT_FROM = Y_FROM + Y_SIZE  # the unread indices' offset
RND_FROM = AT_FROM + N_STREAMS  # the random blocks' offset
