"""Bad inputs are refused with a reason, never a crash; pilot-input wire forms; determinism."""

import math

import pytest

from sitl.autopilot.pilot import (
    from_manual_control,
    from_rc,
    shape_stick,
    throttle_to_climb,
    throttle_to_thrust,
)
from sitl.inputs import (
    AttitudeTarget,
    ChangeSpeed,
    FlightMode,
    GuidedTarget,
    MissionCommand,
    MissionItem,
    PilotInput,
    Result,
    SetHome,
    SetMissionCurrent,
    SetMode,
    SetParam,
    StartMission,
    UploadMission,
)
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.scenario import Failures, Scenario


def test_manual_control_signs_follow_the_joystick():
    p = from_manual_control(x=1000, y=0, z=500, r=0)  # stick forward
    assert p.pitch == -1.0 and p.throttle == 0.5
    assert from_manual_control(0, 1000, 0, 0).roll == 1.0  # stick right
    assert from_manual_control(0, 0, 0, 1000).yaw == 1.0  # twist right
    assert from_manual_control(0, 0, 5000, 0).throttle == 1.0  # clipped
    with pytest.raises(ValueError):
        from_manual_control(math.nan, 0, 0, 0)


def test_rc_channels_in_ardupilot_order():
    p = from_rc(2000, 1000, 1500, 1500)
    assert (
        p.roll == 1.0 and p.pitch == -1.0 and p.throttle == 0.5 and p.yaw == 0.0
    )  # low ch2 = nose down


def test_stick_shaping():
    assert shape_stick(0.04, 0.05, 0.3) == 0.0  # dead band
    assert shape_stick(1.0, 0.05, 0.3) == pytest.approx(1.0)
    assert shape_stick(-1.0, 0.05, 0.3) == pytest.approx(-1.0)
    assert 0.0 < shape_stick(0.5, 0.05, 0.3) < 0.5  # expo: softer about centre
    assert throttle_to_thrust(0.5, 0.4998) == pytest.approx(0.4998)  # mid stick = hover
    assert throttle_to_thrust(1.0, 0.4998) == pytest.approx(1.0)
    assert throttle_to_climb(0.55, 0.1, 3.0, 2.0) == 0.0 and throttle_to_climb(
        1.0, 0.1, 3.0, 2.0
    ) == pytest.approx(3.0)
    assert throttle_to_climb(0.0, 0.1, 3.0, 2.0) == pytest.approx(-2.0)


@pytest.mark.parametrize(
    "cmd",
    [
        SetMode(99),  # type: ignore[arg-type]
        SetMode("GUIDED"),  # type: ignore[arg-type]
        ChangeSpeed(1e6),
        SetHome((math.nan, 0.0, 0.0)),
        SetHome((1e12, 0.0, 0.0)),
        SetParam("ANGLE_MAX", math.nan),
        SetParam("ANGLE_MAX", 1e300),
        SetParam("", 1.0),
        SetMissionCurrent(5),
        StartMission(1),
        UploadMission((MissionItem(2, MissionCommand.NAV_WAYPOINT),)),
        UploadMission((MissionItem(1, 999),)),  # type: ignore[arg-type]
        UploadMission((MissionItem(1, MissionCommand.NAV_WAYPOINT, (math.inf, 0.0, 0.0)),)),
        GuidedTarget(pos_ned_m=(1e9, 0.0, -10.0)),
        AttitudeTarget((math.nan, 0.0, 0.0, 0.0), None, 0.5),
        AttitudeTarget((1.0, 0.0, 0.0, 0.0), None, 2.0),
        "not a command",
    ],
)
def test_bad_commands_are_refused_with_a_reason(params, cmd):
    v = Vehicle(params)
    v.start_hover(10.0)
    before = v.state_digest()
    r = v.handle(cmd)  # type: ignore[arg-type]
    assert r.result is not Result.ACCEPTED and r.reason
    assert len(r.reason) <= 50
    assert v.state_digest() == before  # nothing changed
    v.step()
    assert v.mode is FlightMode.GUIDED and v.armed


def test_same_inputs_same_digests_and_the_seed_matters(params):
    def run(seed):
        sc = Scenario(params, seed=seed).hover(10.0)
        sc.at(0.0, SetParam("SIM_WIND_SPD", 5.0), SetParam("SIM_WIND_TURB", 10.0))
        sc.at(0.5, GuidedTarget(pos_ned_m=(5.0, 2.0, -11.0)), PilotInput(throttle=0.5))
        sc.at(1.0, Failures.stopped(4))
        sc.run(2.0)
        return sc.vehicle.state_digest(), sc.vehicle.truth.n

    a, b, c = run(1), run(1), run(2)
    assert a == b
    assert a[0] != c[0] and a[1] != c[1]
