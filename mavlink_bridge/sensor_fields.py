"""The sensor and estimator messages' fields, in ArduCopter's units, from the typed samples of
the sensor models (`sitl.physics.sensors.bank`) and the estimator (`sitl.autopilot.
estimator_view`): RAW_IMU, SCALED_IMU2, SCALED_PRESSURE, GPS_RAW_INT, EKF_STATUS_REPORT,
VIBRATION, DISTANCE_SENSOR, RANGEFINDER, SIMSTATE and SIM_STATE. Each function gives the
arguments of pymavlink's `<name>_encode` in order; they only format (every number comes from a
model), and every float that becomes an integer field is clamped (`wire.clamp_int`).

Units (ArduPilot's GCS_Common.cpp): accelerations in milli-g (1 g = 9.80665 m/s^2), rates in
mrad/s, the field in milligauss, temperatures in centidegrees Celsius, pressure in hPa,
positions in 1e-7 degrees and millimetres, speeds in cm/s, accuracies in mm and mm/s.
"""

from __future__ import annotations

import math
from typing import Any

from mavlink_bridge.wire import INT32_MAX, UINT16_MAX, clamp_int, mavlink
from sitl.physics.sensors.layout import RangefinderStatus

G = 9.80665
INT16 = 32767


def _i16(value: float) -> int:
    return clamp_int(value, -INT16, INT16, 0)


def _mg(a: tuple[float, float, float]) -> tuple[int, int, int]:
    return (_i16(a[0] * 1000.0 / G), _i16(a[1] * 1000.0 / G), _i16(a[2] * 1000.0 / G))


def _mrad(w: tuple[float, float, float]) -> tuple[int, int, int]:
    return (_i16(w[0] * 1000.0), _i16(w[1] * 1000.0), _i16(w[2] * 1000.0))


def _mgauss(f: tuple[float, float, float]) -> tuple[int, int, int]:
    return (_i16(f[0]), _i16(f[1]), _i16(f[2]))


def _cdeg_c(kelvin: float) -> int:
    return _i16((kelvin - 273.15) * 100.0)


def raw_imu(time_us: int, imu: Any, mag: Any, temperature_k: float) -> tuple[Any, ...]:
    """RAW_IMU: the IMU's latest sample and the magnetometer's (ArduPilot sends scaled units)."""
    return (
        time_us, *_mg(imu.accel_frd_m_s2), *_mrad(imu.gyro_frd_rad_s),
        *_mgauss(mag.field_frd_mgauss), 0, _cdeg_c(temperature_k),
    )  # fmt: skip


def scaled_imu2(time_us: int, imu: Any, mag: Any, temperature_k: float) -> tuple[Any, ...]:
    """SCALED_IMU2: the same units as RAW_IMU, the boot time in ms."""
    return (
        time_us // 1000, *_mg(imu.accel_frd_m_s2), *_mrad(imu.gyro_frd_rad_s),
        *_mgauss(mag.field_frd_mgauss), _cdeg_c(temperature_k),
    )  # fmt: skip


