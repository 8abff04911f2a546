"""The estimator's API: its layouts, parameters, alignment, the EKF_STATUS_REPORT fields and
ArduCopter's FS_EKF_THRESH rule; determinism, and the uncompiled path (marked physics: the
uncompiled lane runs it with NUMBA_DISABLE_JIT=1)."""

from __future__ import annotations

import dataclasses
import math

import estimator_sim as sim
import numpy as np
import pytest

from sitl.autopilot import estimator, estimator_fuse
from sitl.autopilot.estimator_layout import (
    E_AB,
    E_GB,
    E_POS,
    E_QUAT,
    E_RATES,
    E_STATUS,
    E_TICK,
    E_VEL,
    EST,
    K_MCOEF,
    MEAS,
    N_ERR,
    N_EST,
    N_MEAS,
    N_OUT,
    EkfStatus,
    EstimatorParams,
    HeightSource,
)
from sitl.autopilot.estimator_view import (
    EkfStatusReport,
    Estimator,
    airframe_drag_mcoef,
    ekf_variance_bad,
    estimator_params,
    new_arrays,
)
from sitl.errors import ParamError
from sitl.inputs import SetParam
from sitl.params import default_params_path, load_params
from sitl.rotations import quat_of_euler
from sitl.vehicle.facade import Vehicle

PARAMS = EstimatorParams(mag_declination_rad=sim.Sensors().declination_rad)


def test_layout_indices_are_the_tables() -> None:
    assert EST.slice("quat") == slice(E_QUAT, E_QUAT + 4)
    assert EST.slice("vel").start == E_VEL and EST.slice("pos").start == E_POS
    assert EST.slice("gyro_bias").start == E_GB and EST.slice("accel_bias").start == E_AB
    assert EST.size == N_EST and MEAS.size == N_MEAS and N_ERR == 18
    assert N_OUT == E_TICK + 1
    est, cov = new_arrays(PARAMS, 0.004)
    assert est.shape == (N_EST,) and cov.shape == (N_ERR, N_ERR)
    assert est.flags.c_contiguous and cov.flags.c_contiguous


def test_params_are_checked() -> None:
    with pytest.raises(ParamError, match="gnss_lag_s"):
        Estimator(EstimatorParams(gnss_lag_s=0.5))
    with pytest.raises(ParamError, match="baro_noise_m"):
        EstimatorParams(baro_noise_m=-1.0)
    with pytest.raises(ParamError, match="cov_every_ticks"):
        EstimatorParams(cov_every_ticks=0)


def test_alignment_levels_and_heads_from_the_sensors() -> None:
    """At rest, rolled 5 deg, pitched -3 deg, heading 120 deg: the levelling and the magnetic
    heading give the attitude back (exact sensors)."""
    roll, pitch, yaw = math.radians(5.0), math.radians(-3.0), math.radians(120.0)
    q = np.array(quat_of_euler(roll, pitch, yaw))
    r = sim.dcm_of_quats(q[None])[0]
    f_b = r.T @ np.array([0.0, 0.0, -sim.G])
    s = sim.Sensors()
    b_ned = np.array(
        [
            math.cos(s.inclination_rad) * math.cos(s.declination_rad),
            math.cos(s.inclination_rad) * math.sin(s.declination_rad),
            math.sin(s.inclination_rad),
        ]
    )
    est = Estimator(PARAMS)
    assert est.status == EkfStatus.UNINITIALIZED
    for _ in range(40):
        est.predict((0.0, 0.0, 0.0), tuple(f_b * 0.004))
        est.fuse_mag(tuple(r.T @ b_ned))
    got = est.euler_rad
    assert got == pytest.approx((roll, pitch, yaw), abs=1e-9)
    assert EkfStatus.ATTITUDE in est.status and EkfStatus.CONST_POS_MODE in est.status
    assert EkfStatus.POS_HORIZ_ABS not in est.status  # no GNSS yet


def _boot(params: EstimatorParams, roll: float, pitch: float, bias: np.ndarray) -> Estimator:
    """An estimator aligned at rest at (roll, pitch, heading 0) with the accelerometer bias
    `bias` (FRD, m/s^2) and exact sensors otherwise."""
    q = np.array(quat_of_euler(roll, pitch, 0.0))
    r = sim.dcm_of_quats(q[None])[0]
    f_b = r.T @ np.array([0.0, 0.0, -sim.G]) + bias
    s = sim.Sensors()
    b_ned = np.array([math.cos(s.inclination_rad), 0.0, math.sin(s.inclination_rad)])
    est = Estimator(params)
    for _ in range(40):
        est.predict((0.0, 0.0, 0.0), tuple(f_b * 0.004))
        est.fuse_mag(tuple(r.T @ b_ned))
    return est


