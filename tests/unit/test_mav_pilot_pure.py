"""Pilot input from MANUAL_CONTROL (ArduCopter's reading) and RC_CHANNELS_OVERRIDE (the spec's)."""

import pytest

from mavlink_bridge.pilot import (
    INT16_MAX,
    UINT16_MAX,
    Axis,
    Overrides,
    PilotError,
    manual_control_axes,
    pwm_to_stick,
    rc_override_updates,
)
from sitl.inputs import PilotInput


def test_manual_control_reading():
    # stick forward (x +1000) is nose down: pitch -1; right is roll right; twist right is yaw right
    u = manual_control_axes(x=1000, y=500, z=500, r=-250)
    assert u == {Axis.PITCH: -1.0, Axis.ROLL: 0.5, Axis.THROTTLE: 0.5, Axis.YAW: -0.25}
    assert manual_control_axes(0, 0, -1, 0) is None  # z < 0: the whole packet is ignored
    assert manual_control_axes(INT16_MAX, 0, 300, INT16_MAX) == {Axis.ROLL: 0.0, Axis.THROTTLE: 0.3}
    with pytest.raises(PilotError, match="pitch"):
        manual_control_axes(1500, 0, 500, 0)
    with pytest.raises(PilotError, match="throttle"):
        manual_control_axes(0, 0, 1001, 0)


def test_rc_override_release_and_ignore_codes():
    raw = (
        [1500, 0, UINT16_MAX, 1700]
        + [UINT16_MAX] * 4
        + [0, UINT16_MAX, UINT16_MAX - 1, 1200]
        + [0] * 6
    )
    assert rc_override_updates(raw) == {1: 1500, 2: None, 4: 1700, 11: None, 12: 1200}
    with pytest.raises(PilotError, match="channel 3"):
        rc_override_updates([1500, 1500, 3000, 1500])


def test_pwm_directions_as_arducopter():
    assert pwm_to_stick(Axis.PITCH, 1000) == -1.0  # low PWM on channel 2: stick forward, nose down
    assert pwm_to_stick(Axis.ROLL, 2000) == 1.0
    assert pwm_to_stick(Axis.THROTTLE, 1500) == 0.5
    assert pwm_to_stick(Axis.YAW, 2200) == 1.0  # clamped to full travel
    assert pwm_to_stick(Axis.THROTTLE, 900) == 0.0


def test_overrides_combine_sources_and_expire_in_sim_time():
    o = Overrides()
    o.update(manual_control_axes(0, 0, 500, 0), now_us=0, as_pwm=False)
    assert o.pilot() == PilotInput(throttle=0.5)
    o.update({Axis.ROLL: 2000}, now_us=1_000_000, as_pwm=True)
    assert o.pilot() == PilotInput(roll=1.0, throttle=0.5)
    assert o.next_expiry_us(3_000_000) == 3_000_000
    assert not o.expire(2_999_999, 3_000_000)
    assert o.expire(3_000_000, 3_000_000)
    assert o.pilot() == PilotInput(roll=1.0)  # the throttle expired, roll (set later) still holds
    assert o.expire(4_000_000, 3_000_000) and o.pilot() is None
    o.update({Axis.THROTTLE: 0.4}, 0, as_pwm=False)
    assert not o.expire(10**12, -1)  # negative RC_OVERRIDE_TIME: never expires
    o.update({Axis.THROTTLE: None}, 0, as_pwm=False)
    assert o.pilot() is None
