"""The sensor faults as ArduPilot SITL's SIM_* parameters, through the vehicle's parameter
interface (`SetParam`, `get_param`, `param_table`): names, ranges, units and their effect on
the sensor models at the next tick; and SYS_STATUS's GPS health when the estimator rejects a
glitch (the wire test, tests/integration/test_mav_sensors.py, covers the sensors' own losses)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mavlink_bridge.bridge import Bridge
from mavlink_bridge.streams import STREAM_BY_ID, StreamView
from mavlink_bridge.wire import mavlink
from sitl.autopilot.estimator_layout import EstimatorHealth
from sitl.inputs import Result, SetParam
from sitl.params import load_params
from sitl.physics.sensors.bank import Fault
from sitl.physics.sensors.layout import FixType
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.simparams import M_PER_DEG_LAT, SENSOR_FAULTS


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    v = Vehicle(load_params(None), seed=1)
    v.advance(1000)  # 1 s: a 3D fix
    return v


def _set(v: Vehicle, name: str, value: float) -> None:
    r = v.handle(SetParam(name, value))
    assert r.ok, (name, value, r.reason)
    v.advance(1)


def test_every_fault_parameter_is_in_the_table_with_its_range(vehicle: Vehicle) -> None:
    table = {p.name: p for p in vehicle.param_table()}
    for f in SENSOR_FAULTS:
        info = table[f.name]
        assert (info.min_value, info.max_value, info.is_int) == (f.lo, f.hi, f.is_int)
    assert table["SIM_GPS1_ENABLE"].value == 1.0 and table["SIM_GPS_DISABLE"].value == 0.0
    assert table["SIM_GPS1_HZ"].value == 5.0  # the parameter file's rate
    assert table["SIM_GPS1_LAG_MS"].value == pytest.approx(120.0)


def test_gnss_lost_and_restored_by_either_name(vehicle: Vehicle) -> None:
    v = vehicle
    assert v.sensors.gnss().fix is FixType.FIX_3D
    _set(v, "SIM_GPS1_ENABLE", 0)
    assert v.get_param("SIM_GPS_DISABLE") == 1.0 and v.sensors.fault(Fault.GNSS_ENABLE) == 0.0
    v.advance(400)
    assert v.sensors.gnss().fix is FixType.NO_FIX
    _set(v, "SIM_GPS_DISABLE", 0)
    assert v.get_param("SIM_GPS1_ENABLE") == 1.0
    v.advance(400)
    assert v.sensors.gnss().fix is FixType.FIX_3D


def test_units_are_converted_to_the_models(vehicle: Vehicle) -> None:
    v = vehicle
    _set(v, "SIM_GPS1_GLTCH_X", 0.00045)  # issue 15's 50 m glitch
    _set(v, "SIM_GPS1_GLTCH_Y", 0.001)
    _set(v, "SIM_GPS1_GLTCH_Z", 3.0)
    b = v.sensors
    assert b.fault(Fault.GNSS_GLITCH_N_M) == pytest.approx(50.09, abs=0.01)
    lat = math.radians(v.params.home.lat_deg)
    assert b.fault(Fault.GNSS_GLITCH_E_M) == pytest.approx(0.001 * M_PER_DEG_LAT * math.cos(lat))
    assert b.fault(Fault.GNSS_GLITCH_D_M) == -3.0  # ArduPilot's Z is up
    _set(v, "SIM_GYR1_RND", 2.0)  # deg/s
    assert b.fault(Fault.GYRO_RND_RAD_S) == pytest.approx(math.radians(2.0))
    for name in ("SIM_GPS1_GLTCH_X", "SIM_GPS1_GLTCH_Y", "SIM_GPS1_GLTCH_Z", "SIM_GYR1_RND"):
        _set(v, name, 0.0)


def test_baro_and_compass_stop_sampling(vehicle: Vehicle) -> None:
    """No new sample while set (the sample's time stays), samples again once cleared."""
    v = vehicle
    b = v.sensors
    for name, sample in (("SIM_BARO_DISABLE", b.baro), ("SIM_MAG1_FAIL", b.mag)):
        _set(v, name, 1)
        last_us = sample().time_us
        v.advance(300)
        assert sample().time_us == last_us, name
        _set(v, name, 0)
        v.advance(100)
        assert sample().time_us > v.time_us - 100_000, name


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("SIM_GPS1_HZ", 3),  # does not divide 1000 Hz
        ("SIM_GPS1_HZ", 0),
        ("SIM_GPS1_ENABLE", 2),
        ("SIM_GPS1_ENABLE", 0.5),
        ("SIM_GPS1_LAG_MS", 600),
        ("SIM_MAG1_FAIL", 3),
        ("SIM_BARO_RND", -1.0),
        ("SIM_GPS1_GLTCH_X", math.nan),
    ],
)
def test_out_of_range_values_are_refused_with_a_reason(
    vehicle: Vehicle, name: str, value: float
) -> None:
    before = vehicle.get_param(name)
    r = vehicle.handle(SetParam(name, value))
    assert r.result is Result.DENIED and r.reason and name in r.reason
    vehicle.advance(1)
    assert vehicle.get_param(name) == before


def _sys_status_bits(v: Vehicle) -> tuple[int, int]:
    """(present, health) of the SYS_STATUS the bridge would send now."""
    b = Bridge(v, listen=("127.0.0.1", 0), outs=[])
    try:
        m = STREAM_BY_ID[mavlink.MAVLINK_MSG_ID_SYS_STATUS].build(b, StreamView(b))
    finally:
        b.close()
    return m.onboard_control_sensors_present, m.onboard_control_sensors_health


@pytest.mark.parametrize("ekf_type", [3, 10])
def test_a_glitch_the_estimator_rejects_clears_gps_health_on_the_estimate(ekf_type: int) -> None:
    """A 1.1 km glitch (SIM_GPS1_GLTCH_X 0.01 deg) keeps the 3D fix: on the estimate the
    estimator rejects it and SYS_STATUS's GPS health clears (present stays); on the truth
    (AHRS_EKF_TYPE 10) nothing rejects it and the bit stays."""
    gps = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    p = load_params(None)
    p = dataclasses.replace(p, autopilot=dataclasses.replace(p.autopilot, ahrs_ekf_type=ekf_type))
    v = Vehicle(p, seed=2)
    v.advance(3000)
    present, health = _sys_status_bits(v)
    assert present & gps and health & gps
    _set(v, "SIM_GPS1_GLTCH_X", 0.01)
    v.advance(600)
    assert v.sensors.gnss().fix is FixType.FIX_3D
    present, health = _sys_status_bits(v)
    assert present & gps
    if ekf_type == 3:
        assert v.estimator.health & EstimatorHealth.GNSS_POS_REJECTED
        assert not health & gps
    else:
        assert health & gps
