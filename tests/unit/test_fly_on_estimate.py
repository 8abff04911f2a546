"""Issue 15, item 3: the autopilot flies on the estimate. The sensors tick with the plant, the
estimator runs in the autopilot's tick, arming waits for it with ArduCopter's texts, and
AHRS_EKF_TYPE 10 flies on the truth instead. The shipped default is 3 (params/dodeca_pav.toml);
these tests set it explicitly (`pinned.on_estimate`), so that they hold whatever the file says."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pinned import on_estimate, on_truth

from sitl.autopilot.estimator_layout import EkfType, EstimatorHealth
from sitl.inputs import Arm, FlightMode, GuidedTarget, SetMode, SetParam, Takeoff
from sitl.params import Params
from sitl.physics.sensors.layout import FixType, Sensor
from sitl.vehicle.facade import Vehicle


@pytest.fixture
def params(params: Params) -> Params:
    """The default airframe flying on the estimate (AHRS_EKF_TYPE 3)."""
    return on_estimate(params)


def test_arming_waits_for_the_estimator_with_arducopters_texts(params):
    v = Vehicle(params, seed=1)
    assert v.ap.ahrs_ekf_type == EkfType.NAVEKF3  # on the estimate
    assert v.handle(SetMode(FlightMode.GUIDED)).ok
    texts, ready_s = [], None
    for _ in range(100):  # 0.5 s in 5 ms steps
        why = v.prearm_failure()
        if not texts or texts[-1] != why:
            texts.append(why)
        if not why:
            ready_s = v.time_us * 1e-6
            break
        v.advance(5)
    assert texts == [
        "PreArm: AHRS: EKF3 not started",
        "PreArm: GPS 1: Bad fix",
        "",
    ] or texts == ["PreArm: AHRS: EKF3 not started", "PreArm: GPS 1: Bad fix",
                   "PreArm: Need Position Estimate", ""]  # fmt: skip
    assert ready_s is not None and ready_s <= 0.5  # issue 15: ready within 0.5 s of boot
    assert v.estimator.ready and v.sensors.gnss().fix is FixType.FIX_3D
    assert v.handle(Arm()).ok


def test_arming_before_the_estimator_is_refused_and_the_truth_skips_the_checks(params):
    v = Vehicle(params, seed=1)
    v.handle(SetMode(FlightMode.GUIDED))
    r = v.handle(Arm())
    assert not r.ok and r.reason == "PreArm: AHRS: EKF3 not started"
    t = Vehicle(on_truth(params), seed=1)
    t.handle(SetMode(FlightMode.GUIDED))
    assert t.handle(Arm()).ok  # AHRS_EKF_TYPE 10: no navigation check


def test_the_loops_read_the_estimate_or_with_type_10_the_plant(params):
    v = Vehicle(params, seed=2)
    v.run(1.0)
    est, st = v.estimator, v.plant.state()
    t = v.refresh_truth()
    assert (t.n, t.e, t.d) == est.pos_ned_m
    assert (t.roll, t.pitch, t.yaw) == est.euler_rad
    assert (t.n, t.e, t.d) != st.pos_ned_m  # the estimate is not the truth
    assert v.handle(SetParam("AHRS_EKF_TYPE", 10.0)).ok
    v.step()
    t = v.refresh_truth()
    st = v.plant.state()
    assert (t.n, t.e, t.d) == st.pos_ned_m
    assert math.isclose(t.roll, st.euler_rad[0], abs_tol=1e-12)


def test_start_hover_aligns_the_estimator_to_the_truth_and_it_holds(params):
    v = Vehicle(params, seed=4)
    v.start_hover(10.0)
    st, est = v.plant.state(), v.estimator
    assert est.health & EstimatorHealth.ALIGNED
    assert np.allclose(est.pos_ned_m, st.pos_ned_m) and np.allclose(est.vel_ned_m_s, 0.0)
    assert np.allclose(est.euler_rad, st.euler_rad, atol=1e-9)
    assert v.sensors.count(Sensor.IMU) == 0
    v.handle(GuidedTarget(pos_ned_m=(0.0, 0.0, -10.0)))
    v.run(20.0)
    st = v.plant.state()
    assert math.dist(st.pos_ned_m, (0.0, 0.0, -10.0)) < 1.0  # flown on the estimate
    assert v.estimator.ready


def test_takeoff_and_goto_on_the_estimate_and_a_rerun_is_bit_identical(params):
    def flight() -> tuple[int, tuple[float, ...]]:
        v = Vehicle(params, seed=7)
        v.run(0.5)
        for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0)):
            assert v.handle(cmd).ok, cmd
        v.run(12.0)
        v.handle(GuidedTarget(pos_ned_m=(10.0, 5.0, -5.0)))
        v.run(15.0)
        return v.plant.digest, v.plant.state().pos_ned_m

    d1, pos = flight()
    assert math.dist(pos, (10.0, 5.0, -5.0)) < 2.5  # README: within 2.5 m of each waypoint
    d2, _ = flight()
    assert d1 == d2


def test_the_compass_calibration_removes_the_hard_iron_and_the_motor_interference(params):
    """COMPASS_OFS and COMPASS_MOT (params/dodeca_pav.toml: what calibrating the airframe
    finds) before the heading fusion: in a hover from boot the heading is right; without them
    the compass's hard iron and the motors' field at hover current turn it by degrees. (Seed 2:
    its accelerometer's horizontal turn-on bias is 0.009 m/s^2, so the levelling at boot, which
    carries b_h / g of tilt error into the heading through the inclination, adds nothing.)"""

    def heading_error_deg(calibrated: bool) -> float:
        v = Vehicle(params, seed=2)
        if not calibrated:
            for name in ("COMPASS_OFS_X", "COMPASS_OFS_Y", "COMPASS_OFS_Z", "COMPASS_MOTCT"):
                assert v.handle(SetParam(name, 0.0)).ok
        v.run(0.5)
        for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(10.0)):
            assert v.handle(cmd).ok, cmd
        v.run(20.0)
        errs = []
        for _ in range(50):  # 10 s at 5 Hz
            v.advance(200)
            d = v.estimator.euler_rad[2] - v.plant.state().euler_rad[2]
            errs.append((d + math.pi) % (2.0 * math.pi) - math.pi)
        return math.degrees(float(np.mean(errs)))

    good, raw = heading_error_deg(True), heading_error_deg(False)
    print(f"heading error: calibrated {good:.2f} deg, uncalibrated {raw:.2f} deg")
    assert abs(good) < 1.0
    assert abs(raw) > 3.0


def test_the_level_pad_prior_learns_a_large_accelerometer_bias_at_boot(params):
    """Seed 4 draws a -0.53 m/s^2 body-y accelerometer turn-on bias (2.7 sigma of section 4.6):
    levelled on the accelerometer alone the filter took it as 1.9 deg of roll, which a GUIDED
    hover without yaw turns cannot separate (0.33 m/s^2 still wrong after 15 s), and a level
    landing without GNSS flew it (43 m of drift). With [sensors.imu] level_sigma_deg (0.3 deg,
    the vehicle booting on its gear on a level pad) the estimate is right from the boot."""
    assert params.sensors.imu.level_sigma_deg == pytest.approx(0.3)
    v = Vehicle(params, seed=4)
    v.run(0.5)
    for c in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(10.0)):
        assert v.handle(c).ok
    v.run(15.0)
    true_bias = v.sensors.imu_bias()[1]
    assert true_bias[1] < -0.5
    err = [e - t for e, t in zip(v.estimator.accel_bias_m_s2, true_bias, strict=True)]
    assert math.hypot(err[0], err[1]) < 0.06
    tilt_err = [
        e - t for e, t in zip(v.estimator.euler_rad[:2], v.plant.state().euler_rad[:2], strict=True)
    ]
    assert math.degrees(math.hypot(*tilt_err)) < 0.6
