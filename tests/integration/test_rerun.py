"""`dodeca-sitl run --log` end to end: a flight flown over MAVLink by a pymavlink client, stopped
by SIGINT, reruns as identical; a killed run's log still opens and reruns up to its last chunk."""

from __future__ import annotations

import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from pymavlink.dialects.v20 import all as mavlink

from sitl.app.commands.rerun import rerun_log
from sitl.log.reader import read_log

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
_LINE = re.compile(r"listening on udp:([\d.]+):(\d+)")
GUIDED, AUTO = 4, 3


class Run:
    """`dodeca-sitl run --log PATH` as a subprocess, with one pymavlink client as its --out."""

    def __init__(self, log: Path, speed: str, *extra: str) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        cmd = [
            sys.executable,
            "-m",
            "sitl.app.cli",
            "run",
            "--log",
            str(log),
            "--listen",
            "127.0.0.1:0",
            "--speed",
            speed,
            "--out",
            f"udp:127.0.0.1:{self.sock.getsockname()[1]}",
            *extra,
        ]
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        self.proc = subprocess.Popen(
            cmd,
            cwd=log.parent,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.addr = self._wait_start()
        self.last_boot_ms = 0

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def _wait_start(self) -> tuple[str, int]:
        deadline = time.monotonic() + 60.0
        seen = []
        while time.monotonic() < deadline and self.proc.poll() is None:
            try:
                line = self.lines.get(timeout=0.5)
            except queue.Empty:
                continue
            seen.append(line)
            m = _LINE.search(line)
            if m:
                return m.group(1), int(m.group(2))
        self.kill()
        raise AssertionError("the simulator did not start:\n" + "".join(seen))

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def recv(self, mtype: str, cond=None, timeout: float = 30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() in ("ATTITUDE", "SYSTEM_TIME") and hasattr(m, "time_boot_ms"):
                    self.last_boot_ms = max(self.last_boot_ms, m.time_boot_ms)
                if m.get_type() == mtype and (cond is None or cond(m)):
                    return m
        raise AssertionError(f"no {mtype} within {timeout} s")

    def wait_sim_s(self, t: float) -> None:
        """Until the simulator's clock (ATTITUDE.time_boot_ms) reaches t seconds."""
        self.recv("ATTITUDE", lambda m: m.time_boot_ms >= t * 1000, timeout=120)

    def command(self, command: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(1, 1, command, 0, *p))
        return self.recv("COMMAND_ACK", lambda m: m.command == command)

    def arm(self, timeout_s: float = 10.0):
        """Arm, repeated until accepted: "PreArm: ..." until the estimator is ready (0.21 s of
        sim time after boot)."""
        deadline = time.monotonic() + timeout_s
        while True:
            ack = self.command(400, 1)
            if ack.result == 0 or time.monotonic() > deadline:
                return ack
            time.sleep(0.05)

    def param_set(self, name: str, value: float):
        self.send(self.mav.param_set_encode(1, 1, name.encode(), value, 9))
        return self.recv("PARAM_VALUE", lambda m: m.param_id == name)

    def upload_mission(self, home, items: list[tuple[int, float, float, float]]) -> int:
        """items: (MAV_CMD, north_m, east_m, alt_m above home); item 0 is home.
        Returns the MISSION_ACK type."""
        self.send(self.mav.mission_count_encode(1, 1, len(items) + 1, 0))
        while True:
            m = self._next_request()
            if m.get_type() == "MISSION_ACK":
                return m.type
            cmd, n, e, alt = (16, 0.0, 0.0, 0.0) if m.seq == 0 else items[m.seq - 1]
            lat = home.lat_deg + math.degrees(n / 6378137.0)
            lon = home.lon_deg + math.degrees(
                e / (6378137.0 * math.cos(math.radians(home.lat_deg)))
            )
            frame = 0 if m.seq == 0 else 3  # home: GLOBAL; items: GLOBAL_RELATIVE_ALT
            self.send(
                self.mav.mission_item_int_encode(
                    1,
                    1,
                    m.seq,
                    frame,
                    cmd,
                    0,
                    1,
                    0,
                    0,
                    0,
                    0,
                    round(lat * 1e7),
                    round(lon * 1e7),
                    alt,
                    0,
                )
            )

    def _next_request(self):
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"):
                    return m
        raise AssertionError("no MISSION_REQUEST / MISSION_ACK within 30 s")

    def manual(self, throttle_permille: int = 500, roll: int = 0) -> None:
        self.send(self.mav.manual_control_encode(1, 0, roll, throttle_permille, 0, 0))

    def stop(self, sig: int) -> int:
        try:
            self.proc.send_signal(sig)
            return self.proc.wait(timeout=60)
        finally:
            self.kill()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.sock.close()


@pytest.fixture
def runs():
    started: list[Run] = []

    def start(log: Path, speed: str = "max", *extra: str) -> Run:
        r = Run(log, speed, *extra)
        started.append(r)
        return r

    yield start
    for r in started:
        r.kill()


@pytest.mark.integration
def test_a_flight_flown_over_mavlink_reruns_identical_and_a_changed_parameter_shows(
    runs, tmp_path, params
):
    log = tmp_path / "flight.mcap"
    r = runs(log, "4", "--seed", "21")
    r.recv("HEARTBEAT")
    for _ in range(5):
        r.manual(500)
    assert r.param_set("SIM_WIND_SPD", 3.0).param_value == 3.0
    assert r.param_set("SIM_WIND_TURB", 1.0).param_value == 1.0  # seeded gusts
    assert r.command(176, 1, GUIDED).result == 0  # DO_SET_MODE
    assert r.arm().result == 0  # arm
    assert r.command(22, 0, 0, 0, 0, 0, 0, 8.0).result == 0  # takeoff to 8 m
    r.manual(520, roll=50)
    assert r.upload_mission(params.home, [(16, 10.0, 0.0, 8.0), (16, 10.0, 10.0, 8.0)]) == 0
    r.wait_sim_s(6.0)
    assert r.command(176, 1, AUTO).result == 0
    r.wait_sim_s(8.0)
    assert r.param_set("SIM_MOT_FAIL", 1.0).param_value == 1.0  # rotor 1 stops
    r.manual(500)
    r.wait_sim_s(10.0)
    assert r.stop(signal.SIGINT) == 0

    run_log = read_log(log)
    assert run_log.complete  # SIGINT: a clean close, with the summary
    assert run_log.count("/mavlink/in/MANUAL_CONTROL") == 7 and run_log.count("/pilot") >= 7
    assert run_log.count("/mavlink/in/MISSION_ITEM_INT") == 3
    assert max(-s["pos_ned_m"][2] for _, s in run_log.decoded("/vehicle/state")) > 5.0
    kinds = {rec["kind"] for _, rec in run_log.decoded("/events")}
    assert "armed" in kinds
    logs = [(rec["name"], rec["message"]) for _, rec in run_log.decoded("/log")]  # foxglove.Log
    assert ("event armed", "Arming motors") in logs or any(n == "event armed" for n, _ in logs)
    assert any(n == "STATUSTEXT out" for n, _ in logs)
    assert any(t.startswith("/mavlink/out/") for t in run_log.topics())

    result = rerun_log(run_log)
    assert result.identical, result
    assert result.ticks >= 10_000

    changed = rerun_log(run_log, [("vehicle.mass_kg", 305.0)])
    assert not changed.identical and changed.first_tick is not None and changed.first_tick > 0


@pytest.mark.integration
def test_sigkill_leaves_a_log_that_opens_and_reruns_up_to_its_last_chunk(runs, tmp_path):
    log = tmp_path / "killed.mcap"
    r = runs(log, "1", "--seed", "3")
    r.recv("HEARTBEAT")
    assert r.command(176, 1, GUIDED).result == 0
    assert r.arm().result == 0
    assert r.command(22, 0, 0, 0, 0, 0, 0, 4.0).result == 0
    r.wait_sim_s(3.0)
    seen_s = r.last_boot_ms / 1000
    r.stop(signal.SIGKILL)

    run_log = read_log(log)
    assert not run_log.complete
    last_state_s = run_log.messages("/vehicle/state")[-1].time_s
    assert last_state_s >= seen_s - 1.0  # a kill loses at most the last second
    # the mcap library reads it front to back up to its last complete chunk, in log-time
    # order per channel and as a whole, every channel up to about a second before the kill
    topics: dict[int, str] = {}
    last: dict[str, int] = {}
    times = []
    with open(log, "rb") as fh:
        with pytest.raises(EndOfFile):
            for record in StreamReader(fh).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = topics[record.channel_id]
                    assert record.log_time >= last.get(topic, 0), topic
                    last[topic] = record.log_time
                    times.append(record.log_time)
    assert len(times) > 0 and times == sorted(times)
    for topic in ("/vehicle/state", "/autopilot", "/digest", "/mavlink/out/ATTITUDE"):
        assert last[topic] / 1e9 >= seen_s - 1.0, topic
    result = rerun_log(run_log)
    assert result.identical, result
    assert "interrupted run" in result.note


@pytest.mark.integration
def test_sigterm_closes_the_log_cleanly_too(runs, tmp_path):
    log = tmp_path / "term.mcap"
    r = runs(log, "max")
    r.wait_sim_s(1.0)
    assert r.stop(signal.SIGTERM) == 0
    run_log = read_log(log)
    assert run_log.complete and run_log.count("/vehicle/state") > 50
