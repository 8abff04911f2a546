"""The estimator's reactions to failing sensors, on a synthetic hover at home (estimator_sim
with no track): GNSS loss (dead reckoning, the position flag clearing at its variance limit),
a 50 m GNSS glitch held 10 s, a failed magnetometer and a lost barometer."""

from __future__ import annotations

import math

import estimator_sim as sim
import numpy as np
import pytest

from sitl.autopilot.estimator_layout import (
    E_HEALTH,
    E_POS,
    E_STATUS,
    MEAS,
    EkfStatus,
    EstimatorHealth,
    EstimatorParams,
)
from sitl.autopilot.estimator_view import Estimator

PARAMS = EstimatorParams(mag_declination_rad=sim.Sensors().declination_rad)
SEED = 3


def hover(seconds: float) -> sim.Flight:
    """At rest at home (a hover is the same to the IMU but for vibration)."""
    return sim.fly(seconds, SEED, amp_m=0.0, climb_m=0.0)


def has(out: np.ndarray, flag: EkfStatus) -> np.ndarray:
    return (out[:, E_STATUS].astype(np.int64) & int(flag)) != 0


def health(out: np.ndarray, flag: EstimatorHealth) -> np.ndarray:
    return (out[:, E_HEALTH].astype(np.int64) & int(flag)) != 0


def window(flight: sim.Flight, t0: float, t1: float) -> np.ndarray:
    return (flight.t >= t0) & (flight.t < t1)


def test_ready_within_half_a_second_of_the_first_fix() -> None:
    flight = hover(3.0)
    out = Estimator(PARAMS).run(flight.meas)
    gnss = flight.meas[:, MEAS.slice("gnss_new").start] > 0.5
    first_fix = flight.t[np.argmax(gnss)]
    need = EkfStatus.ATTITUDE | EkfStatus.POS_HORIZ_ABS | EkfStatus.POS_VERT_ABS
    ready = np.all([has(out, f) for f in need], axis=0)
    assert ready.any()
    t_ready = flight.t[np.argmax(ready)]
    print(f"first fix {first_fix:.3f} s, ready {t_ready:.3f} s")
    assert t_ready - first_fix <= 0.5
    assert np.all(ready[flight.t >= t_ready])
    assert has(out, EkfStatus.UNINITIALIZED)[0]  # before the levelling's samples are in
    assert has(out, EkfStatus.CONST_POS_MODE)[np.searchsorted(flight.t, first_fix) - 2]


def test_gnss_loss_dead_reckons_then_drops_the_position() -> None:
    flight = hover(200.0)
    lost = flight.t >= 60.0
    flight.meas[lost, MEAS.slice("gnss_new")] = 0.0
    est = Estimator(PARAMS)
    out = est.run(flight.meas)
    err = sim.errors(flight, out)
    dr30 = window(flight, 60.0, 90.0)
    growth = err["horiz"][dr30].max()
    print(f"horizontal error after 30 s of dead reckoning: {growth:.2f} m")
    assert growth <= 5.0
    assert health(out, EstimatorHealth.DEAD_RECKONING)[flight.t >= 61.1].all()
    pos_ok = has(out, EkfStatus.POS_HORIZ_ABS)
    assert pos_ok[flight.t < 60.0][-1]
    cleared = np.flatnonzero(~pos_ok & lost)
    assert cleared.size, "the position flag never cleared"
    t_clear = flight.t[cleared[0]]
    print(f"position flag cleared {t_clear - 60.0:.1f} s after the loss")
    assert pos_ok[lost & (flight.t < t_clear)].all()
    assert not pos_ok[flight.t >= t_clear].any()
    # it clears 7 s after the last fix (EKF3's retry time without airspeed: docs/estimator.md)
    assert abs((t_clear - 60.0) - PARAMS.dead_reckoning_limit_s) <= 0.25
    assert has(out, EkfStatus.ATTITUDE)[lost].all()  # the attitude holds on the IMU


def test_gnss_returns_after_dead_reckoning() -> None:
    flight = hover(130.0)
    flight.meas[window(flight, 60.0, 120.0), MEAS.slice("gnss_new")] = 0.0
    out = Estimator(PARAMS).run(flight.meas)
    err = sim.errors(flight, out)
    back = flight.t >= 121.0
    assert err["horiz"][back].max() < 1.5
    assert has(out, EkfStatus.POS_HORIZ_ABS)[back].all()
    assert not health(out, EstimatorHealth.DEAD_RECKONING)[back].any()


