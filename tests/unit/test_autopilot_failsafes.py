"""Failsafes, each with its event and reason; timers in sim time (issue 3 item 8)."""

import math

import numpy as np
import pytest
from pinned import on_truth

from sitl.inputs import (
    FlightMode,
    GcsHeartbeat,
    GuidedTarget,
    PilotInput,
    Result,
    SetMode,
    SetParam,
)
from sitl.vehicle.scenario import NoPilot, Scenario


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about something else and fly from boot (pinned.py)."""
    return on_truth(params)


MID = PilotInput(throttle=0.5)


def test_pilot_input_loss_lands_and_disarms(params):
    sc = Scenario(params)
    sc.vehicle.start_hover(6.0, FlightMode.ALT_HOLD)
    sc.at(0.0, MID)
    sc.at(1.0, MID)  # the last input that arrives
    sc.at(2.5, NoPilot)  # input has stopped
    tr = sc.run(25.0, sample_hz=20)
    fs = tr.events_of("failsafe_input")
    # lost RC_OVERRIDE_TIME = 3 s after the last input arrived
    assert len(fs) == 1 and math.isclose(fs[0].time_us * 1e-6, 4.0, abs_tol=0.005)
    assert tr.mode[tr.at(3.9)] == FlightMode.ALT_HOLD and tr.mode[tr.at(4.1)] == FlightMode.LAND
    assert np.max(np.abs(tr.altitude_m[tr.window(1.0, 4.0)] - 6.0)) < 0.2  # sticks held until lost
    assert tr.touchdowns_m_s and max(tr.touchdowns_m_s) < 0.7
    assert not tr.armed[-1]
    assert sc.vehicle.telemetry().pilot is None


def test_pilot_input_loss_changes_nothing_in_guided(params):
    sc = Scenario(params)
    sc.vehicle.start_hover(6.0, FlightMode.GUIDED)
    sc.at(0.0, MID)
    sc.at(0.5, NoPilot)
    tr = sc.run(6.0, sample_hz=10)
    assert tr.events_of("failsafe_input")
    assert np.all(tr.mode == FlightMode.GUIDED) and np.max(np.abs(tr.altitude_m - 6.0)) < 0.1
    # and a manual mode is refused while the input is lost
    r = sc.vehicle.handle(SetMode(FlightMode.ALT_HOLD))
    assert r.result is Result.DENIED and r.reason == "Mode ALT_HOLD: pilot input lost"


def test_battery_low_returns_home(params):
    sc = Scenario(params)
    sc.vehicle.start_hover(10.0, FlightMode.GUIDED)
    sc.at(0.0, GuidedTarget(pos_ned_m=(30.0, 0.0, -10.0)))
    sc.at(15.0, SetParam("BATT_LOW_MAH", 161000.0))  # more than the pack holds after 15 s
    tr = sc.run(50.0, sample_hz=10)
    fs = tr.events_of("failsafe_battery")
    assert fs and fs[0].text == "Failsafe: battery low"
    assert FlightMode.RTL in set(tr.mode.tolist())
    i = tr.at(fs[0].time_us * 1e-6 + 0.1)
    assert tr.mode[i] == FlightMode.RTL
    assert tr.pos_ned_m[i, 0] > 29.0
    # climbs to RTL_ALT (15 m), then flies home
    assert np.max(tr.altitude_m) > 14.5
    assert math.hypot(*tr.pos_ned_m[-1, :2]) < 2.5


def test_geofence_breach_returns_home(params):
    sc = Scenario(params)
    sc.vehicle.start_hover(10.0, FlightMode.GUIDED)
    sc.at(0.0, SetParam("FENCE_RADIUS", 20.0))
    sc.at(0.1, GuidedTarget(pos_ned_m=(40.0, 0.0, -10.0)))
    tr = sc.run(40.0, sample_hz=10)
    fs = tr.events_of("failsafe_fence")
    assert len(fs) == 1 and fs[0].text == "Fence breached"
    t_fs = fs[0].time_us * 1e-6
    assert tr.pos_ned_m[tr.at(t_fs), 0] > 19.9
    assert tr.mode[tr.at(t_fs + 0.1)] == FlightMode.RTL
    assert np.max(tr.pos_ned_m[:, 0]) < 30.0  # turned back
    assert tr.events_of("failsafe_fence_cleared")
    assert math.hypot(*tr.pos_ned_m[-1, :2]) < 2.5


def test_gcs_failsafe_is_off_by_default_and_lands_when_enabled(params):
    for enable, expect in ((0, FlightMode.GUIDED), (3, FlightMode.LAND)):
        sc = Scenario(params)
        sc.vehicle.start_hover(10.0, FlightMode.GUIDED)
        sc.at(0.0, SetParam("FS_GCS_ENABLE", float(enable)), GcsHeartbeat(255))
        sc.at(1.0, GcsHeartbeat(255))
        tr = sc.run(7.0, sample_hz=10)
        assert tr.mode[-1] == expect
        assert bool(tr.events_of("failsafe_gcs")) == (enable != 0)
        if enable:
            assert math.isclose(
                tr.events_of("failsafe_gcs")[0].time_us * 1e-6, 6.0, abs_tol=0.005
            )  # FS_GCS_TIMEOUT 5 s