def test_level_pad_prior_gives_the_bias_its_share_of_the_levelling() -> None:
    """boot_level_sigma_rad 0.005 on a level pad with a 0.5 m/s^2 horizontal accelerometer bias
    (2.5 sigma of section 4.6's turn-on): the bias takes k = 0.2^2 / (0.2^2 + g^2 0.005^2) =
    94 % of it (the tilt error 0.17 deg, not 2.9 deg); a 5 deg slope (beyond 3 bias sigmas)
    is levelled on the accelerometer alone; without the prior the tilt takes it all."""
    bias = np.array([0.3, -0.4, 0.0])
    k = 0.2**2 / (0.2**2 + sim.G**2 * 0.005**2)
    pad = dataclasses.replace(PARAMS, boot_level_sigma_rad=0.005)
    est = _boot(pad, 0.0, 0.0, bias)
    assert est.accel_bias_m_s2[:2] == pytest.approx(tuple(k * bias[:2]), abs=1e-6)
    roll, pitch, _ = est.euler_rad
    assert math.hypot(roll, pitch) == pytest.approx((1 - k) * 0.5 / sim.G, rel=1e-3)
    plain = _boot(PARAMS, 0.0, 0.0, bias)
    assert plain.accel_bias_m_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert math.hypot(*plain.euler_rad[:2]) == pytest.approx(0.5 / sim.G, rel=1e-3)
    slope = _boot(pad, math.radians(5.0), 0.0, np.zeros(3))
    assert slope.euler_rad[:2] == pytest.approx((math.radians(5.0), 0.0), abs=1e-9)
    assert slope.accel_bias_m_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_status_report_is_the_square_root_of_the_test_ratios() -> None:
    flight = sim.fly(20.0, 1)
    est = Estimator(PARAMS)
    est.run(flight.meas)
    rep = est.status_report()
    ratios = est.test_ratios
    assert rep.velocity_variance == pytest.approx(math.sqrt(ratios["gnss_vel"]))
    assert rep.pos_horiz_variance == pytest.approx(math.sqrt(ratios["gnss_pos"]))
    assert rep.pos_vert_variance == pytest.approx(math.sqrt(ratios["height"]))
    assert rep.compass_variance == pytest.approx(math.sqrt(ratios["mag"]))
    assert rep.terrain_alt_variance == 0.0  # no rangefinder in use
    assert 0.0 < rep.velocity_variance < 1.0 and 0.0 < rep.compass_variance < 1.0
    assert rep.flags == est.status and est.ready
    assert not ekf_variance_bad(rep)
    inn = est.innovations
    assert inn.gnss_vel_var_m2_s2[0] > PARAMS.gnss_vel_ne_noise_m_s**2


def test_rangefinder_is_fused_near_the_ground() -> None:
    """At rest on the ground: the range reads the sensor's height; it is fused, it reports."""
    flight = sim.fly(10.0, 1, amp_m=0.0, climb_m=0.0)
    flight.meas[:, MEAS.slice("rng_new")] = (np.arange(len(flight.t)) % 10 == 0)[:, None]
    flight.meas[:, MEAS.slice("rng")] = 0.5 + 0.01 * np.random.default_rng(0).standard_normal(
        (len(flight.t), 1)
    )
    est = Estimator(
        EstimatorParams(mag_declination_rad=PARAMS.mag_declination_rad, range_offset_m=0.5)
    )
    out = est.run(flight.meas)
    assert est.counts.range_fused > 200 and est.counts.range_rejected == 0
    assert EkfStatus.POS_VERT_AGL in est.status
    assert est.status_report().terrain_alt_variance > 0.0
    assert abs(out[-1, E_POS + 2]) < 0.1


def test_height_source_gnss() -> None:
    flight = sim.fly(60.0, 1)
    params = EstimatorParams(
        mag_declination_rad=PARAMS.mag_declination_rad, height_source=HeightSource.GNSS
    )
    out = Estimator(params).run(flight.meas)
    assert sim.rms(sim.errors(flight, out)["vert"][flight.t > 10.0]) < 0.5


