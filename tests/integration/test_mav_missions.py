"""Missions over real loopback UDP with pymavlink: upload, download (item 0 = home), fly in AUTO.

Uses the `sim` / `start_sim` fixtures of conftest.py (the simulator as a subprocess).
"""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration

M = mavutil.mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def home_of(sim):
    h = sim.recv("HOME_POSITION")
    return h.latitude, h.longitude, h.altitude / 1000.0


def plan(lat, lon, alt_amsl):
    """(seq, frame, command, current, autocontinue, p1, p2, p3, p4, x, y, z): item 0 = home."""
    north = round(15.0 / 111_190.0 * 1e7)  # about 15 m north
    return [
        (0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat, lon, alt_amsl),
        (1, REL, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, 0, 0, 0, 8.0),
        (2, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 4.0, -1, 0, 0, 0, 0.0),
        (3, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 1.0, 0, 0, lat + north, lon, 8.0),
        (4, REL, M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, 0, 0, 0, 0.0),
    ]


def upload(sim, items, mission_type=0, legacy=False):
    """Answer the vehicle's requests until its MISSION_ACK; returns (ack, seqs requested)."""
    sim.send(sim.mav.mav.mission_count_encode(1, 1, len(items), mission_type))
    asked = []
    while True:
        r = sim.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=10)
        if r.get_type() == "MISSION_ACK":
            return r, asked
        asked.append(r.seq)
        it = items[r.seq]
        if legacy:
            x, y = (it[9] / 1e7, it[10] / 1e7) if it[1] != M.MAV_FRAME_MISSION else (it[9], it[10])
            sim.send(sim.mav.mav.mission_item_encode(1, 1, *it[:9], x, y, it[11], mission_type))
        else:
            sim.send(sim.mav.mav.mission_item_int_encode(1, 1, *it, mission_type))


