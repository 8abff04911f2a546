"""The sensor and estimator messages' fields (mavlink_bridge.sensor_fields), packed and parsed
back with pymavlink as a ground station reads them: ArduCopter's units, from the models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_bridge import sensor_fields as sf
from mavlink_bridge.wire import make_encoder, make_parser
from sitl.autopilot.estimator_view import Estimator
from sitl.geo import Home
from sitl.params import Params
from sitl.physics.plant import Plant
from sitl.physics.sensors.bank import SensorBank


def _wire(name: str, fields: tuple) -> object:
    enc = make_encoder(1, 1)
    raw = getattr(enc, f"{name.lower()}_encode")(*fields).pack(enc)
    (msg,) = make_parser().parse_buffer(raw)
    assert msg.get_type() == name
    return msg


@pytest.fixture
def bank(params: Params) -> SensorBank:
    b = SensorBank.from_seed(
        params.sensors, np.random.SeedSequence(3), physics_hz=1000, home_alt_m=params.home.alt_m
    )
    b.set_truth(time_us=0, pos_ned_m=(0.0, 0.0, -10.0), height_agl_m=11.05)
    b.run(3000)  # 3 s hovering still (GNSS locked by then with the defaults)
    return b


def test_imu_and_pressure_in_arducopters_units(bank: SensorBank, params: Params) -> None:
    imu, mag, baro = bank.imu(), bank.mag(), bank.baro()
    raw = _wire("RAW_IMU", sf.raw_imu(3_000_000, imu, mag, baro.temperature_k))
    assert raw.zacc == pytest.approx(-1000.0, abs=40)  # -1 g in milli-g, through the noise
    assert abs(raw.xgyro) < 50 and raw.time_usec == 3_000_000  # mrad/s
    f = mag.field_frd_mgauss
    assert [raw.xmag, raw.ymag, raw.zmag] == [pytest.approx(v, abs=1) for v in f]  # mGauss
    imu2 = _wire("SCALED_IMU2", sf.scaled_imu2(3_000_000, imu, mag, baro.temperature_k))
    assert imu2.time_boot_ms == 3000 and imu2.zacc == raw.zacc
    pr = _wire("SCALED_PRESSURE", sf.scaled_pressure(3_000_000, baro))
    # ISA at 594 m: 101325 (1 - 2.25577e-5 h)^5.25588 Pa
    isa_hpa = 1013.25 * (1.0 - 2.25577e-5 * (params.home.alt_m + 10.0)) ** 5.25588
    assert pr.press_abs == pytest.approx(isa_hpa, abs=0.2)
    assert pr.temperature == pytest.approx((baro.temperature_k - 273.15) * 100.0, abs=1)


def test_gps_raw_int_from_the_gnss_model(bank: SensorBank, params: Params) -> None:
    g = bank.gnss()
    origin = Home(params.home.lat_deg, params.home.lon_deg, params.home.alt_m)
    msg = _wire("GPS_RAW_INT", sf.gps_raw_int(3_000_000, g, origin))
    assert msg.fix_type == 3 and msg.satellites_visible == g.numsats
    assert msg.lat == pytest.approx(params.home.lat_deg * 1e7, abs=50)  # within ~0.5 m
    assert msg.alt == pytest.approx((params.home.alt_m + 10.0) * 1000, abs=5000)
    assert msg.eph == round(g.hdop * 100) and msg.epv == round(g.vdop * 100)
    assert msg.h_acc == round(g.h_acc_m * 1000) and msg.vel < 100


def test_rangefinder_ekf_and_truth_messages(bank: SensorBank, params: Params) -> None:
    rf = bank.rangefinder()
    ds = _wire("DISTANCE_SENSOR", sf.distance_sensor(3_000_000, rf, 0.2, 40.0))
    assert ds.current_distance == pytest.approx(rf.distance_m * 100, abs=1)
    assert (ds.min_distance, ds.max_distance, ds.orientation) == (20, 4000, 25)
    assert _wire("RANGEFINDER", sf.rangefinder(rf)).distance == pytest.approx(rf.distance_m)
    report = Estimator().status_report()
    ekf = _wire("EKF_STATUS_REPORT", sf.ekf_status_report(report))
    assert ekf.flags == int(report.flags)
    vib = _wire("VIBRATION", sf.vibration(5, (0.1, 0.2, 0.3), (0, 1, 2)))
    assert vib.vibration_z == pytest.approx(0.3) and vib.clipping_2 == 2
    plant = Plant(params)
    plant.reset((1.0, 2.0, -3.0), (0.1, -0.05, 0.5))
    st = plant.state()
    origin = Home(params.home.lat_deg, params.home.lon_deg, params.home.alt_m)
    ss = _wire("SIM_STATE", sf.sim_state(st, origin))
    assert ss.roll == pytest.approx(0.1) and ss.yaw == pytest.approx(0.5)
    assert ss.alt == pytest.approx(params.home.alt_m + 3.0, abs=1e-3)
    s2 = _wire("SIMSTATE", sf.simstate(st, origin))
    assert s2.lat == ss.lat_int and math.isclose(s2.pitch, -0.05, abs_tol=1e-6)