@pytest.mark.parametrize(
    ("compass", "velocity", "position", "bad"),
    [
        (0.0, 0.0, 0.0, False),
        (0.9, 0.0, 0.0, False),  # compass alone
        (0.9, 0.9, 0.0, True),  # two over
        (0.0, 1.7, 0.0, True),  # velocity over twice the threshold counts two
        (0.0, 0.0, 5.0, False),  # position alone
        (0.9, 0.0, 0.9, True),  # position with one other
        (0.0, 1.0, 0.9, True),
    ],
)
def test_ekf_failsafe_rule(compass: float, velocity: float, position: float, bad: bool) -> None:
    rep = EkfStatusReport(EkfStatus(0), velocity, position, 0.0, compass, 0.0)
    assert ekf_variance_bad(rep, 0.8) is bad
    assert not ekf_variance_bad(rep, 0.0)  # FS_EKF_THRESH 0: disabled


def test_rates_are_gyro_minus_bias() -> None:
    flight = sim.fly(5.0, 1)
    est = Estimator(PARAMS)
    out = est.run(flight.meas)
    # the tick's rates use the bias the tick started with (the fusions come after)
    rates = flight.meas[-1, MEAS.slice("dang")] / 0.004 - out[-2, E_GB : E_GB + 3]
    assert out[-1, E_RATES : E_RATES + 3] == pytest.approx(rates, abs=1e-12)


def test_reruns_are_identical() -> None:
    flight = sim.fly(30.0, 2)
    a, b = Estimator(PARAMS), Estimator(PARAMS)
    assert np.array_equal(a.run(flight.meas), b.run(flight.meas))
    assert np.array_equal(a.cov, b.cov)


def _plain(f: object) -> object:
    return getattr(f, "py_func", f)


@pytest.mark.physics
def test_uncompiled_path_agrees() -> None:
    """The same functions uncompiled (`py_func`, or all of it under NUMBA_DISABLE_JIT=1) give
    the compiled estimate on a short run (alignment, GNSS, baro, compass)."""
    flight = sim.fly(1.2, 4)
    compiled = Estimator(PARAMS)
    compiled.run(flight.meas)
    est, cov = new_arrays(PARAMS, 0.004)
    predict, gnss = _plain(estimator.predict), _plain(estimator_fuse.fuse_gnss)
    baro, mag = _plain(estimator_fuse.fuse_baro), _plain(estimator_fuse.fuse_mag)
    sl = MEAS.slice
    for m in flight.meas:
        predict(est, cov, *m[sl("dang")], *m[sl("dvel")])  # type: ignore[operator]
        if m[sl("gnss_new")][0] > 0.5:
            gnss(est, cov, *m[sl("gnss_pos")], *m[sl("gnss_vel")])  # type: ignore[operator]
        if m[sl("baro_new")][0] > 0.5:
            baro(est, cov, m[sl("baro_h")][0])  # type: ignore[operator]
        if m[sl("mag_new")][0] > 0.5:
            mag(est, cov, *m[sl("mag")])  # type: ignore[operator]
    assert int(est[E_STATUS]) == int(compiled.est[E_STATUS])
    assert np.allclose(est, compiled.est, rtol=0.0, atol=1e-9)
    assert np.allclose(cov, compiled.cov, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("name", ["dodeca_pav.toml", "dodeca_pav_empty.toml"])
def test_each_airframes_ek3_drag_mcoef_is_its_rotor_drag(name: str) -> None:
    """[autopilot] ek3_drag_mcoef is what the airframe's in-plane rotor drag gives (12 k_d
    w_hover / m, docs/estimator.md "Drag fusion"), within 1 %."""
    params = load_params(default_params_path().parent / name)
    derived = airframe_drag_mcoef(params)
    assert params.autopilot.ek3_drag_mcoef == pytest.approx(derived, rel=0.01)
    assert estimator_params(params).drag_mcoef_per_s == params.autopilot.ek3_drag_mcoef


def test_ek3_drag_mcoef_on_the_wire_reaches_the_estimator_and_0_turns_it_off() -> None:
    v = Vehicle(load_params(), seed=1)
    assert v.estimator.est[K_MCOEF] == pytest.approx(0.102)
    assert v.handle(SetParam("EK3_DRAG_MCOEF", 0.0)).ok
    v.step()  # parameters apply at the next tick
    assert v.estimator.est[K_MCOEF] == 0.0
