"""GUIDED targets over loopback UDP (pymavlink): SET_POSITION_TARGET_*, DO_REPOSITION, guided WP."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration

M = mavutil.mavlink
POS_ONLY = 3576
VEL_ONLY = 3527
DEG_E7_PER_M_NORTH = 1e7 / 111_190.0


def takeoff(sim, alt=10.0):
    assert sim.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    for _ in range(100):  # PreArm until the estimator is ready (0.21 s of sim time after boot)
        if sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED:
            break
        time.sleep(0.05)
    else:
        pytest.fail("never armable")
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt).result == M.MAV_RESULT_ACCEPTED
    sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > (alt - 0.3) * 1000, timeout=60)


def local_target(sim, frame, mask, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, yaw=0.0):
    sim.send(
        sim.mav.mav.set_position_target_local_ned_encode(
            0, 1, 1, frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, 0
        )
    )


def test_guided_targets_position_velocity_attitude_reposition_and_refusals(sim):
    home = sim.recv("HOME_POSITION")
    takeoff(sim)
    # 20 m north of home, 10 m up, in LOCAL_NED: reported back, then reached
    local_target(sim, M.MAV_FRAME_LOCAL_NED, POS_ONLY, 20.0, 0.0, -10.0)
    # (the 1 Hz report of the takeoff target may come first: where the estimate was at the
    # takeoff, within a metre of home)
    rep = sim.recv("POSITION_TARGET_LOCAL_NED", lambda m: m.x > 1.0)
    assert (rep.x, rep.y, rep.z, rep.type_mask) == (20.0, 0.0, -10.0, POS_ONLY)
    sim.recv(
        "LOCAL_POSITION_NED",
        lambda m: math.hypot(m.x - 20.0, m.y) < 0.5 and abs(m.z + 10.0) < 0.5,
        timeout=60,
    )

    # refused on the wire, never acted on: an unknown frame, NaN in a used field
    local_target(sim, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, POS_ONLY, 0.0, 0.0, 0.0)
    assert "frame 11" in sim.recv("STATUSTEXT", lambda m: m.text.startswith("Guided")).text
    local_target(sim, M.MAV_FRAME_LOCAL_NED, POS_ONLY, math.nan, 0.0, -10.0)
    assert "not finite" in sim.recv("STATUSTEXT", lambda m: m.text.startswith("Guided")).text

    # BODY_OFFSET_NED: 8 m to the right of the nose; the vehicle faces north, so 8 m east
    local_target(sim, M.MAV_FRAME_BODY_OFFSET_NED, POS_ONLY, 0.0, 8.0, 0.0)
    sim.recv(
        "LOCAL_POSITION_NED", lambda m: abs(m.y - 8.0) < 0.5 and abs(m.x - 20.0) < 0.7, timeout=60
    )

    # DO_REPOSITION as MAVSDK's goto sends it: COMMAND_INT, GLOBAL_INT frame, altitude above MSL
    lat = home.latitude + round(5.0 * DEG_E7_PER_M_NORTH)
    ack = sim.command_int(
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_FRAME_GLOBAL_INT,
        (-1, 1, 0, math.nan),
        lat,
        home.longitude,
        home.altitude / 1000.0 + 12.0,
    )
    assert ack.result == M.MAV_RESULT_ACCEPTED
    g = sim.recv("POSITION_TARGET_GLOBAL_INT", lambda m: abs(m.lat_int - lat) <= 1)
    assert abs(g.lat_int - lat) <= 1 and g.alt == pytest.approx(
        home.altitude / 1000.0 + 12.0, abs=0.01
    )
    sim.recv(
        "LOCAL_POSITION_NED",
        lambda m: math.hypot(m.x - 5.0, m.y) < 0.5 and abs(m.z + 12.0) < 0.5,
        timeout=60,
    )
    bad = sim.command_int(
        M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, (-1, 1, 0, 0), 950_000_000, 0, 10.0
    )
    assert bad.result == M.MAV_RESULT_DENIED

    # SET_POSITION_TARGET_GLOBAL_INT, altitude above home: 6 m east of home at 8 m
    lon = home.longitude + round(
        6.0 * DEG_E7_PER_M_NORTH / math.cos(math.radians(home.latitude / 1e7))
    )
    sim.send(
        sim.mav.mav.set_position_target_global_int_encode(
            0,
            1,
            1,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            POS_ONLY,
            home.latitude,
            lon,
            8.0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    )
    sim.recv(
        "LOCAL_POSITION_NED",
        lambda m: math.hypot(m.x, m.y - 6.0) < 0.5 and abs(m.z + 8.0) < 0.5,
        timeout=60,
    )

    # MAVProxy's `guided LAT LON ALT`: MISSION_ITEM_INT with current = 2, answered by MISSION_ACK
    sim.send(
        sim.mav.mav.mission_item_int_encode(
            1,
            1,
            0,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            2,
            0,
            0,
            0,
            0,
            0,
            home.latitude,
            home.longitude,
            10.0,
            0,
        )
    )
    assert sim.recv("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    sim.recv(
        "LOCAL_POSITION_NED",
        lambda m: math.hypot(m.x, m.y) < 0.5 and abs(m.z + 10.0) < 0.5,
        timeout=60,
    )

    # (same flight, hovering over home at 10 m) velocity, speed and attitude targets
    assert sim.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1).result == M.MAV_RESULT_ACCEPTED
    assert sim.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, math.nan, -1).result == M.MAV_RESULT_DENIED
    assert sim.command(M.MAV_CMD_DO_CHANGE_SPEED, 2, 1.0, -1).result == M.MAV_RESULT_DENIED
    # 2 m/s east in LOCAL_NED, velocity only: the vehicle moves east...
    local_target(sim, M.MAV_FRAME_LOCAL_NED, VEL_ONLY, vy=2.0)
    sim.recv("LOCAL_POSITION_NED", lambda m: m.vy > 1.5 and m.y > 1.0, timeout=30)
    # ...and, with no new target, stops after GUID_TIMEOUT (3 s) as ArduCopter's velocity targets do
    stopped = sim.recv("LOCAL_POSITION_NED", lambda m: abs(m.vy) < 0.1 and m.y > 3.0, timeout=60)
    assert stopped.y < 12.0  # about 3 s at 2 m/s, then the braking distance

    # SET_ATTITUDE_TARGET: 10 deg of roll at hover thrust (MOT_THST_HOVER) banks 10 deg
    sim.send(sim.mav.mav.param_request_read_encode(1, 1, b"MOT_THST_HOVER", -1))
    hover = sim.recv("PARAM_VALUE", lambda m: m.param_id == "MOT_THST_HOVER").param_value
    half = math.radians(10.0) / 2
    q = [math.cos(half), math.sin(half), 0.0, 0.0]
    sim.send(sim.mav.mav.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, hover))
    sim.recv("ATTITUDE", lambda m: abs(m.roll - math.radians(10.0)) < math.radians(1.0), timeout=20)
    # with the throttle marked ignored it is refused (ArduCopter ignores it)
    sim.send(sim.mav.mav.set_attitude_target_encode(0, 1, 1, 64 | 7, [1, 0, 0, 0], 0, 0, 0, 0.5))
    assert "thrust" in sim.recv("STATUSTEXT", lambda m: m.text.startswith("Attitude")).text
