"""The sensor, estimator and truth streams and the sensor faults over real loopback UDP, with
pymavlink as the ground station (issue 15, items 4 and 5 on the wire).

One simulator at --speed 10 serves the module (streams and intervals run in sim time, so the
rates are measured on the messages' own sim-time stamps, not the wall clock). Every test that
depends on where ATTITUDE and the positions come from sets AHRS_EKF_TYPE itself, and every
fault is set back before the test ends.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration
M = mavutil.mavlink

# The new streams' default rates (Hz; docs/mavlink.md, "Sensor streams") and GPS_RAW_INT's
RATES = {
    "RAW_IMU": 2,
    "SCALED_IMU2": 2,
    "SCALED_PRESSURE": 2,
    "GPS_RAW_INT": 5,
    "SYS_STATUS": 2,
    "EKF_STATUS_REPORT": 3,
    "VIBRATION": 3,
    "DISTANCE_SENSOR": 3,
    "RANGEFINDER": 3,
    "SIMSTATE": 10,
    "SIM_STATE": 10,
    "ATTITUDE": 25,
    "LOCAL_POSITION_NED": 10,
    "GLOBAL_POSITION_INT": 10,
}
# each stamped stream's own clock (us): consecutive stamps are one interval of sim time apart
STAMP_US = {
    "RAW_IMU": lambda m: m.time_usec,
    "SCALED_IMU2": lambda m: m.time_boot_ms * 1000,
    "SCALED_PRESSURE": lambda m: m.time_boot_ms * 1000,
    "GPS_RAW_INT": lambda m: m.time_usec,
    "VIBRATION": lambda m: m.time_usec,
    "DISTANCE_SENSOR": lambda m: m.time_boot_ms * 1000,
    "LOCAL_POSITION_NED": lambda m: m.time_boot_ms * 1000,
    "GLOBAL_POSITION_INT": lambda m: m.time_boot_ms * 1000,
}
PHYSICS_HZ = 1000
GYRO, ACCEL, MAG = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
    M.MAV_SYS_STATUS_SENSOR_3D_MAG,
)
BARO, GPS = M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, M.MAV_SYS_STATUS_SENSOR_GPS
RNG, AHRS = M.MAV_SYS_STATUS_SENSOR_LASER_POSITION, M.MAV_SYS_STATUS_AHRS
SENSORS = GYRO | ACCEL | MAG | BARO | GPS | RNG | AHRS


@pytest.fixture(scope="module")
def shared(start_module_sim):
    return start_module_sim("--peer-timeout", "300", speed="10")


@pytest.fixture
def csim(shared):
    view = shared.with_new_client()
    yield view
    view.close()


def set_param(s: Any, name: str, value: float) -> Any:
    """PARAM_SET and its PARAM_VALUE echo (the value in effect after it)."""
    s.send(s.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
    return s.recv("PARAM_VALUE", lambda m: m.param_id == name, timeout=10)


def sys_status(s: Any, cond: Any) -> Any:
    return s.recv("SYS_STATUS", cond, timeout=15)


def test_the_streams_arrive_at_their_default_rates_in_sim_time(csim):
    """Counted over 10 s of sim time on ATTITUDE's stamps: each within 10 % of its rate; the
    stamped ones exactly one interval apart (round(1000 / hz) ticks)."""
    s = csim
    set_param(s, "AHRS_EKF_TYPE", 3)
    t0 = s.recv("ATTITUDE").time_boot_ms + 500  # past the first burst of a new peer
    window_ms = 10_000
    counts: Counter[str] = Counter()
    last_us: dict[str, int] = {}
    steps: dict[str, set[int]] = {name: set() for name in STAMP_US}
    now = 0
    while now < t0 + window_ms:
        msg = s.recv(list(RATES), timeout=20)
        name = msg.get_type()
        if name == "ATTITUDE":
            now = msg.time_boot_ms
        if not t0 <= now < t0 + window_ms or msg.get_srcSystem() != 1:
            continue
        counts[name] += 1
        if name in STAMP_US:
            t_us = STAMP_US[name](msg)
            if name in last_us:
                steps[name].add(t_us - last_us[name])
            last_us[name] = t_us
    for name, hz in RATES.items():
        expected = hz * window_ms / 1000
        assert abs(counts[name] - expected) <= 0.1 * expected, (name, counts[name], expected)
    for name, seen in steps.items():
        assert seen == {round(PHYSICS_HZ / RATES[name]) * 1000}, (name, seen)


def test_gps_raw_int_is_the_gnss_model(csim):
    s = csim
    sats = set_param(s, "SIM_GPS1_NUMSATS", 10).param_value
    gps = s.recv("GPS_RAW_INT", lambda m: m.satellites_visible == 10)
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and sats == 10
    assert 0 < gps.eph < 300 and 0 < gps.epv < 300  # hdop, vdop x 100
    assert 0 < gps.h_acc < 5000 and 0 < gps.v_acc < 5000  # mm
    home = s.recv("HOME_POSITION")
    assert abs(gps.lat - home.latitude) < 200 and abs(gps.lon - home.longitude) < 200  # ~2 m
    assert set_param(s, "SIM_GPS1_NUMSATS", 7).param_value == 7
    assert s.recv("GPS_RAW_INT", lambda m: m.satellites_visible == 7).fix_type == 3
    set_param(s, "SIM_GPS1_NUMSATS", 3)  # too few for a fix
    assert s.recv("GPS_RAW_INT", lambda m: m.satellites_visible == 3).fix_type < 3
    set_param(s, "SIM_GPS1_NUMSATS", 10)
    assert s.recv("GPS_RAW_INT", lambda m: m.fix_type == 3 and m.satellites_visible == 10)


@pytest.mark.parametrize("ekf_type", [3, 10])
def test_a_disabled_sensor_clears_its_health_bit_and_comes_back(csim, ekf_type):
    """SIM_GPS1_ENABLE 0, SIM_BARO_DISABLE 1 and SIM_MAG1_FAIL 1 each clear their own health
    bit (and the GPS fix drops), on the estimate and on the truth; set back, it returns."""
    s = csim
    assert set_param(s, "AHRS_EKF_TYPE", ekf_type).param_value == ekf_type
    st = sys_status(s, lambda m: m.onboard_control_sensors_health & SENSORS == SENSORS)
    assert st.onboard_control_sensors_present & SENSORS == SENSORS
    assert st.onboard_control_sensors_enabled & SENSORS == SENSORS
    for name, bad, good, bit in (
        ("SIM_GPS1_ENABLE", 0, 1, GPS),
        ("SIM_BARO_DISABLE", 1, 0, BARO),
        ("SIM_MAG1_FAIL", 1, 0, MAG),
    ):
        set_param(s, name, bad)
        text = s.recv("STATUSTEXT", lambda m, n=name: n in m.text, timeout=10)
        assert text.severity == M.MAV_SEVERITY_WARNING
        st = sys_status(s, lambda m, b=bit: not m.onboard_control_sensors_health & b)
        assert st.onboard_control_sensors_health & (GYRO | ACCEL) == GYRO | ACCEL, name
        if bit == GPS:
            assert s.recv("GPS_RAW_INT", lambda m: m.fix_type < M.GPS_FIX_TYPE_3D_FIX)
        set_param(s, name, good)
        sys_status(s, lambda m, b=bit: m.onboard_control_sensors_health & b)
        if bit == GPS:
            assert s.recv("GPS_RAW_INT", lambda m: m.fix_type == M.GPS_FIX_TYPE_3D_FIX)
    sys_status(s, lambda m: m.onboard_control_sensors_health & SENSORS == SENSORS)


def test_attitude_and_positions_follow_ahrs_ekf_type(csim):
    """At rest on the ground: with AHRS_EKF_TYPE 10 ATTITUDE is the truth (SIMSTATE's angles
    exactly); with 3 it is the estimate (within 3 degrees of the truth, not equal to it)."""
    s = csim
    truth = s.recv("SIMSTATE")
    full = s.recv("SIM_STATE")
    assert math.isclose(full.roll, truth.roll, abs_tol=1e-6) and full.lat_int == truth.lat
    set_param(s, "AHRS_EKF_TYPE", 10)
    s.recv("SYS_STATUS")  # a tick or more later: the change has been applied
    att = s.recv("ATTITUDE")
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((truth.roll, truth.pitch, truth.yaw))
    assert abs(s.recv("LOCAL_POSITION_NED").x) < 1e-6  # the truth: at home
    set_param(s, "AHRS_EKF_TYPE", 3)
    s.recv("SYS_STATUS")
    att = s.recv("ATTITUDE")
    err = [abs(att.roll - truth.roll), abs(att.pitch - truth.pitch)]
    assert max(err) < math.radians(3.0) and max(err) > 0.0
    ekf = s.recv("EKF_STATUS_REPORT")
    assert ekf.flags & M.EKF_ATTITUDE and ekf.flags & M.EKF_POS_HORIZ_ABS


def test_intervals_and_data_streams_act_on_the_new_streams(csim):
    s = csim
    ack = s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VIBRATION, 100_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    s.recv("VIBRATION")
    a, b = s.recv("VIBRATION"), s.recv("VIBRATION")
    assert b.time_usec - a.time_usec == 100_000
    assert 0.0 < a.vibration_x < 1.0 and a.clipping_0 == 0  # the IMU's noise at rest
    s.send(s.mav.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_RAW_SENSORS, 5, 1))
    s.recv("RAW_IMU")
    a, b = s.recv("RAW_IMU"), s.recv("RAW_IMU")
    assert b.time_usec - a.time_usec == 200_000
    assert abs(a.zacc + 1000) < 60  # -1 g in milli-g at rest


def test_out_of_range_sim_values_are_refused_and_the_simulator_runs_on(csim):
    s = csim
    for name, bad, old in (
        ("SIM_GPS1_HZ", 3, 5),
        ("SIM_BARO_DISABLE", 2, 0),
        ("SIM_GYR1_RND", -1, 0),
    ):
        echo = set_param(s, name, bad)
        assert echo.param_value == old, name  # the value in effect, unchanged
        text = s.recv("STATUSTEXT", lambda m, n=name: n in m.text, timeout=10)
        assert text.severity <= M.MAV_SEVERITY_WARNING, text.text
    t1 = s.recv("ATTITUDE").time_boot_ms
    assert s.recv("ATTITUDE", lambda m: m.time_boot_ms > t1 + 1000).time_boot_ms > t1
    assert s.recv("GPS_RAW_INT").fix_type == M.GPS_FIX_TYPE_3D_FIX