def download(sim, legacy=False):
    sim.send(sim.mav.mav.mission_request_list_encode(1, 1, 0))
    count = sim.recv("MISSION_COUNT").count
    out = []
    for seq in range(count):
        if legacy:
            sim.send(sim.mav.mav.mission_request_encode(1, 1, seq, 0))
            m = sim.recv("MISSION_ITEM", lambda m, s=seq: m.seq == s)
        else:
            sim.send(sim.mav.mav.mission_request_int_encode(1, 1, seq, 0))
            m = sim.recv("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s)
        out.append(m)
    sim.send(sim.mav.mav.mission_ack_encode(1, 1, 0, 0))
    return out


def fields(m):
    return (
        m.seq,
        m.frame,
        m.command,
        m.autocontinue,
        m.param1,
        m.param2,
        m.param3,
        m.param4,
        m.x,
        m.y,
        m.z,
    )


def test_upload_download_identical_then_flown_in_auto_with_each_item_reached(sim):
    lat, lon, alt = home_of(sim)
    items = plan(lat, lon, alt)
    ack, asked = upload(sim, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    assert asked == [0, 1, 2, 3, 4]
    # the new mission is announced: item 1 current, not started; total excludes home (seq == total
    # on the last item)
    cur = sim.recv("MISSION_CURRENT", lambda m: m.mission_state == M.MISSION_STATE_NOT_STARTED)
    assert (cur.seq, cur.total) == (1, 4)
    # the 1 Hz stream and the on-change sends agree: total is always 4, with a mission state
    for _ in range(3):
        m = sim.recv("MISSION_CURRENT", timeout=10)
        assert (m.total, m.mission_state) == (4, M.MISSION_STATE_NOT_STARTED)

    got = download(sim)
    assert len(got) == len(items)
    h = got[0]  # item 0 is the current home, as ArduPilot sends it
    assert (h.frame, h.command, h.x, h.y) == (M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, lat, lon)
    assert h.z == pytest.approx(alt, abs=0.01)
    for sent, back in zip(items[1:], got[1:], strict=True):
        s = sent[:3] + sent[4:]
        assert fields(back) == pytest.approx(s), f"item {sent[0]} came back changed"
    # the legacy float download says the same, in degrees as float32 (half an ulp: 1.9e-6 deg here)
    legacy = download(sim, legacy=True)
    assert legacy[3].x == pytest.approx(items[3][9] / 1e7, abs=1.91e-6)

    assert sim.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert sim.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    reached = []
    while len(reached) < 4:
        reached.append(sim.recv("MISSION_ITEM_REACHED", timeout=60).seq)
    assert reached == [1, 2, 3, 4]
    # announced at once, with the last MISSION_ITEM_REACHED
    sim.recv(
        "MISSION_CURRENT", lambda m: m.mission_state == M.MISSION_STATE_COMPLETE and m.total == 4
    )
    # the waypoint was flown: the vehicle landed about 15 m north of home
    gp = sim.recv("GLOBAL_POSITION_INT")
    assert (gp.lat - lat) * 111_190.0 / 1e7 == pytest.approx(15.0, abs=1.5)
    hb = sim.recv("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=30)
    assert hb.custom_mode in (3, 9)


def test_legacy_items_current_item_fence_rally_refusals_and_retries(sim):
    lat, lon, alt = home_of(sim)
    items = plan(lat, lon, alt)
    ack, _ = upload(sim, items, legacy=True)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    back = download(sim)
    assert [m.command for m in back[1:]] == [it[2] for it in items[1:]]
    assert abs(back[3].x - items[3][9]) <= 19  # float32 degrees: half an ulp, 0.2 m at 35 deg

    # the current item: MISSION_SET_CURRENT and its command form, each answered by MISSION_CURRENT
    sim.send(sim.mav.mav.mission_set_current_encode(1, 1, 2))
    got = sim.recv("MISSION_CURRENT", lambda m: m.seq == 2 and m.mission_state != 0)
    assert (got.total, got.mission_state) == (4, M.MISSION_STATE_NOT_STARTED)
    assert sim.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 3, 0).result == M.MAV_RESULT_ACCEPTED
    sim.recv(
        "MISSION_CURRENT", lambda m: m.seq == 3 and m.mission_state == M.MISSION_STATE_NOT_STARTED
    )
    assert sim.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9, 0).result == M.MAV_RESULT_DENIED
    assert sim.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, math.nan, 0).result == M.MAV_RESULT_DENIED

    for mtype in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        sim.send(sim.mav.mav.mission_count_encode(1, 1, 3, mtype))
        a = sim.recv("MISSION_ACK", lambda m, t=mtype: m.mission_type == t)
        assert a.type == M.MAV_MISSION_UNSUPPORTED
        sim.send(sim.mav.mav.mission_request_list_encode(1, 1, mtype))
        c = sim.recv("MISSION_COUNT", lambda m, t=mtype: m.mission_type == t)
        assert c.count == 0

    bad = list(items)
    bad[3] = (3, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 0, 0, -10.0)
    ack, asked = upload(sim, bad)
    assert ack.type == M.MAV_MISSION_UNSUPPORTED_FRAME and asked == [0, 1, 2, 3]
    nan = list(items)
    nan[3] = items[3][:11] + (math.nan,)
    ack, _ = upload(sim, nan)
    assert ack.type == M.MAV_MISSION_INVALID_PARAM7
    text = sim.recv("STATUSTEXT", lambda m: "item 3" in m.text)
    assert "altitude" in text.text
    assert len(download(sim)) == len(items)  # a refused upload leaves the mission as it was

    # a partial write (MAVProxy's `wp update`): item 2 alone is asked for and replaced
    sim.send(sim.mav.mav.mission_write_partial_list_encode(1, 1, 2, 2, 0))
    assert sim.recv("MISSION_REQUEST_INT").seq == 2
    faster = items[2][:6] + (6.0,) + items[2][7:]
    sim.send(sim.mav.mav.mission_item_int_encode(1, 1, *faster, 0))
    assert sim.recv("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    after = download(sim)
    assert len(after) == len(items) and after[2].param2 == 6.0
    assert fields(after[3]) == fields(back[3])  # the others untouched

    sim.send(sim.mav.mav.mission_clear_all_encode(1, 1, 0))
    assert sim.recv("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert len(download(sim)) == 1  # home only

    # home moved (DO_SET_HOME, COMMAND_INT): item 0 follows it, exactly as HOME_POSITION says
    new_lat = lat + round(8.0 / 111_190.0 * 1e7)
    ack = sim.command_int(
        M.MAV_CMD_DO_SET_HOME, M.MAV_FRAME_GLOBAL_INT, (0, 0, 0, 0), new_lat, lon, alt + 2.0
    )
    assert ack.result == M.MAV_RESULT_ACCEPTED
    h = sim.recv("HOME_POSITION", lambda m: abs(m.latitude - new_lat) <= 1)
    (item0,) = download(sim)
    assert (item0.x, item0.y) == (h.latitude, h.longitude)
    assert item0.z == pytest.approx(h.altitude / 1000.0, abs=1e-3)
    ack = sim.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == M.MAV_RESULT_FAILED

    # an unanswered request is repeated and the upload completes
    items = plan(lat, lon, alt)[:3]
    sim.send(sim.mav.mav.mission_count_encode(1, 1, len(items), 0))
    first = sim.recv("MISSION_REQUEST_INT", lambda m: m.seq == 0)
    assert first.mission_type == 0
    # not answered: the vehicle asks again (after 1 s of wall time), then the upload goes on
    sim.recv("MISSION_REQUEST_INT", lambda m: m.seq == 0, timeout=10)
    sim.send(sim.mav.mav.mission_item_int_encode(1, 1, *items[0], 0))
    r = sim.recv("MISSION_REQUEST_INT", lambda m: m.seq == 1)
    sim.send(sim.mav.mav.mission_item_int_encode(1, 1, *items[r.seq], 0))
    # a late duplicate of item 1 is harmless: the vehicle asks for item 2 again
    sim.send(sim.mav.mav.mission_item_int_encode(1, 1, *items[1], 0))
    r = sim.recv("MISSION_REQUEST_INT", lambda m: m.seq == 2)
    sim.send(sim.mav.mav.mission_item_int_encode(1, 1, *items[2], 0))
    assert sim.recv("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert len(download(sim)) == 3
