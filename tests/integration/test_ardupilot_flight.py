"""The real ArduCopter (ArduPilot SITL, `--model JSON`) flying our plant through the JSON backend,
with the shipped params/ardupilot/dodeca_pav.parm and nothing else changed: boot, arm in GUIDED,
take off to 10 m, hold 30 s, fly a four-waypoint AUTO mission, land and disarm.

The binary is named by DODECA_ARDUCOPTER (.ci/run points it at ../shared/ardupilot/arducopter):
unset, the test is skipped with the reason; set to a file that is not there, it fails. Each run
has its own `-I` and scratch folder; ArduCopter is ended by its PID with SIGKILL (in JSON mode it
ignores SIGTERM once its physics peer has gone), our backend with SIGINT.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.conftest import REPO, make_client

pytestmark = pytest.mark.slow

INSTANCE = 37  # ports 9372 (JSON), 5760 + 370 ...: clear of other runs
HOME = (-35.363261, 149.165230, 584.0, 0.0)
SPEEDUP = 100  # ArduCopter's --speedup (the backend keeps up with what it can)
WAYPOINTS_NE_M = ((30.0, 0.0), (30.0, 30.0), (0.0, 30.0), (0.0, 0.0))
EARTH_R_M = 6378137.0


def _arducopter() -> Path:
    name = os.environ.get("DODECA_ARDUCOPTER")
    if not name:
        pytest.skip("DODECA_ARDUCOPTER is not set (CI sets it to ../shared/ardupilot/arducopter)")
    path = Path(name)
    assert path.is_file() and os.access(path, os.X_OK), f"DODECA_ARDUCOPTER={name}: no such program"
    return path


class Flight:
    """A pymavlink ground station on ArduCopter's SERIAL0, reading everything it is sent."""

    def __init__(self, conn) -> None:
        self.m = conn
        self.sim_s = 0.0
        self.texts: list[str] = []

    def pump(self, until, timeout_s: float, what: str):
        """Read messages until `until(msg)` returns something truthy (returned) or
        `timeout_s` simulated seconds pass (the test fails naming `what`)."""
        start = self.sim_s
        wall = time.monotonic() + max(60.0, 10.0 * timeout_s / SPEEDUP + 60.0)
        while self.sim_s - start < timeout_s and time.monotonic() < wall:
            msg = self.m.recv_match(blocking=True, timeout=1.0)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "SYSTEM_TIME":
                self.sim_s = msg.time_boot_ms / 1000.0
            elif kind == "STATUSTEXT":
                self.texts.append(f"{self.sim_s:.1f} {msg.text}")
            got = until(msg)
            if got:
                return got
        raise AssertionError(f"{what}: not within {timeout_s} s (texts: {self.texts[-8:]})")

    def command(self, cmd: int, *p: float) -> None:
        args = list(p) + [0.0] * (7 - len(p))
        self.m.mav.command_long_send(self.m.target_system, 1, cmd, 0, *args)


def _armed(msg) -> bool:
    return msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.base_mode & 128


def _upload_mission(f: Flight) -> None:
    m = f.m
    lat0, lon0 = HOME[0], HOME[1]
    items = [(lat0, lon0)]  # item 0: home (ArduPilot keeps its own)
    for n, e in WAYPOINTS_NE_M:
        lat = lat0 + math.degrees(n / EARTH_R_M)
        lon = lon0 + math.degrees(e / (EARTH_R_M * math.cos(math.radians(lat0))))
        items.append((lat, lon))
    mav = m.mav
    mav.mission_count_send(m.target_system, 1, len(items), 0)
    sent: set[int] = set()
    while True:
        msg = f.pump(
            lambda x: (
                x.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK") and x
            ),
            30.0,
            "mission upload",
        )
        if msg.get_type() == "MISSION_ACK":
            assert msg.type == 0, f"mission refused: {msg}"
            assert sent == set(range(len(items)))
            return
        seq = msg.seq
        lat, lon = items[seq]
        mav.mission_item_int_send(
            m.target_system, 1, seq, 6 if seq else 0, 16, 0, 1, 0.0, 1.0, 0.0, math.nan,
            int(lat * 1e7), int(lon * 1e7), 10.0, 0,
        )  # fmt: skip
        sent.add(seq)