def test_glitch_of_50_m_for_10_s_is_rejected() -> None:
    flight = hover(100.0)
    glitch = window(flight, 60.0, 70.0)
    flight.meas[glitch, MEAS.slice("gnss_pos").start] += 50.0  # 50 m north
    est = Estimator(PARAMS)
    out = est.run(flight.meas)
    err = sim.errors(flight, out)
    later = flight.t[1:] >= 10.0  # after the first fix set the position (a reset, by design)
    jump = np.abs(np.diff(out[:, E_POS : E_POS + 2], axis=0))[later].max()
    print(f"during the glitch: max error {err['horiz'][glitch].max():.2f} m, max step {jump:.3f} m")
    assert err["horiz"][window(flight, 60.0, 100.0)].max() <= 2.0
    assert jump <= 2.0
    assert est.counts.gnss_pos_rejected >= 45  # every fix of the 10 s at 5 Hz, less the edge
    assert est.counts.gnss_pos_resets == 0
    assert has(out, EkfStatus.GPS_GLITCHING)[window(flight, 60.3, 70.0)].all()
    assert not has(out, EkfStatus.GPS_GLITCHING)[flight.t >= 70.5].any()
    assert has(out, EkfStatus.POS_HORIZ_ABS)[flight.t >= 2.0].all()


@pytest.mark.parametrize("failure", ["zero", "silent"])
def test_magnetometer_failure_is_reported_and_heading_holds(failure: str) -> None:
    """SIM_MAG1_FAIL: a compass reading zero (norm check) or no samples at all (timeout)."""
    flight = sim.fly(120.0, SEED)
    failed = window(flight, 60.0, 90.0)
    if failure == "zero":
        flight.meas[failed, MEAS.slice("mag")] = 0.0
    else:
        flight.meas[failed, MEAS.slice("mag_new")] = 0.0
    est = Estimator(PARAMS)
    out = est.run(flight.meas)
    err = sim.errors(flight, out)
    assert health(out, EstimatorHealth.MAG_TIMEOUT)[window(flight, 61.1, 90.0)].all()
    if failure == "zero":
        assert est.counts.mag_rejected >= 2900  # 30 s at 100 Hz
        assert health(out, EstimatorHealth.MAG_REJECTED)[window(flight, 60.1, 90.0)].all()
    drift = np.rad2deg(np.abs(err["heading"][failed]).max())
    print(f"heading error without the compass: {drift:.2f} deg")
    assert drift <= 3.0
    assert not health(out, EstimatorHealth.MAG_TIMEOUT)[flight.t >= 91.0].any()
    assert has(out, EkfStatus.ATTITUDE)[flight.t >= 2.0].all()


def test_baro_loss_falls_back_to_gnss_height() -> None:
    flight = sim.fly(120.0, SEED)
    lost = window(flight, 60.0, 100.0)
    flight.meas[lost, MEAS.slice("baro_new")] = 0.0
    out = Estimator(PARAMS).run(flight.meas)
    err = sim.errors(flight, out)
    on_gnss = window(flight, 61.1, 100.0)
    assert health(out, EstimatorHealth.BARO_TIMEOUT)[on_gnss].all()
    assert health(out, EstimatorHealth.GNSS_HEIGHT)[on_gnss].all()
    assert has(out, EkfStatus.POS_VERT_ABS)[flight.t >= 2.0].all()
    vmax = err["vert"][lost].max()
    print(f"vertical error on GNSS height: {vmax:.2f} m")
    assert vmax <= 2.0
    back = flight.t >= 101.0
    assert not health(out, EstimatorHealth.GNSS_HEIGHT)[back].any()
    assert err["vert"][back].max() <= 1.0


def test_sigmas_are_consistent_in_dead_reckoning() -> None:
    """The reported uncertainty covers the error it reports (a 3-sigma bound)."""
    flight = hover(100.0)
    flight.meas[flight.t >= 60.0, MEAS.slice("gnss_new")] = 0.0
    est = Estimator(PARAMS)
    est.run(flight.meas)
    e = math.hypot(*(np.array(est.pos_ned_m[:2]) - flight.pos[-1, :2]))
    assert e <= 3.0 * est.sigmas["pos_horiz_m"]
