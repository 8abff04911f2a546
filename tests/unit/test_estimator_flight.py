"""Issue 15's estimator accuracy in the flight loop: a 3-minute AUTO mission flown on the
estimate (AHRS_EKF_TYPE 3) with the default sensors ([sensors.*] of params/dodeca_pav.toml),
5 m/s of wind and light turbulence; the estimate against the plant's truth, 10 times a second.
docs/estimator.md ("In the flight loop") quotes the table this prints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pinned import on_estimate

from sitl.inputs import (
    Arm,
    FlightMode,
    MissionCommand,
    MissionItem,
    SetMode,
    SetParam,
    UploadMission,
)
from sitl.params import Params
from sitl.rotations import dcm_of
from sitl.vehicle.facade import Vehicle

pytestmark = pytest.mark.slow

ALT_M = 15.0
#: a 60 m square at WPNAV_SPEED (5 m/s), flown for 3 minutes: the vehicle faces each leg, so
#: the first (east) turns it a quarter right after the take-off and each corner another, which
#: separates the tilt from the horizontal accelerometer bias (at rest the same to the levelling)
CORNERS = ((0.0, 60.0), (60.0, 60.0), (60.0, 0.0), (0.0, 0.0))
FLIGHT_S = 180.0
SAMPLE_TICKS = 100  # 10 Hz


def _mission() -> tuple[MissionItem, ...]:
    items = [MissionItem(1, MissionCommand.NAV_TAKEOFF, (0.0, 0.0, -ALT_M))]
    for n, e in CORNERS * 3:
        items.append(MissionItem(len(items) + 1, MissionCommand.NAV_WAYPOINT, (n, e, -ALT_M)))
    items.append(MissionItem(len(items) + 1, MissionCommand.NAV_LAND))
    return tuple(items)


def _tilt_heading(q_est: tuple[float, ...], q_true: tuple[float, ...]) -> tuple[float, float]:
    """(angle between the body z axes, estimated minus true heading), rad."""
    re, rt = dcm_of(*q_est), dcm_of(*q_true)  # row-major body -> NED
    cz = re[2] * rt[2] + re[5] * rt[5] + re[8] * rt[8]
    dyaw = math.atan2(re[3], re[0]) - math.atan2(rt[3], rt[0])
    return math.acos(min(1.0, max(-1.0, cz))), (dyaw + math.pi) % (2.0 * math.pi) - math.pi


def fly(params: Params, seed: int = 5) -> dict:
    """The mission on the estimate: per 0.1 s (time s, tilt error rad, heading error rad,
    horizontal and vertical position error m, velocity error m/s, largest gyro bias error
    rad/s, true position NED m), and (item, time s) of each mission item reached."""
    v = Vehicle(on_estimate(params), seed=seed)
    for p, val in (("SIM_WIND_SPD", 5.0), ("SIM_WIND_DIR", 270.0), ("SIM_WIND_TURB", 7.7)):
        assert v.handle(SetParam(p, val)).ok  # 5 m/s from the west, light turbulence (W20)
    items = _mission()
    assert v.handle(UploadMission(items)).ok
    assert v.handle(SetMode(FlightMode.AUTO)).ok
    while v.prearm_failure():  # the estimator's alignment and the first fix
        v.advance(10)
    assert v.handle(Arm()).ok
    t0 = v.time_us
    rows, reached = [], []
    while v.time_us - t0 < FLIGHT_S * 1e6:
        v.advance(SAMPLE_TICKS)
        st, est = v.plant.state(), v.estimator
        tilt, heading = _tilt_heading(est.q_body_to_ned, st.q_body_to_ned)
        gb, _ = v.sensors.imu_bias()
        rows.append(
            (
                (v.time_us - t0) * 1e-6, tilt, heading,
                math.dist(est.pos_ned_m[:2], st.pos_ned_m[:2]),
                abs(est.pos_ned_m[2] - st.pos_ned_m[2]),
                math.dist(est.vel_ned_m_s, st.vel_ned_m_s),
                max(abs(a - b) for a, b in zip(est.gyro_bias_rad_s, gb, strict=True)),
                *st.pos_ned_m,
            )
        )  # fmt: skip
        for e in v.drain_events():
            if e.kind == "mission_item_reached":
                reached.append((int(e.value), (e.time_us - t0) * 1e-6))
    return {"rows": np.array(rows), "reached": reached, "items": items}


@pytest.fixture(scope="module")
def flight(params: Params) -> dict:
    return fly(params)


def test_accuracy_in_a_three_minute_mission_on_the_estimate(flight: dict) -> None:
    a = flight["rows"]
    deg = math.degrees

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

    table = {
        "tilt_rms_deg": deg(rms(a[:, 1])),
        "tilt_max_deg": deg(a[:, 1].max()),
        "heading_rms_deg": deg(rms(a[:, 2])),
        "horiz_rms_m": rms(a[:, 3]),
        "vert_rms_m": rms(a[:, 4]),
        "vel_rms_m_s": rms(a[:, 5]),
        "gyro_bias_err_after_60_s": float(a[a[:, 0] >= 60.0, 6].max()),
    }
    print({k: round(v, 4) for k, v in table.items()})  # docs/estimator.md quotes these
    assert table["tilt_rms_deg"] <= 0.5
    assert table["tilt_max_deg"] <= 2.0
    assert table["heading_rms_deg"] <= 1.5
    assert table["horiz_rms_m"] <= 1.5
    assert table["vert_rms_m"] <= 1.0
    assert table["vel_rms_m_s"] <= 0.3
    # converged within 60 s: within 15 % of the turn-on sigma (8.7e-3 rad/s), every axis
    assert table["gyro_bias_err_after_60_s"] <= 1.3e-3


def test_the_mission_on_the_estimate_reaches_each_waypoint_within_2_5_m(flight: dict) -> None:
    a, items = flight["rows"], flight["items"]
    waypoints = {it.seq: it for it in items if it.command is MissionCommand.NAV_WAYPOINT}
    reached = [(i, t) for i, t in flight["reached"] if i in waypoints]
    assert len(reached) >= 9, reached  # the square at least twice round in the 3 minutes
    for i, t in reached:
        # the truth's closest approach on the way in (the estimate declares the waypoint
        # reached within WPNAV_RADIUS, 2 m, and turns): README, within 2.5 m of each waypoint
        w = (a[:, 0] > t - 10.0) & (a[:, 0] <= t + 1.0)
        miss = np.min(np.linalg.norm(a[w, 7:10] - waypoints[i].pos_ned_m, axis=1))
        assert miss < 2.5, (i, t, miss)
