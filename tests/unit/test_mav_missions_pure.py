"""The mission upload state machine, item checks and the conversion to local NED (item 0 = home)."""

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.guided import Home
from mavlink_bridge.handlers import Peer
from mavlink_bridge.missions import (
    Ack,
    Finish,
    MissionError,
    RequestItem,
    Upload,
    WireItem,
    check_item,
    home_item,
    to_mission_items,
)
from sitl.inputs import MissionCommand

HOME = Home(47.397742, 8.545594, 488.0)
PEER = Peer("127.0.0.1", 14550, 255, 190)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LAT, LON = round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7)


def wp(seq, dlat_e7=0, dlon_e7=0, alt=10.0, cmd=MissionCommand.NAV_WAYPOINT, frame=REL, **kw):
    return WireItem(
        seq,
        frame,
        int(cmd),
        x=LAT + dlat_e7 if dlat_e7 or dlon_e7 else kw.pop("x", 0),
        y=LON + dlon_e7 if dlat_e7 or dlon_e7 else kw.pop("y", 0),
        z=alt,
        **kw,
    )


def test_upload_requests_each_item_in_turn_and_ends_with_accepted():
    up = Upload(PEER, count=3, now_s=0.0)
    assert up.start() == [RequestItem(0)]
    assert up.item(home_item(HOME), 0.1) == [RequestItem(1)]
    assert up.item(wp(1, 1000, 0), 0.2) == [RequestItem(2)]
    out = up.item(wp(2, 1000, 1000), 0.3)
    assert out == [Finish(Ack.ACCEPTED, items=(wp(1, 1000, 0), wp(2, 1000, 1000)))]
    assert up.done and up.item(wp(2, 1000, 1000), 0.4) == []


def test_out_of_order_item_asks_again_for_the_one_wanted():
    up = Upload(PEER, count=3, now_s=0.0)
    up.start()
    up.item(home_item(HOME), 0.1)
    assert up.item(wp(2, 5, 5), 0.2) == [RequestItem(1)]
    assert up.item(home_item(HOME), 0.3) == [RequestItem(1)]  # a duplicate of item 0


def test_unanswered_request_is_repeated_then_the_upload_is_cancelled():
    up = Upload(PEER, count=2, now_s=0.0, retry_s=1.0, max_retries=2)
    up.start()
    assert up.poll(0.9) == []
    assert up.poll(1.0) == [RequestItem(0)]
    assert up.poll(2.0) == [RequestItem(0)]
    out = up.poll(3.0)
    assert len(out) == 1 and out[0].ack is Ack.OPERATION_CANCELLED and "timed out" in out[0].reason
    assert up.done and up.poll(10.0) == []


def test_a_bad_item_ends_the_upload_with_the_error_naming_it():
    up = Upload(PEER, count=3, now_s=0.0)
    up.start()
    up.item(WireItem(0, 0, 999), 0.1)  # item 0 (home) is not checked: ArduPilot ignores it
    out = up.item(WireItem(1, REL, 31000, x=LAT, y=LON, z=10.0), 0.2)  # an unknown command
    assert out == [Finish(Ack.UNSUPPORTED, "Mission: item 1 command 31000 unsupported")]


@pytest.mark.parametrize(
    ("item", "ack"),
    [
        (WireItem(1, mavlink.MAV_FRAME_LOCAL_NED, 16, x=0, y=0, z=10.0), Ack.UNSUPPORTED_FRAME),
        (WireItem(1, REL, 16, x=910_000_000, y=LON, z=10.0), Ack.INVALID_PARAM5_X),
        (WireItem(1, REL, 16, x=LAT, y=1_900_000_000, z=10.0), Ack.INVALID_PARAM6_Y),
        (WireItem(1, REL, 16, x=LAT, y=LON, z=math.nan), Ack.INVALID_PARAM7),
        (WireItem(1, REL, 16, param1=math.inf, x=LAT, y=LON, z=10.0), Ack.INVALID_PARAM1),
        (WireItem(1, mavlink.MAV_FRAME_MISSION, 178, param2=-5.0), Ack.INVALID_PARAM2),
        (WireItem(1, mavlink.MAV_FRAME_MISSION, 178, param1=2.0, param2=1.0), Ack.INVALID_PARAM1),
    ],
)
def test_item_checks(item, ack):
    with pytest.raises(MissionError) as e:
        check_item(item)
    assert e.value.ack is ack


