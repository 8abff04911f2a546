"""A mission flown over MAVLink (a pymavlink client on loopback UDP, the runner in process) and
its log read front to back with mcap's non-seeking `StreamReader`: every channel, and the file as
a whole, never goes back in log time, and every record the summary counts is there."""

from __future__ import annotations

import socket

import pytest
from mcap.records import Channel, Message, Statistics
from mcap.stream_reader import StreamReader
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.app.runner import Runner
from sitl.log.reader import read_log
from sitl.log.recorder import McapRecorder

pytestmark = pytest.mark.integration

M = mavlink
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


class Client:
    """A pymavlink client on 127.0.0.1; the runner in process, stepped between its reads."""

    def __init__(self, params, log_path) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        # a flush (a merge up to the watermark) every on_tick: records wait across many of them
        self.rec = McapRecorder(log_path, flush_interval_s=0.0)
        self.runner = Runner(
            params,
            listen=("127.0.0.1", 0),
            outs=[self.sock.getsockname()],
            speed=None,
            hooks=[self.rec],
            seed=13,
        )
        self.seen: list = []

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.runner.bridge.listen_addr)

    def until(self, pred, sim_s: float):
        """Step 20 ms at a time until a message satisfies `pred` (within `sim_s` of sim time)."""
        end = self.runner.vehicle.time_us + sim_s * 1e6
        while self.runner.vehicle.time_us < end:
            self.runner.run(0.02)
            while True:
                try:
                    data = self.sock.recv(65535)
                except BlockingIOError:
                    break
                for m in self.mav.parse_buffer(data) or []:
                    self.seen.append(m)
                    if pred(m):
                        return m
        raise AssertionError(f"nothing matched within {sim_s} s of sim time")

    def command(self, command: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(1, 1, command, 0, *p))
        ack = self.until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, 2.0)
        assert ack.result == 0, ack

    def upload(self, items) -> None:
        self.send(self.mav.mission_count_encode(1, 1, len(items), 0))
        while True:
            r = self.until(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"), 2.0)
            if r.get_type() == "MISSION_ACK":
                assert r.type == 0, r
                return
            self.send(self.mav.mission_item_int_encode(1, 1, *items[r.seq], 0))

    def close(self) -> None:
        self.runner.close()
        self.sock.close()


def stream(path):
    """(topic, log time ns) of every message in file order, and the summary's message count,
    read with the non-seeking reader."""
    topics, out, count = {}, [], None
    with open(path, "rb") as fh:
        for r in StreamReader(fh).records:
            if isinstance(r, Channel):
                topics[r.id] = r.topic
            elif isinstance(r, Message):
                out.append((topics[r.channel_id], r.log_time))
            elif isinstance(r, Statistics):
                count = r.message_count
    return out, count


@pytest.fixture(scope="module")
def mission_log(tmp_path_factory, params):
    path = tmp_path_factory.mktemp("order") / "mission.mcap"
    c = Client(params, path)
    try:
        hb = c.until(lambda m: m.get_type() == "HEARTBEAT", 2.0)
        assert hb.type in (M.MAV_TYPE_DODECAROTOR, M.MAV_TYPE_HEXAROTOR)
        home = c.until(lambda m: m.get_type() == "HOME_POSITION", 5.0)
        lat, lon = home.latitude, home.longitude
        north = round(8.0 / 111_190.0 * 1e7)  # about 8 m north
        c.upload(
            [
                (0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat, lon, 0.0),
                (1, REL, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, 0, 0, 0, 5.0),
                (2, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 1.0, 0, 0, lat + north, lon, 5.0),
                (3, REL, M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, 0, 0, 0, 0.0),
            ]
        )
        c.send(c.mav.statustext_encode(M.MAV_SEVERITY_INFO, b"ground: mission uploaded"))
        c.command(M.MAV_CMD_DO_SET_MODE, 1, 4)  # GUIDED
        c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        c.command(M.MAV_CMD_MISSION_START, 0, 0)  # AUTO
        c.until(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 2, 40.0)
        c.until(
            lambda m: (
                m.get_type() == "HEARTBEAT" and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            ),
            40.0,
        )  # landed and disarmed
    finally:
        c.close()
    assert c.rec.error is None and c.rec.dropped == 0 and c.rec.late_records == 0
    return path


def test_a_flown_missions_log_never_goes_back_in_time_per_channel_nor_in_file_order(
    mission_log,
):
    records, count = stream(mission_log)
    assert count == len(records) > 5000  # the summary counts what the stream holds
    last: dict[str, int] = {}
    behind = []
    for topic, t in records:
        if t < last.get(topic, t):
            behind.append((topic, last[topic], t))
        last[topic] = t
    assert behind == [], behind[:5]  # per channel
    times = [t for _, t in records]
    back = [
        (i, records[i - 1], records[i]) for i in range(1, len(times)) if times[i] < times[i - 1]
    ]
    assert back == [], back[:5]  # the whole file
    topics = {topic for topic, _ in records}
    for want in (
        "/vehicle/state",
        "/vehicle/pose",
        "/tf",
        "/autopilot",
        "/estimator",
        "/sensors",
        "/digest",
        "/inputs",
        "/mode",
        "/events",
        "/log",
        "/parameters",
        "/mavlink/in/COMMAND_LONG",
        "/mavlink/in/MISSION_ITEM_INT",
        "/mavlink/in/STATUSTEXT",
        "/mavlink/out/ATTITUDE",
        "/mavlink/out/COMMAND_ACK",
        "/mavlink/out/MISSION_ITEM_REACHED",
        "/mavlink/out/STATUSTEXT",
    ):
        assert want in topics, want


def test_the_log_channel_holds_events_and_statustext_both_ways_in_order(mission_log):
    log = read_log(mission_log)
    entries = [(m.log_time_ns, r["name"], r["message"]) for m, r in log.decoded("/log")]
    assert [t for t, _, _ in entries] == sorted(t for t, _, _ in entries)
    names = {n for _, n, _ in entries}
    assert {"event armed", "event touchdown", "STATUSTEXT out", "STATUSTEXT in"} <= names
    assert ("STATUSTEXT in" in names) and any(
        text == "ground: mission uploaded" for _, n, text in entries if n == "STATUSTEXT in"
    )
    # an event's record sits at the event's own time, before the STATUSTEXT that tells it
    armed = next(t for t, n, _ in entries if n == "event armed")
    told = next(t for t, n, text in entries if n == "STATUSTEXT out" and "Arm" in text)
    assert armed <= told
