"""Manual and automatic flight through the scenario API, closed loop (issue 3 tests)."""

import math

import numpy as np
import pytest
from pinned import on_truth

from sitl import load_params
from sitl.inputs import (
    Arm,
    FlightMode,
    MissionCommand,
    MissionItem,
    PilotInput,
    SetMode,
    SetParam,
    StartMission,
    UploadMission,
)
from sitl.params import default_params_path
from sitl.vehicle.scenario import Scenario


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about something else and fly from boot (pinned.py)."""
    return on_truth(params)


MID = PilotInput(throttle=0.5)


def test_stabilize_throttle_up_climbs(params):
    sc = Scenario(params)
    sc.at(0.0, PilotInput(throttle=0.0), Arm())
    sc.at(0.5, PilotInput(throttle=0.75))
    tr = sc.run(4.0)
    assert tr.results[0][2].ok
    assert tr.altitude_m[-1] > 3.0 and -tr.vel_ned_m_s[-1, 2] > 2.0


@pytest.fixture(scope="module")
def empty():
    return on_truth(load_params(default_params_path().parent / "dodeca_pav_empty.toml"))


@pytest.mark.parametrize("airframe", ["full", "empty"])
def test_stabilize_mid_stick_hovers(params, empty, airframe):
    sc = Scenario(params if airframe == "full" else empty)
    sc.vehicle.start_hover(10.0, FlightMode.STABILIZE)
    sc.at(0.0, MID)
    tr = sc.run(10.0)
    assert (
        np.max(np.abs(tr.altitude_m - 10.0)) < 0.5
    )  # MOT_THST_HOVER at mid stick: thrust = weight


@pytest.mark.parametrize(
    "heading_deg, stick, axis, sign",
    [
        (0.0, PilotInput(roll=0.5, throttle=0.5), 1, +1),  # roll right: bank right, drift east
        (0.0, PilotInput(pitch=-0.5, throttle=0.5), 0, +1),  # pitch forward: nose down, fly north
        (
            90.0,
            PilotInput(pitch=-0.5, throttle=0.5),
            1,
            +1,
        ),  # pitch forward at heading 90: fly east
    ],
)
def test_stabilize_sticks_bank_and_fly_the_right_way(params, heading_deg, stick, axis, sign):
    sc = Scenario(params)
    sc.vehicle.start_hover(20.0, FlightMode.STABILIZE, yaw_rad=math.radians(heading_deg))
    sc.at(0.0, MID)
    sc.at(0.5, stick)
    sc.at(3.5, MID)
    tr = sc.run(7.0)
    i = tr.at(3.0)
    roll, pitch = np.degrees(tr.euler_rad[i, :2])
    if stick.roll > 0:
        assert roll > 5.0 and abs(pitch) < 0.5
    else:
        assert pitch < -5.0 and abs(roll) < 0.5
    moved = tr.pos_ned_m[tr.at(7.0), axis] - tr.pos_ned_m[0, axis]
    other = tr.pos_ned_m[tr.at(7.0), 1 - axis] - tr.pos_ned_m[0, 1 - axis]
    assert sign * moved > 3.0 and abs(other) < 0.1 * abs(moved)
    # released: level again
    assert np.max(np.abs(np.degrees(tr.euler_rad[tr.window(5.0, 7.0), :2]))) < 0.5


@pytest.mark.parametrize("airframe", ["full", "empty"])
def test_alt_hold_holds_altitude_for_60_s(params, empty, airframe):
    sc = Scenario(params if airframe == "full" else empty)
    sc.vehicle.start_hover(10.0, FlightMode.ALT_HOLD)
    sc.at(0.0, MID)
    tr = sc.run(60.0, sample_hz=10)
    assert np.max(np.abs(tr.altitude_m - 10.0)) < 0.5


def test_alt_hold_throttle_sets_climb_rate(params):
    sc = Scenario(params)
    sc.vehicle.start_hover(10.0, FlightMode.ALT_HOLD)
    sc.at(0.0, PilotInput(throttle=1.0))
    sc.at(4.0, PilotInput(throttle=0.0))
    tr = sc.run(8.0)
    assert -tr.vel_ned_m_s[tr.at(3.5), 2] == pytest.approx(3.0, abs=0.15)  # PILOT_SPEED_UP
    assert -tr.vel_ned_m_s[tr.at(7.5), 2] == pytest.approx(-2.0, abs=0.15)  # PILOT_SPEED_DN


def test_loiter_holds_position_in_still_air(params):
    sc = Scenario(params)
    sc.vehicle.start_hover(10.0, FlightMode.LOITER)
    sc.at(0.0, MID)
    sc.at(1.0, PilotInput(roll=1.0, throttle=0.5))
    sc.at(4.0, MID)
    tr = sc.run(12.0, sample_hz=10)
    assert tr.pos_ned_m[tr.at(4.0), 1] > 5.0  # roll stick: flew right (east at heading 0)
    stop = tr.pos_ned_m[tr.at(8.0), :2]
    drift = np.hypot(*(tr.pos_ned_m[tr.window(8.0, 12.0), :2] - stop).T)
    assert np.max(drift) < 1.0


def test_loiter_holds_position_in_wind_with_gusts(params):
    sc = Scenario(params, seed=3)
    sc.vehicle.start_hover(10.0, FlightMode.LOITER)
    sc.at(
        0.0,
        MID,
        SetParam("SIM_WIND_SPD", 10.0),
        SetParam("SIM_WIND_DIR", 270.0),
        SetParam("SIM_WIND_TURB", 15.0),
    )
    # moderate turbulence (W20 = 15 m/s) at 10 m: Dryden sigma_u = sigma_v = 0.1 W20 / 0.204^0.4
    # = 2.8 m/s, sigma_w = 1.5 m/s
    tr = sc.run(30.0, sample_hz=10)
    err = np.hypot(tr.pos_ned_m[:, 0], tr.pos_ned_m[:, 1])
    assert np.max(err) < 3.0


def test_four_waypoint_mission_flown_in_order_then_landed(params):
    items = (
        MissionItem(1, MissionCommand.NAV_TAKEOFF, (0.0, 0.0, -10.0)),
        MissionItem(2, MissionCommand.NAV_WAYPOINT, (20.0, 0.0, -10.0)),
        MissionItem(3, MissionCommand.NAV_WAYPOINT, (20.0, 20.0, -12.0), param1=1.0),
        MissionItem(4, MissionCommand.DO_CHANGE_SPEED, param2=8.0),
        MissionItem(5, MissionCommand.NAV_WAYPOINT, (0.0, 20.0, -12.0)),
        MissionItem(6, MissionCommand.NAV_WAYPOINT, (0.0, 0.0, -10.0)),
        MissionItem(7, MissionCommand.NAV_LAND),
    )
    sc = Scenario(params)
    sc.at(0.0, UploadMission(items), SetMode(FlightMode.AUTO), Arm())
    tr = sc.run(110.0, sample_hz=5)
    assert all(r.ok for _, _, r in tr.results)
    reached = [int(e.value) for e in tr.events_of("mission_item_reached")]
    assert reached == [1, 2, 3, 4, 5, 6, 7]
    assert tr.events_of("mission_complete")
    assert tr.landed[-1] and not tr.armed[-1]
    assert tr.touchdowns_m_s and max(tr.touchdowns_m_s) < 1.0
    end = tr.pos_ned_m[-1]
    assert (
        math.hypot(end[0], end[1]) < 2.5
    )  # NAV_LAND at 0, 0: where the last waypoint was reached (2 m radius)


def test_mission_loiter_time_then_return_to_launch(params):
    items = (
        MissionItem(1, MissionCommand.NAV_TAKEOFF, (0.0, 0.0, -8.0)),
        MissionItem(2, MissionCommand.NAV_LOITER_TIME, (10.0, 0.0, -8.0), param1=5.0),
        MissionItem(3, MissionCommand.NAV_RETURN_TO_LAUNCH),
    )
    sc = Scenario(params)
    sc.at(0.0, UploadMission(items), SetMode(FlightMode.GUIDED), Arm(), StartMission(1))
    tr = sc.run(60.0, sample_hz=10)
    reached = {int(e.value): e.time_us * 1e-6 for e in tr.events_of("mission_item_reached")}
    assert sorted(reached) == [1, 2, 3]
    current = [int(e.value) for e in tr.events_of("mission_current")]
    assert current == [1, 2, 3]
    arrive = next(
        t for t, p in zip(tr.t_s, tr.pos_ned_m, strict=True) if math.hypot(p[0] - 10.0, p[1]) < 2.0
    )
    assert reached[2] - arrive == pytest.approx(5.0, abs=0.3)  # held 5 s at the point
    assert np.max(tr.altitude_m) == pytest.approx(params.autopilot.rtl_alt, abs=0.3)  # RTL_ALT
    assert tr.landed[-1] and not tr.armed[-1]
    assert math.hypot(*tr.pos_ned_m[-1, :2]) < 1.0  # at home


def test_mode_changes_in_wind_keep_position(params):
    sc = Scenario(params, seed=1)
    sc.vehicle.start_hover(10.0, FlightMode.LOITER)
    sc.at(0.0, MID, SetParam("SIM_WIND_SPD", 10.0), SetParam("SIM_WIND_DIR", 270.0))
    sc.at(20.0, SetMode(FlightMode.GUIDED))
    sc.at(25.0, SetMode(FlightMode.LOITER))
    tr = sc.run(30.0, sample_hz=10)
    p0 = tr.pos_ned_m[tr.at(20.0), :2]
    moved = np.hypot(*(tr.pos_ned_m[tr.window(20.0, 30.0), :2] - p0).T)
    assert np.max(moved) < 0.1  # the learned wind stays in the velocity integrators


@pytest.mark.parametrize("here, expected_north_m", [(False, 0.0), (True, 20.0)])
def test_mission_land_at_home_or_where_the_vehicle_is(params, here, expected_north_m):
    items = (
        MissionItem(1, MissionCommand.NAV_TAKEOFF, (0.0, 0.0, -8.0)),
        MissionItem(2, MissionCommand.NAV_WAYPOINT, (20.0, 0.0, -8.0)),
        MissionItem(3, MissionCommand.NAV_LAND, (0.0, 0.0, 0.0), here=here),
    )
    sc = Scenario(params)
    sc.at(0.0, UploadMission(items), SetMode(FlightMode.AUTO), Arm())
    tr = sc.run(60.0, sample_hz=5)
    assert [int(e.value) for e in tr.events_of("mission_item_reached")] == [1, 2, 3]
    assert tr.landed[-1]
    assert tr.pos_ned_m[-1][0] == pytest.approx(expected_north_m, abs=2.5)
