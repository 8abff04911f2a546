"""A flood while flying at --speed 1: 20,000 messages in about 2 s from three peers.

The vehicle hovers in GUIDED at 5 m; three peers send heartbeats, TIMESYNC requests, parameter
reads and REQUEST_MESSAGE commands as fast as a 2 s schedule allows. Afterwards it is still
armed at its altitude, it answered the peers (TIMESYNC) and still answers a command, ATTITUDE
came at 25 Hz counted in sim time through the flood, and its resident memory stayed flat.
How well real-time pacing held is printed (`flood_realtime_error_pct`), not asserted.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from sitl.app.commands.fuzz import drain, udp_client

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink
MESSAGES = 20_000
PEERS = 3
FLOOD_S = 2.0


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _set_mode(sim, mode: int):
    return sim.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)


def test_flood_of_20000_messages_from_three_peers_while_flying(start_sim):
    sim = start_sim(speed="1")
    assert _set_mode(sim, 4).result == M.MAV_RESULT_ACCEPTED
    assert sim.arm().result == M.MAV_RESULT_ACCEPTED
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5).result == M.MAV_RESULT_ACCEPTED
    sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 4_500, timeout=60)
    rss0 = _rss_kb(sim.proc.pid)
    drain(sim.mav.port)  # what is counted starts with the flood

    peers = [udp_client() for _ in range(PEERS)]
    encs = [
        M.MAVLink(None, srcSystem=240 + i, srcComponent=190, use_native=False) for i in range(PEERS)
    ]
    frames = []
    for i, enc in enumerate(encs):
        kinds = [
            enc.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
            enc.param_request_read_encode(1, 1, b"", i * 7 % 50),
            enc.command_long_encode(
                1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_SYS_STATUS, 0, 0, 0, 0, 0, 0
            ),
        ]
        frames.append([bytes(m.pack(enc)) for m in kinds])
    sent = timesyncs = 0
    att: list[int] = []
    wall0 = time.monotonic()
    first_ms = None
    try:
        while sent < MESSAGES:
            # the schedule: message n goes out at n / MESSAGES * FLOOD_S
            due = min(MESSAGES, int((time.monotonic() - wall0) / FLOOD_S * MESSAGES) + 50)
            while sent < due:
                p = sent % PEERS
                if sent % 4 == 3:
                    timesyncs += 1
                    raw = bytes(encs[p].timesync_encode(0, sent).pack(encs[p]))
                else:
                    raw = frames[p][sent // PEERS % 3]
                peers[p].sendto(raw, sim.addr)
                sent += 1
            m = sim.mav.recv_match(type="ATTITUDE", blocking=False)
            while m is not None:
                first_ms = m.time_boot_ms if first_ms is None else first_ms
                att.append(m.time_boot_ms)
                m = sim.mav.recv_match(type="ATTITUDE", blocking=False)
        wall = time.monotonic() - wall0
        flood_sim_s = (att[-1] - att[0]) / 1000.0 if att else 0.0
        # ATTITUDE through the flood and the backlog it left, counted in sim time (2 s of it)
        assert att
        deadline = time.monotonic() + 60.0
        while att[-1] - att[0] < 2000 and time.monotonic() < deadline:
            m = sim.mav.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
            if m is not None:
                att.append(m.time_boot_ms)
        assert att[-1] - att[0] >= 2000
        # drain what the flood produced for the watcher, then a command must still be answered
        ack = sim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, timeout=30)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        answers = [0] * PEERS
        parser = M.MAVLink(None, srcSystem=0, srcComponent=0, use_native=False)
        parser.robust_parsing = True
        for i, s in enumerate(peers):
            s.settimeout(0.5)
            while True:
                try:
                    data = s.recv(65535)
                except TimeoutError:
                    break
                answers[i] += sum(
                    1 for m in parser.parse_buffer(data) or [] if m.get_type() == "TIMESYNC"
                )
    finally:
        for s in peers:
            s.close()

    span_s = (att[-1] - att[0]) / 1000.0
    assert (len(att) - 1) / span_s == pytest.approx(25.0, rel=0.1)
    error_pct = abs(flood_sim_s - wall) / wall * 100.0
    print(
        f"flood_realtime_error_pct {error_pct:.1f} ({sent} messages in {wall:.2f} s wall, {flood_sim_s:.2f} s sim)"
    )
    # every peer is answered; how many of a flood's datagrams the kernel drops depends on the machine
    print(f"TIMESYNC answered {sum(answers)} of {timesyncs}, per peer {answers}")
    assert all(n > 0 for n in answers)
    # still flying where it was told to
    drain(sim.mav.port)
    hb = sim.recv("HEARTBEAT")
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 4
    pos = sim.recv("GLOBAL_POSITION_INT")
    assert 4_000 <= pos.relative_alt <= 6_000
    growth_kb = _rss_kb(sim.proc.pid) - rss0
    assert growth_kb < 8 * 1024, f"resident memory grew {growth_kb} kB"
