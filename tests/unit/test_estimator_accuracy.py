"""The estimator against an analytic truth: 3 minutes of a figure-eight at 5 m/s with the
sensor errors of airframe.md section 4.6 (estimator_sim), the issue's accuracy thresholds, gyro
bias convergence and the GNSS lag compensation."""

from __future__ import annotations

import dataclasses

import estimator_sim as sim
import numpy as np
import pytest

from sitl.autopilot.estimator_layout import E_GB, E_STATUS, EkfStatus, EstimatorParams
from sitl.autopilot.estimator_view import Estimator

SEED = 1  # horizontal accelerometer turn-on bias 0.20 m/s^2: the median of section 4.6's draw
PARAMS = EstimatorParams(mag_declination_rad=sim.Sensors().declination_rad)


@pytest.fixture(scope="module")
def figure_eight() -> tuple[sim.Flight, np.ndarray]:
    flight = sim.fly(182.0, SEED)  # 2 s at rest (alignment), then 3 minutes of flight
    return flight, Estimator(PARAMS).run(flight.meas)


def test_accuracy_over_three_minutes(figure_eight: tuple[sim.Flight, np.ndarray]) -> None:
    flight, out = figure_eight
    err = sim.errors(flight, out)
    flying = flight.t >= 2.0
    deg = np.rad2deg
    table = {
        "tilt_rms_deg": deg(sim.rms(err["tilt"][flying])),
        "tilt_max_deg": deg(err["tilt"][flying].max()),
        "heading_rms_deg": deg(sim.rms(err["heading"][flying])),
        "horiz_rms_m": sim.rms(err["horiz"][flying]),
        "vert_rms_m": sim.rms(err["vert"][flying]),
        "vel_rms_m_s": sim.rms(err["vel"][flying]),
    }
    print(table)  # docs/estimator.md quotes these
    assert table["tilt_rms_deg"] <= 0.5
    assert table["tilt_max_deg"] <= 2.0
    assert table["heading_rms_deg"] <= 1.5
    assert table["horiz_rms_m"] <= 1.5
    assert table["vert_rms_m"] <= 1.0
    assert table["vel_rms_m_s"] <= 0.3
    # the flags of a healthy estimate all along the flight
    need = EkfStatus.ATTITUDE | EkfStatus.POS_HORIZ_ABS | EkfStatus.POS_VERT_ABS
    flags = out[flying, E_STATUS].astype(np.int64)
    assert np.all(flags & int(need) == int(need))
    assert not np.any(flags & int(EkfStatus.GPS_GLITCHING))


def test_gyro_biases_converge_within_60_s(figure_eight: tuple[sim.Flight, np.ndarray]) -> None:
    flight, out = figure_eight
    err = np.abs(out[:, E_GB : E_GB + 3] - flight.gyro_bias)
    after = flight.t >= 60.0
    # within 15 % of the turn-on sigma (8.7e-3 rad/s) from 60 s on, every axis
    assert err[after].max() <= 1.3e-3, err[after].max(axis=0)


def test_lag_compensation_beats_none() -> None:
    """The same lagged GNSS samples, fused against the delayed state or against the state now:
    at 5 m/s the 0.12 s lag is a 0.6 m along-track error uncompensated."""
    flight = sim.fly(62.0, SEED)
    fine = Estimator(PARAMS).run(flight.meas)
    blind = Estimator(dataclasses.replace(PARAMS, gnss_lag_s=0.0)).run(flight.meas)
    flying = flight.t >= 20.0
    h_fine = sim.rms(sim.errors(flight, fine)["horiz"][flying])
    h_blind = sim.rms(sim.errors(flight, blind)["horiz"][flying])
    print(f"horizontal RMS: compensated {h_fine:.3f} m, uncompensated {h_blind:.3f} m")
    assert h_fine < 0.7 * h_blind


def test_lagged_fix_compared_with_the_state_of_its_time() -> None:
    """Exact sensors, GNSS 0.12 s late: compared with the nominal state of its time of validity
    (the delay ring), each fix leaves the estimate on the truth while the vehicle accelerates
    away from rest; compared with the state now, it drags the estimate back along the track."""
    quiet = sim.Sensors(
        gyro_noise=0.0,
        gyro_rw=0.0,
        gyro_bias_sigma=0.0,
        accel_noise=0.0,
        accel_rw=0.0,
        accel_bias_sigma=0.0,
        gnss_pos_sigma=(0.0, 0.0, 0.0),
        gnss_vel_sigma=(0.0, 0.0, 0.0),
        baro_sigma=0.0,
        baro_drift_m_s=0.0,
        mag_sigma=0.0,
    )
    flight = sim.fly(40.0, SEED, quiet, rest_s=10.0)
    moving = flight.t > 10.0
    fine = sim.errors(flight, Estimator(PARAMS).run(flight.meas))["horiz"][moving]
    params = dataclasses.replace(PARAMS, gnss_lag_s=0.0)
    blind = sim.errors(flight, Estimator(params).run(flight.meas))["horiz"][moving]
    print(
        f"max horizontal error: compensated {fine.max():.4f} m, uncompensated {blind.max():.3f} m"
    )
    assert fine.max() < 0.02
    assert blind.max() > 0.1
