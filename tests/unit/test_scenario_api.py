"""The scenario API itself: when scheduled items apply, what the trajectory holds, bad input."""

import math

import numpy as np
import pytest

from sitl.errors import InputError
from sitl.inputs import Arm, FlightMode, PilotInput, Result, SetMode, Takeoff
from sitl.vehicle.scenario import Failures, NoPilot, Scenario, Wind, run_scenario


def test_items_apply_at_their_tick_in_order_and_answers_are_kept(params):
    sc = Scenario(params)
    sc.at(0.5, SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0))
    sc.at(0.25, Takeoff(5.0))  # before GUIDED: refused
    tr = sc.run(1.0, sample_hz=100)
    times = [t for t, _, _ in tr.results]
    assert times == [0.25, 0.5, 0.5, 0.5]
    assert tr.results[0][2].result is Result.FAILED
    assert all(r.ok for _, _, r in tr.results[1:])
    assert tr.mode[tr.at(0.49)] == FlightMode.STABILIZE and tr.mode[tr.at(0.5)] == FlightMode.GUIDED
    assert tr.armed[tr.at(0.5)] and not tr.armed[tr.at(0.49)]
    assert [e.kind for e in tr.events][:3] == ["mode", "armed", "liftoff"]


def test_trajectory_shapes_and_sample_rate(params):
    tr = run_scenario(params, [(0.0, Wind((0.0, 3.0, 0.0)))], 2.0, hover_alt_m=10.0, sample_hz=25)
    n = len(tr.t_s)
    assert n == 51 and tr.t_s[0] == 0.0 and tr.t_s[-1] == pytest.approx(2.0)
    assert tr.pos_ned_m.shape == (n, 3) and tr.motor_speed_rad_s.shape == (n, 12)
    assert tr.motor_cmd_rad_s.shape == (n, 12) and tr.euler_rad.shape == (n, 3)
    assert tr.altitude_m[0] == pytest.approx(10.0)
    assert np.all(np.isfinite(tr.pos_ned_m))


def test_failures_and_pilot_items(params):
    sc = Scenario(params).hover(10.0, FlightMode.ALT_HOLD)
    sc.at(0.0, PilotInput(throttle=0.5))
    sc.at(0.5, Failures.stopped(5), NoPilot)
    tr = sc.run(1.5, sample_hz=100)
    w5 = tr.motor_speed_rad_s[:, 4]
    assert w5[-1] < 0.8 * w5[0]  # rotor 5 spins down
    assert tr.events_of("motor_failure_detected")[0].value == 5.0


@pytest.mark.parametrize(
    "bad",
    [
        lambda sc: sc.at(-1.0, Arm()),
        lambda sc: sc.at(math.nan, Arm()),
        lambda sc: sc.at(0.0, "arm"),
        lambda sc: sc.at(0.0, 42),
        lambda sc: sc.run(0.0),
        lambda sc: sc.run(math.inf),
        lambda sc: sc.run(1.0, sample_hz=1e9),
        lambda sc: Failures.stopped(13),
        lambda sc: sc.hover(-5.0),
    ],
)
def test_bad_scenario_input_is_an_error_that_says_why(params, bad):
    sc = Scenario(params)
    with pytest.raises((InputError, ValueError)) as exc:
        bad(sc)
    assert str(exc.value)
