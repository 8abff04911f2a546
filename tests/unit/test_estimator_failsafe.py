"""Issue 15, item 5: the autopilot's reactions to what the estimator says, flying on the
estimate (`pinned.on_estimate`): GNSS lost in a GUIDED hover flies on dead reckoning, then
ArduCopter's EKF failsafe ("EKF variance", FS_EKF_ACTION, FS_EKF_THRESH) lands on the dead-reckoned
position estimate and near where the GNSS was lost; a glitch beyond the gate is rejected and
said ("GPS Glitch or Compass error", "Glitch cleared") with no jump in the estimate. (The same
over UDP with the SIM_* parameters: tests/integration/test_mav_sensor_faults.py.)"""

from __future__ import annotations

import math

import pytest
from pinned import on_estimate

from sitl.autopilot.estimator_layout import EkfStatus
from sitl.autopilot.events import EventKind, Failsafe
from sitl.inputs import FlightMode, GuidedTarget, SetParam
from sitl.params import Params
from sitl.physics.sensors.bank import Fault
from sitl.vehicle.facade import Vehicle

pytestmark = pytest.mark.slow


@pytest.fixture
def params(params: Params) -> Params:
    return on_estimate(params)


def _hover(params: Params, seed: int, seconds: float = 10.0) -> Vehicle:
    v = Vehicle(params, seed=seed)
    v.start_hover(10.0)
    assert v.handle(GuidedTarget(pos_ned_m=(0.0, 0.0, -10.0))).ok
    v.run(seconds)
    v.drain_events()
    return v


def _horizontal(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_gnss_lost_in_a_hover_dead_reckons_then_lands_near_where_it_was_lost(params):
    v = _hover(params, seed=3)
    lost_at = v.plant.state().pos_ned_m
    v.sensors.set_fault(Fault.GNSS_ENABLE, 0.0)
    drift, touchdown, flags = 0.0, None, {}
    for i in range(45):  # 45 s: dead reckoning, the failsafe, a landing from 10 m
        v.run(1.0)
        flags[i + 1] = v.estimator.status
        st = v.plant.state()
        if v.time_us * 1e-6 <= 10.0 + 30.0:
            drift = max(drift, _horizontal(st.pos_ned_m, lost_at))
        if touchdown is None and v.plant.landed:
            touchdown = st.pos_ned_m
    events = v.drain_events()
    texts = [e.text for e in events]
    assert drift <= 10.0, drift  # true horizontal drift over the 30 s after the loss
    assert touchdown is not None and _horizontal(touchdown, lost_at) <= 10.0
    assert "EKF3 IMU0 GNSS timeout: dead reckoning" in texts
    fs = [e for e in events if e.kind is EventKind.FAILSAFE_EKF]
    assert [e.text for e in fs] == ["EKF variance"]
    # the estimate gives up the absolute position 10 s after the last fix (EKF3's
    # posRetryTimeUseVel_ms: the drag fusion aids the velocity), then ekf_check's 10 bad
    # checks at 10 Hz
    assert 10.0 + 10.0 + 0.8 <= fs[0].time_us * 1e-6 <= 10.0 + 10.0 + 1.1
    rel, absolute = EkfStatus.POS_HORIZ_REL, EkfStatus.POS_HORIZ_ABS
    assert absolute in flags[9] and absolute not in flags[11]
    # the dead-reckoned position stays relative (EKF3's doingWindRelNav) through the landing
    assert all(rel in flags[i] for i in range(1, 20))
    modes = [e.text for e in events if e.kind is EventKind.MODE]
    assert modes[0] == "Mode LAND (EKF failsafe)"
    assert any(e.kind is EventKind.TOUCHDOWN for e in events)


def test_without_fs_ekf_thresh_the_vehicle_holds_on_dead_reckoning(params):
    v = _hover(params, seed=3)
    assert v.handle(SetParam("FS_EKF_THRESH", 0.0)).ok
    v.sensors.set_fault(Fault.GNSS_ENABLE, 0.0)
    v.run(12.0)
    assert v.mode is FlightMode.GUIDED and not v.plant.landed
    assert not any(e.kind is EventKind.FAILSAFE_EKF for e in v.drain_events())


def test_fs_ekf_action_2_takes_alt_hold_and_the_failsafe_clears_when_gnss_is_back(params):
    v = _hover(params, seed=5)
    assert v.handle(SetParam("FS_EKF_ACTION", 2.0)).ok
    v.sensors.set_fault(Fault.GNSS_ENABLE, 0.0)
    v.run(12.0)  # 10 s to the absolute position's timeout, then 1 s of checks
    assert v.mode is FlightMode.ALT_HOLD
    assert v.active_failsafe() == Failsafe.EKF
    alt = -v.plant.state().pos_ned_m[2]
    assert abs(alt - 10.0) < 1.0  # ALT_HOLD holds the height on the baro
    v.sensors.set_fault(Fault.GNSS_ENABLE, 1.0)
    v.run(5.0)
    texts = [e.text for e in v.drain_events()]
    assert "EKF3 IMU0 is using GPS" in texts and "EKF failsafe cleared" in texts
    assert v.active_failsafe() == ""


def test_a_50_m_glitch_for_10_s_is_rejected_said_and_does_not_move_the_estimate(params):
    v = _hover(params, seed=6)
    worst = 0.0
    v.sensors.set_fault(Fault.GNSS_GLITCH_N_M, 50.0)
    for _ in range(100):  # 10 s in 0.1 s steps
        v.run(0.1)
        worst = max(worst, _horizontal(v.estimator.pos_ned_m, v.plant.state().pos_ned_m))
    v.sensors.set_fault(Fault.GNSS_GLITCH_N_M, 0.0)
    v.run(3.0)
    events = v.drain_events()
    glitch = [
        e.text for e in events if e.kind in (EventKind.GPS_GLITCH, EventKind.GPS_GLITCH_CLEARED)
    ]
    assert glitch == ["GPS Glitch or Compass error", "Glitch cleared"]
    assert worst <= 2.0, worst  # no jump of more than 2 m in the estimate
    assert v.mode is FlightMode.GUIDED  # a glitch alone is not an EKF failsafe
    assert _horizontal(v.plant.state().pos_ned_m, (0.0, 0.0)) < 2.5