def test_items_become_local_ned_with_zero_latlon_meaning_here():
    items = (
        WireItem(1, REL, MissionCommand.NAV_TAKEOFF, z=10.0),
        wp(2, 1000, 0, alt=12.0),  # 1e-4 deg north
        wp(3, 1000, 1000, alt=0.0),  # altitude 0: keep the previous one
        WireItem(
            4, mavlink.MAV_FRAME_MISSION, MissionCommand.DO_CHANGE_SPEED, param1=1.0, param2=4.0
        ),
        WireItem(5, REL, MissionCommand.NAV_LAND, z=0.0),  # lat/lon 0: land where the vehicle is
    )
    for it in items:
        check_item(it)
    out = to_mission_items(items, HOME)
    assert [m.command for m in out] == [
        MissionCommand.NAV_TAKEOFF,
        MissionCommand.NAV_WAYPOINT,
        MissionCommand.NAV_WAYPOINT,
        MissionCommand.DO_CHANGE_SPEED,
        MissionCommand.NAV_LAND,
    ]
    assert [m.seq for m in out] == [1, 2, 3, 4, 5]
    assert out[0].pos_ned_m == (0.0, 0.0, -10.0)
    assert out[1].pos_ned_m == pytest.approx((11.12, 0.0, -12.0), abs=0.01)
    assert out[2].pos_ned_m == pytest.approx((11.12, 7.55, -12.0), abs=0.01)
    assert out[3].param2 == 4.0
    assert (
        out[4].pos_ned_m[:2] == pytest.approx(out[2].pos_ned_m[:2]) and out[4].pos_ned_m[2] == 0.0
    )


def test_amsl_frame_altitude_is_above_sea_level():
    it = WireItem(1, mavlink.MAV_FRAME_GLOBAL_INT, 16, x=LAT + 1000, y=LON, z=HOME.alt_m + 20.0)
    (m,) = to_mission_items((it,), HOME)
    assert m.pos_ned_m[2] == pytest.approx(-20.0)


def test_wire_items_survive_both_encodings():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    it = WireItem(3, REL, 16, 0, 1, 2.0, 3.0, 0.0, math.nan, LAT + 12345, LON - 6789, 25.5)
    for is_int in (True, False):
        msg = it.encode(mav, PEER, is_int)
        back = mavlink.MAVLink(None).decode(bytearray(msg.pack(mav)))
        got = WireItem.from_msg(back, is_int)
        assert (got.seq, got.frame, got.command, got.param1, got.param2, got.z) == (
            3,
            REL,
            16,
            2.0,
            3.0,
            25.5,
        )
        assert math.isnan(got.param4)
        # MISSION_ITEM carries degrees as float32: about 1 cm at this latitude
        assert abs(got.x - it.x) <= (0 if is_int else 20) and abs(got.y - it.y) <= (
            0 if is_int else 20
        )
    home = home_item(HOME)
    assert (home.seq, home.frame, home.x, home.y, home.z) == (
        0,
        mavlink.MAV_FRAME_GLOBAL,
        LAT,
        LON,
        488.0,
    )


def test_partial_write_asks_for_its_range_and_splices_it_in():
    from mavlink_bridge.missions import splice

    mission = (wp(1, 10, 0), wp(2, 20, 0), wp(3, 30, 0))
    up = Upload(PEER, count=2, now_s=0.0, first=3)  # replace item 3, append item 4
    assert up.start() == [RequestItem(3)]
    assert up.item(wp(3, 33, 0), 0.1) == [RequestItem(4)]
    (fin,) = up.item(wp(4, 40, 0), 0.2)
    assert fin == Finish(Ack.ACCEPTED, items=(wp(3, 33, 0), wp(4, 40, 0)))
    assert splice(mission, fin.items) == (wp(1, 10, 0), wp(2, 20, 0), wp(3, 33, 0), wp(4, 40, 0))


def test_nav_land_at_home_coordinates_is_home_not_here():
    """A NAV_LAND at home's exact coordinates lands at home. Latitude = longitude = 0 means here:
    the previous waypoint's position, or where the vehicle is when nothing came before."""
    items = (
        WireItem(1, REL, MissionCommand.NAV_TAKEOFF, z=10.0),
        wp(2, 1800, 0, alt=10.0),  # about 20 m north
        WireItem(3, REL, MissionCommand.NAV_LAND, x=LAT, y=LON, z=0.0),
        WireItem(4, REL, MissionCommand.NAV_LAND, z=0.0),
    )
    out = to_mission_items(items, HOME)
    assert not out[2].here and out[2].pos_ned_m[:2] == pytest.approx((0.0, 0.0), abs=0.01)
    assert not out[3].here and out[3].pos_ned_m[:2] == pytest.approx(
        out[2].pos_ned_m[:2]
    )  # item 3 (home)
    (first,) = to_mission_items((WireItem(1, REL, MissionCommand.NAV_LAND, z=0.0),), HOME)
    assert first.here
