"""GUIDED targets as ArduCopter reads them: type_mask groups, frames, the local tangent plane."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.guided import (
    Home,
    TargetError,
    TypeMask,
    attitude_target,
    global_target,
    global_to_ned,
    local_target,
    ned_to_global,
)

HOME = Home(47.397742, 8.545594, 488.0)
POS_ONLY = 3576
VEL_ONLY = 3527
NAN3 = (math.nan, math.nan, math.nan)


def test_type_mask_groups_as_arducopter():
    assert TypeMask.decode(POS_ONLY) == TypeMask(
        pos=True, vel=False, acc=False, yaw=False, yaw_rate=False
    )
    assert TypeMask.decode(VEL_ONLY) == TypeMask(
        pos=False, vel=True, acc=False, yaw=False, yaw_rate=False
    )
    # one bit of a group is enough to ignore the whole group
    assert not TypeMask.decode(0b001).pos and not TypeMask.decode(0b010 << 3).vel
    assert TypeMask.decode(0) == TypeMask(True, True, True, True, True)
    assert (
        TypeMask.decode(POS_ONLY).encode() == POS_ONLY
        and TypeMask.decode(VEL_ONLY).encode() == VEL_ONLY
    )


def test_local_ned_position_is_about_home_and_ignored_fields_may_be_nan():
    t = local_target(
        mavlink.MAV_FRAME_LOCAL_NED,
        POS_ONLY,
        (20.0, 0.0, -10.0),
        NAN3,
        NAN3,
        math.nan,
        math.nan,
        current_pos_ned_m=(5.0, 5.0, -3.0),
        current_yaw_rad=1.0,
    )
    assert t.pos_ned_m == (20.0, 0.0, -10.0)
    assert t.vel_ned_m_s is None and t.yaw_rad is None and t.yaw_rate_rad_s is None


def test_local_offset_adds_the_current_position_without_turning():
    t = local_target(
        mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        POS_ONLY,
        (10.0, 0.0, -2.0),
        NAN3,
        NAN3,
        0.0,
        0.0,
        current_pos_ned_m=(1.0, 2.0, -10.0),
        current_yaw_rad=math.pi / 2,
    )
    assert t.pos_ned_m == pytest.approx((11.0, 2.0, -12.0))


def test_body_frames_turn_by_heading_and_yaw_is_relative():
    # heading east: 10 m forward is 10 m east of where the vehicle is
    mask = POS_ONLY & ~(1 << 10)  # position and yaw
    for frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED):
        t = local_target(
            frame,
            mask,
            (10.0, 0.0, 0.0),
            NAN3,
            NAN3,
            math.radians(30),
            0.0,
            current_pos_ned_m=(1.0, 2.0, -10.0),
            current_yaw_rad=math.pi / 2,
        )
        assert t.pos_ned_m == pytest.approx((1.0, 12.0, -10.0), abs=1e-9)
        assert t.yaw_rad == pytest.approx(math.radians(120))
    v = local_target(
        mavlink.MAV_FRAME_BODY_NED,
        VEL_ONLY,
        NAN3,
        (2.0, 1.0, -0.5),
        NAN3,
        0.0,
        0.0,
        current_pos_ned_m=(0.0, 0.0, 0.0),
        current_yaw_rad=math.pi / 2,
    )
    assert v.pos_ned_m is None
    assert v.vel_ned_m_s == pytest.approx(
        (-1.0, 2.0, -0.5), abs=1e-9
    )  # right is south when facing east


def test_nothing_commanded_holds_position_and_bad_input_is_refused():
    t = local_target(
        mavlink.MAV_FRAME_LOCAL_NED, 0xFFF, NAN3, NAN3, NAN3, 0.0, 0.0, (3.0, 4.0, -5.0), 0.0
    )
    assert t.pos_ned_m == (3.0, 4.0, -5.0) and t.vel_ned_m_s is None
    with pytest.raises(TargetError, match="not finite"):
        local_target(
            mavlink.MAV_FRAME_LOCAL_NED,
            POS_ONLY,
            (math.nan, 0.0, 0.0),
            NAN3,
            NAN3,
            0,
            0,
            (0, 0, 0),
            0,
        )
    with pytest.raises(TargetError, match="frame"):
        local_target(
            mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
            POS_ONLY,
            (1, 0, 0),
            NAN3,
            NAN3,
            0,
            0,
            (0, 0, 0),
            0,
        )
    with pytest.raises(TargetError, match="velocity"):
        local_target(
            mavlink.MAV_FRAME_LOCAL_NED, VEL_ONLY, NAN3, (1e4, 0.0, 0.0), NAN3, 0, 0, (0, 0, 0), 0
        )
    with pytest.raises(TargetError, match="not finite"):
        local_target(
            mavlink.MAV_FRAME_LOCAL_NED,
            VEL_ONLY,
            NAN3,
            (math.inf, 0.0, 0.0),
            NAN3,
            0,
            0,
            (0, 0, 0),
            0,
        )


def test_tangent_plane_distances_and_round_trip():
    # 1e-4 deg of latitude is 11.13 m at 47.4 deg (WGS-84 meridian radius 6.3707e6 m there)
    n, e, d = global_to_ned(HOME.lat_deg + 1e-4, HOME.lon_deg, HOME.alt_m + 10.0, HOME)
    assert (
        n == pytest.approx(11.1186, abs=2e-3)
        and e == pytest.approx(0.0, abs=1e-9)
        and d == pytest.approx(-10.0)
    )
    # 1e-4 deg of longitude: 7.549 m east here (prime-vertical radius 6.38974e6 m x cos 47.4 deg)
    n, e, _ = global_to_ned(HOME.lat_deg, HOME.lon_deg + 1e-4, HOME.alt_m, HOME)
    assert e == pytest.approx(7.5492, abs=1e-3)
    lat, lon, alt = ned_to_global((123.4, -56.7, -30.0), HOME)
    assert global_to_ned(lat, lon, alt, HOME) == pytest.approx((123.4, -56.7, -30.0), abs=1e-6)


def test_global_target_relative_and_amsl_altitudes():
    lat_e7, lon_e7 = round((HOME.lat_deg + 1e-4) * 1e7), round(HOME.lon_deg * 1e7)
    rel = global_target(
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        POS_ONLY,
        lat_e7,
        lon_e7,
        15.0,
        NAN3,
        NAN3,
        0.0,
        0.0,
        HOME,
        (0.0, 0.0, 0.0),
    )
    amsl = global_target(
        mavlink.MAV_FRAME_GLOBAL_INT,
        POS_ONLY,
        lat_e7,
        lon_e7,
        HOME.alt_m + 15.0,
        NAN3,
        NAN3,
        0.0,
        0.0,
        HOME,
        (0.0, 0.0, 0.0),
    )
    assert rel.pos_ned_m == pytest.approx(amsl.pos_ned_m, abs=1e-6)
    assert rel.pos_ned_m[0] == pytest.approx(11.12, abs=0.01) and rel.pos_ned_m[2] == pytest.approx(
        -15.0
    )
    with pytest.raises(TargetError, match="latitude"):
        global_target(
            mavlink.MAV_FRAME_GLOBAL_INT,
            POS_ONLY,
            910_000_000,
            0,
            10.0,
            NAN3,
            NAN3,
            0,
            0,
            HOME,
            (0, 0, 0),
        )


def test_attitude_target_quaternion_rates_and_refusals():
    q = attitude_target(0b00000111, (1.0, 0.0, 0.0, 0.05), (math.nan,) * 3, 0.6)
    assert q.q_body_to_ned is not None and math.hypot(*q.q_body_to_ned) == pytest.approx(1.0)
    assert q.rates_frd_rad_s is None and q.thrust == 0.6
    r = attitude_target(128 | 0b100, (math.nan,) * 4, (0.1, -0.2, math.nan), 0.5)
    assert r.q_body_to_ned is None and r.rates_frd_rad_s == (0.1, -0.2, 0.0)
    with pytest.raises(TargetError, match="thrust"):
        attitude_target(64, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, 0.5)
    with pytest.raises(TargetError, match="thrust"):
        attitude_target(0, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, 1.5)
    with pytest.raises(TargetError, match="quaternion"):
        attitude_target(0b111, (0.0, 0.0, 0.0, 0.0), (0.0,) * 3, 0.5)
