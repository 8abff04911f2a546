"""Nothing a client sends to the mission, guided and pilot protocols stops or breaks the vehicle.

An in-process bridge (the real `mavlink_bridge.bridge.Bridge`, its socket on loopback) receives
datagrams with random field values (NaN, inf, huge, out of range) for every message and command
that missions.py, guided.py and pilot.py handle. After each one: no handler raised, the vehicle
still steps, and its state stays finite.
"""

from __future__ import annotations

import math
import socket

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.bridge import Bridge
from sitl import load_params
from sitl.inputs import Arm, FlightMode, SetMode, Takeoff
from sitl.vehicle.facade import Vehicle

pytestmark = pytest.mark.integration

M = mavlink
floats = st.one_of(
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, -1.0, 10.0, 1e9, -1e9]),
)
u8, u16 = st.integers(0, 255), st.integers(0, 65535)
i16, i32 = st.integers(-32768, 32767), st.integers(-(2**31), 2**31 - 1)
frames = st.one_of(u8, st.sampled_from([0, 1, 2, 3, 5, 6, 7, 8, 9, 11]))
commands = st.one_of(u16, st.sampled_from([16, 17, 19, 20, 21, 22, 178, 31000]))
target = st.sampled_from([0, 1])


def messages(mav):
    e = mav
    return st.one_of(
        st.builds(e.mission_count_encode, target, target, u16, st.sampled_from([0, 1, 2, 255, 7])),
        st.builds(
            e.mission_item_int_encode,
            target,
            target,
            u16,
            frames,
            commands,
            st.integers(0, 4),
            u8,
            floats,
            floats,
            floats,
            floats,
            i32,
            i32,
            floats,
            st.sampled_from([0, 1, 2]),
        ),
        st.builds(
            e.mission_item_encode,
            target,
            target,
            u16,
            frames,
            commands,
            st.integers(0, 4),
            u8,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            st.sampled_from([0, 1]),
        ),
        st.builds(e.mission_request_int_encode, target, target, u16, st.sampled_from([0, 1, 2, 9])),
        st.builds(e.mission_request_encode, target, target, u16, st.sampled_from([0, 1])),
        st.builds(
            e.mission_request_list_encode, target, target, st.sampled_from([0, 1, 2, 255, 9])
        ),
        st.builds(e.mission_ack_encode, target, target, u8, u8),
        st.builds(e.mission_clear_all_encode, target, target, st.sampled_from([0, 1, 2, 255, 9])),
        st.builds(e.mission_set_current_encode, target, target, u16),
        st.builds(
            e.set_position_target_local_ned_encode,
            st.just(0),
            target,
            target,
            frames,
            u16,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
        ),
        st.builds(
            e.set_position_target_global_int_encode,
            st.just(0),
            target,
            target,
            frames,
            u16,
            i32,
            i32,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
        ),
        st.builds(
            e.set_attitude_target_encode,
            st.just(0),
            target,
            target,
            u8,
            st.lists(floats, min_size=4, max_size=4),
            floats,
            floats,
            floats,
            floats,
        ),
        st.builds(e.manual_control_encode, target, i16, i16, i16, i16, u16),
        st.builds(e.rc_channels_override_encode, target, target, *([u16] * 18)),
        st.builds(
            e.command_int_encode,
            target,
            target,
            frames,
            st.just(M.MAV_CMD_DO_REPOSITION),
            st.just(0),
            st.just(0),
            floats,
            floats,
            floats,
            floats,
            i32,
            i32,
            floats,
        ),
        st.builds(
            e.command_long_encode,
            target,
            target,
            st.sampled_from(
                [M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_REPOSITION]
            ),
            st.integers(0, 3),
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
            floats,
        ),
    )


@pytest.fixture(scope="module")
def rig():
    vehicle = Vehicle(load_params())
    vehicle.run(0.5)  # the estimator ready (0.21 s after boot): armable
    # flying in GUIDED, so that targets are taken and reach the autopilot, not only the checks
    for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0)):
        assert vehicle.handle(cmd).ok
    for _ in range(3000):
        vehicle.step()
    bridge = Bridge(vehicle, listen=("127.0.0.1", 0), outs=())
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        yield vehicle, bridge, client, mav
    finally:
        client.close()
        bridge.close()


def test_random_fields_never_break_the_protocols(rig):
    vehicle, bridge, client, mav = rig

    @settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
    @given(messages(mav))
    def one(msg):
        before = bridge.messages_in
        client.sendto(msg.pack(mav), bridge.listen_addr)
        for _ in range(1000):  # bounded: loopback delivers within a poll or two
            bridge.poll()
            vehicle.step()
            if bridge.messages_in > before:
                break
        assert bridge.messages_in == before + 1
        assert bridge.handler_errors == 0
        t = vehicle.telemetry()
        assert all(math.isfinite(v) for v in t.plant.pos_ned_m)

    one()