def test_arducopter_flies_our_plant(tmp_path: Path) -> None:
    binary = _arducopter()
    ap_dir = Path(binary).resolve().parent
    gcs = make_client()
    gcs_port = gcs.port.getsockname()[1]
    home = ",".join(str(v) for v in HOME)
    backend = subprocess.Popen(
        [sys.executable, "-m", "sitl.app.cli", "run", "--autopilot", "ardupilot",
         "-I", str(INSTANCE), "--no-log", f"--home={home}", "--out", "udp:127.0.0.1:9"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    scratch = tmp_path / "arducopter"
    scratch.mkdir()
    defaults = ",".join(
        str(p)
        for p in (
            ap_dir / "copter.parm",
            ap_dir / "copter-dodecahexa.parm",
            REPO / "params" / "ardupilot" / "dodeca_pav.parm",
        )
    )
    ap = subprocess.Popen(
        [str(binary), "--model", "JSON:127.0.0.1", "--speedup", str(SPEEDUP),
         f"-I{INSTANCE}", "-w", "--defaults", defaults,
         "--serial0", f"udpclient:127.0.0.1:{gcs_port}", "--home", home],
        cwd=scratch, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        gcs.wait_heartbeat(timeout=60)
        gcs.target_system = 1
        f = Flight(gcs)
        gcs.mav.request_data_stream_send(1, 1, 0, 10, 1)
        # boot: arm in GUIDED once ArduCopter's EKF lets it (about 40 s)
        last_try = -10.0

        def arm(msg) -> bool:
            nonlocal last_try
            if _armed(msg):
                return True
            if f.sim_s - last_try > 2.0:
                last_try = f.sim_s
                gcs.set_mode("GUIDED")
                f.command(400, 1)
            return False

        f.pump(arm, 120.0, "arming in GUIDED")
        f.command(22, 0, 0, 0, 0, 0, 0, 10.0)  # MAV_CMD_NAV_TAKEOFF to 10 m
        peak = 0.0
        start_ne: list[float] = []

        def climbed(msg) -> bool:
            nonlocal peak
            if msg.get_type() == "LOCAL_POSITION_NED":
                if not start_ne:
                    start_ne.extend((msg.x, msg.y))
                peak = max(peak, -msg.z)
                return -msg.z > 9.7
            return False

        f.pump(climbed, 60.0, "climb to 10 m")
        # settle 5 s, then hold 30 s within 0.5 m
        hold_from = f.sim_s + 5.0
        worst = 0.0

        def held(msg) -> bool:
            nonlocal peak, worst
            if msg.get_type() == "LOCAL_POSITION_NED":
                peak = max(peak, -msg.z)
                if f.sim_s >= hold_from:
                    err = math.sqrt(
                        (msg.x - start_ne[0]) ** 2
                        + (msg.y - start_ne[1]) ** 2
                        + (msg.z + 10.0) ** 2
                    )
                    worst = max(worst, err)
            return f.sim_s >= hold_from + 30.0

        f.pump(held, 60.0, "hold")
        print(f"takeoff overshoot {peak - 10.0:.3f} m, hover held within {worst:.3f} m")
        assert peak - 10.0 <= 0.5, f"takeoff overshoot {peak - 10.0:.2f} m"
        assert worst <= 0.5, f"hover held within {worst:.2f} m, not 0.5 m"
        # the mission
        _upload_mission(f)
        gcs.set_mode("AUTO")
        reached: list[int] = []

        def mission(msg) -> bool:
            if msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq not in reached:
                reached.append(msg.seq)
            return reached[-1:] == [len(WAYPOINTS_NE_M)]

        f.pump(mission, 180.0, "the four waypoints")
        assert reached == [1, 2, 3, 4]
        print(f"waypoints reached by {f.sim_s:.1f} s")
        gcs.set_mode("LAND")
        f.pump(
            lambda m: (
                m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and not m.base_mode & 128
            ),
            120.0,
            "land and disarm",
        )
    finally:
        ap.send_signal(signal.SIGKILL)
        ap.wait(timeout=30)
        backend.send_signal(signal.SIGINT)
        try:
            out, _ = backend.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            backend.kill()
            out, _ = backend.communicate()
        gcs.close()
    counts = re.search(r"(\d+) frames, (\d+) replies, (\d+) resent, (\d+) lost", out or "")
    assert counts, out
    frames, replies, resent, lost = (int(x) for x in counts.groups())
    assert frames > 100000 and replies == frames, out  # lockstep: one reply per frame
    assert lost == 0, out
    print(f"{frames} frames, {replies} replies, {resent} resent, {lost} lost")
