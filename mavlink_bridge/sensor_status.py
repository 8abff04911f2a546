"""SYS_STATUS's sensor bits (onboard_control_sensors_present / _enabled / _health) from the
sensor models and the estimator, as ArduPilot's GCS_MAVLINK::update_sensor_status_flags and
ArduCopter's own additions set them:

- 3D_GYRO, 3D_ACCEL: present and enabled; healthy while the IMU samples.
- 3D_MAG: present and enabled (a compass is configured); healthy while it gives samples (none
  for 0.5 s: unhealthy, AP_Compass's timeout; SIM_MAG1_FAIL 1 stops them) and, on the
  estimate (AHRS_EKF_TYPE 3), while the estimator neither rejects nor times out its heading.
- ABSOLUTE_PRESSURE: present and enabled; healthy while the baro samples (0.5 s, AP_Baro's
  timeout; SIM_BARO_DISABLE 1 stops it) and, on the estimate, while the estimator does not
  reject or time out the baro height.
- GPS: present and enabled while the receiver reports anything (fix above NO_GPS); healthy
  with a 3D fix (AP_GPS's default minimum) and, on the estimate, while the estimator fuses it
  (neither its position nor its velocity rejected). SIM_GPS1_ENABLE 0 drops the fix.
- LASER_POSITION: the downward rangefinder, present and enabled; healthy while it has data
  (RangeFinder::has_data: connected and sampling, in range or not) and, on the estimate, not
  rejected by the estimator.
- AHRS: present and enabled; healthy on the truth (AHRS_EKF_TYPE 10, as ArduPilot's SITL
  AHRS); on the estimate, while the estimator is aligned, has its attitude and its variances
  are under FS_EKF_THRESH (ekf_check.cpp's rule).
- MOTOR_OUTPUTS, BATTERY: present, enabled, healthy (their failures have events of their own);
  PREARM_CHECK: present and enabled, healthy when the vehicle is armable.
"""

from __future__ import annotations

from typing import Any

from mavlink_bridge.wire import mavlink
from sitl.autopilot.estimator_layout import EkfStatus, EkfType, EstimatorHealth
from sitl.autopilot.estimator_view import ekf_variance_bad
from sitl.physics.sensors.layout import FixType, RangefinderStatus

_m = mavlink
GYRO = _m.MAV_SYS_STATUS_SENSOR_3D_GYRO
ACCEL = _m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
MAG = _m.MAV_SYS_STATUS_SENSOR_3D_MAG
BARO = _m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
GPS = _m.MAV_SYS_STATUS_SENSOR_GPS
RANGEFINDER = _m.MAV_SYS_STATUS_SENSOR_LASER_POSITION
AHRS = _m.MAV_SYS_STATUS_AHRS
PREARM = _m.MAV_SYS_STATUS_PREARM_CHECK
# always present, enabled and healthy here
_ALWAYS = _m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | _m.MAV_SYS_STATUS_SENSOR_BATTERY
_FIXED = GYRO | ACCEL | MAG | BARO | RANGEFINDER | AHRS | _ALWAYS | PREARM

SAMPLE_TIMEOUT_US = 500_000  # AP_Baro's and AP_Compass's health timeouts (0.5 s)
_NO_DATA = (RangefinderStatus.NOT_CONNECTED, RangefinderStatus.NO_DATA)
_GNSS_REJECTED = EstimatorHealth.GNSS_POS_REJECTED | EstimatorHealth.GNSS_VEL_REJECTED
_MAG_REJECTED = EstimatorHealth.MAG_REJECTED | EstimatorHealth.MAG_TIMEOUT


def ekf_type(vehicle: Any) -> EkfType:
    """AHRS_EKF_TYPE in effect (the vehicle's autopilot parameters): where the loops' view of
    the vehicle comes from, the estimate (NAVEKF3) or the plant's truth (SITL)."""
    return EkfType(vehicle.ap.ahrs_ekf_type)


def _ekf_thresh(vehicle: Any) -> float:
    """FS_EKF_THRESH where the autopilot has it, else ArduCopter's default 0.8."""
    return float(getattr(vehicle.ap, "fs_ekf_thresh", 0.8))


def sensor_bits(vehicle: Any, armable: bool) -> tuple[int, int, int]:
    """(present, enabled, health) of SYS_STATUS for `vehicle` (a `sitl.vehicle.facade.Vehicle`)
    now; `armable`: the prearm checks pass."""
    bank = vehicle.sensors
    now_us = vehicle.time_us
    on_estimate = ekf_type(vehicle) is EkfType.NAVEKF3
    est = vehicle.estimator
    h = est.health if on_estimate else EstimatorHealth(0)
    gnss = bank.gnss()
    present = _FIXED | (GPS if gnss.fix > FixType.NO_GPS else 0)
    health = _ALWAYS | (PREARM if armable else 0)
    if now_us - bank.imu().time_us < SAMPLE_TIMEOUT_US:
        health |= GYRO | ACCEL
    if now_us - bank.mag().time_us < SAMPLE_TIMEOUT_US and not h & _MAG_REJECTED:
        health |= MAG
    baro_rejected = h & EstimatorHealth.BARO_TIMEOUT or (
        h & EstimatorHealth.HGT_REJECTED and not h & EstimatorHealth.GNSS_HEIGHT
    )
    if now_us - bank.baro().time_us < SAMPLE_TIMEOUT_US and not baro_rejected:
        health |= BARO
    if gnss.fix >= FixType.FIX_3D and not h & _GNSS_REJECTED:
        health |= GPS
    if bank.rangefinder().status not in _NO_DATA and not h & EstimatorHealth.RNG_REJECTED:
        health |= RANGEFINDER
    if not on_estimate or (
        est.health & EstimatorHealth.ALIGNED
        and est.status & EkfStatus.ATTITUDE
        and not ekf_variance_bad(est.status_report(), _ekf_thresh(vehicle))
    ):
        health |= AHRS
    return present, present, health