def scaled_pressure(time_us: int, baro: Any) -> tuple[Any, ...]:
    """SCALED_PRESSURE: absolute pressure (hPa) and temperature (cdegC); no airspeed sensor."""
    return (time_us // 1000, baro.pressure_pa / 100.0, 0.0, _cdeg_c(baro.temperature_k), 0)


def gps_raw_int(time_us: int, gnss: Any, origin: Any) -> tuple[Any, ...]:
    """GPS_RAW_INT from the GNSS model's last fix: its position (NED from home, made geodetic by
    the vehicle's tangent plane), velocity, fix, satellites, dilutions and accuracies."""
    n, e, d = gnss.pos_ned_m
    lat, lon, alt = origin.to_geodetic(n, e, d)
    vn, ve, _ = gnss.vel_ned_m_s
    gs = math.hypot(vn, ve)
    cog = clamp_int(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0, 0, 35999, 0)
    return (
        time_us,
        int(gnss.fix),  # FixType has GPS_FIX_TYPE's numbers
        clamp_int(lat * 1e7, -INT32_MAX, INT32_MAX, 0),
        clamp_int(lon * 1e7, -INT32_MAX, INT32_MAX, 0),
        clamp_int(alt * 1000.0, -INT32_MAX, INT32_MAX, 0),
        clamp_int(gnss.hdop * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
        clamp_int(gnss.vdop * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
        clamp_int(gs * 100.0, 0, UINT16_MAX - 1, 0),
        cog if gs > 0.2 else UINT16_MAX,
        clamp_int(gnss.numsats, 0, 254, 255),
        clamp_int(alt * 1000.0, -INT32_MAX, INT32_MAX, 0),  # no geoid model: AMSL = ellipsoid
        clamp_int(gnss.h_acc_m * 1000.0, 0, INT32_MAX, 0),
        clamp_int(gnss.v_acc_m * 1000.0, 0, INT32_MAX, 0),
        clamp_int(gnss.s_acc_m_s * 1000.0, 0, INT32_MAX, 0),
        0,
        0,
    )


def ekf_status_report(report: Any) -> tuple[Any, ...]:
    """EKF_STATUS_REPORT: the flags and the square roots of the test ratios, as EKF3 sends."""
    return (
        int(report.flags),
        float(report.velocity_variance),
        float(report.pos_horiz_variance),
        float(report.pos_vert_variance),
        float(report.compass_variance),
        float(report.terrain_alt_variance),
        0.0,
    )


def vibration(
    time_us: int, vibe_m_s2: tuple[float, float, float], clips: tuple[int, ...]
) -> tuple[Any, ...]:
    """VIBRATION: the accelerometer's vibration levels (m/s^2) and clipping counts."""
    return (time_us, *(float(v) for v in vibe_m_s2), *(min(int(c), 2**32 - 1) for c in clips))


def distance_sensor(time_us: int, rf: Any, min_m: float, max_m: float) -> tuple[Any, ...]:
    """DISTANCE_SENSOR for the downward rangefinder (laser, pitch 270: facing down)."""
    good = rf.status is RangefinderStatus.GOOD
    return (
        time_us // 1000,
        clamp_int(min_m * 100.0, 0, UINT16_MAX - 1, 0),
        clamp_int(max_m * 100.0, 0, UINT16_MAX - 1, 0),
        clamp_int(rf.distance_m * 100.0, 0, UINT16_MAX - 1, 0),
        mavlink.MAV_DISTANCE_SENSOR_LASER,
        0,
        mavlink.MAV_SENSOR_ROTATION_PITCH_270,
        255,
        0.0,
        0.0,
        (0.0, 0.0, 0.0, 0.0),
        100 if good else 1,
    )


def rangefinder(rf: Any) -> tuple[Any, ...]:
    """RANGEFINDER (ardupilotmega): the distance (m) and the sensor's voltage (none here)."""
    return (float(rf.distance_m), 0.0)


def simstate(state: Any, origin: Any) -> tuple[Any, ...]:
    """SIMSTATE (ardupilotmega): the truth, ArduPilot SITL's own message."""
    lat, lon, _ = origin.to_geodetic(*state.pos_ned_m)
    r, p, y = state.euler_rad
    a, w = state.specific_force_frd_m_s2, state.rates_frd_rad_s
    return (
        r, p, y, a[0], a[1], a[2], w[0], w[1], w[2],
        clamp_int(lat * 1e7, -INT32_MAX, INT32_MAX, 0), clamp_int(lon * 1e7, -INT32_MAX, INT32_MAX, 0),
    )  # fmt: skip


def sim_state(state: Any, origin: Any) -> tuple[Any, ...]:
    """SIM_STATE (common): the truth with its quaternion and NED velocity."""
    lat, lon, alt = origin.to_geodetic(*state.pos_ned_m)
    q, (r, p, y) = state.q_body_to_ned, state.euler_rad
    a, w, v = state.specific_force_frd_m_s2, state.rates_frd_rad_s, state.vel_ned_m_s
    return (
        q[0], q[1], q[2], q[3], r, p, y, a[0], a[1], a[2], w[0], w[1], w[2],
        lat, lon, alt, 0.0, 0.0, v[0], v[1], v[2],
        clamp_int(lat * 1e7, -INT32_MAX, INT32_MAX, 0), clamp_int(lon * 1e7, -INT32_MAX, INT32_MAX, 0),
    )  # fmt: skip
