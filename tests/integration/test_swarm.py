"""`dodeca-sitl swarm`: three of our vehicles at once, each on its own port with its own sysid.

The swarm runs as a subprocess (`python -m sitl.app.cli swarm --count 3`), its vehicles listening
on P, P + 10 and P + 20 (P chosen free below the ephemeral range) and all sending to one shared
--out client, the ground station that tells them apart by sysid. Each vehicle is also reached by a
client of its own that sends to its port first. All three fly up to 10 m in GUIDED and land;
the swarm is then stopped by its PID (SIGINT) and must have ended every vehicle and closed their
logs. Runs at --speed 20, not max: one pymavlink reader parses the three vehicles' telemetry.
"""

from __future__ import annotations

import os
import queue
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import REPO, START_TIMEOUT_S, client_port, make_client
from pymavlink import mavutil

from sitl.app.cli import main
from sitl.geo import Home

pytestmark = pytest.mark.integration
M = mavutil.mavlink
COUNT = 3
SPACING_M = 10.0
SEED = 5
_ROW = re.compile(
    r"^dodeca-sitl swarm: I(\d+) sysid (\d+) pid (\d+) listening on udp:([\d.]+):(\d+), .* log (\S+)$"
)


@pytest.mark.parametrize(
    ("argv", "why"),
    [
        (["--count", "0"], "--count '0': expected a whole number of vehicles 1..20"),
        (["--count", "21"], "--count '21': expected a whole number of vehicles 1..20"),
        (["--count", "two"], "--count 'two': expected a whole number"),
        (["--count", "3", "--spacing", "0"], "--spacing '0': expected a positive finite"),
        (["--count", "3", "--spacing", "-5"], "--spacing '-5': expected a positive finite"),
        (["--count", "3", "--spacing", "nan"], "--spacing 'nan': expected a positive finite"),
        (["--count", "3", "--spacing", "inf"], "--spacing 'inf': expected a positive finite"),
        (["--count", "3", "--spacing", "ten"], "--spacing 'ten': expected a positive finite"),
    ],
)
def test_bad_count_or_spacing_is_one_clear_error(argv, why, capsys):
    assert main(["swarm", *argv, "--no-log"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and why in err


def test_plan_instances_seeds_logs_and_homes_east_along_a_line():
    """Vehicle i: sysid i + 1, seed + i, its own log, home i * spacing east; the distance checked
    against the haversine on the mean Earth radius (independent of sitl.geo; the ellipsoid
    differs from the sphere by under 0.5 %)."""
    import math

    from sitl.app.commands.swarm import plan
    from sitl.params import HomeParams

    home = HomeParams(lat_deg=-35.363261, lon_deg=149.165230, alt_m=584.0, heading_deg=30.0)
    members = plan(4, 25.0, home, 100, Path("logs/T_dodeca_pav"))
    assert [(m.instance, m.sysid, m.seed) for m in members] == [
        (i, i + 1, 100 + i) for i in range(4)
    ]
    assert [str(m.log) for m in members] == [
        f"logs/T_dodeca_pav_I{i}_sysid{i + 1}.mcap" for i in range(4)
    ]
    for i, m in enumerate(members):
        assert (m.home.lat_deg, m.home.alt_m, m.home.heading_deg) == (-35.363261, 584.0, 30.0)
        phi = math.radians(home.lat_deg)
        dlon = math.radians(m.home.lon_deg - home.lon_deg)
        hav = math.cos(phi) ** 2 * math.sin(dlon / 2) ** 2
        dist_m = 2 * 6_371_008.8 * math.asin(math.sqrt(hav))
        assert dist_m == pytest.approx(25.0 * i, rel=5e-3) and m.home.lon_deg >= home.lon_deg
    assert [m.log for m in plan(2, 1.0, home, 0, None)] == [None, None]


@pytest.mark.slow
def test_a_vehicle_that_fails_to_start_ends_the_swarm(tmp_path):
    """Vehicle 1's port taken: it fails with its own message, the swarm ends the others, exit 2."""
    base = _free_base_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", base + 10))
        r = subprocess.run(
            [sys.executable, "-m", "sitl.app.cli", "swarm", "--count", str(COUNT), "--no-log"]
            + ["--listen", f"127.0.0.1:{base}", "--out", f"udp:127.0.0.1:{_free_udp_port()}"],
            cwd=tmp_path,
            env=dict(
                os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")
            ),
            capture_output=True,
            text=True,
            timeout=2 * START_TIMEOUT_S,
        )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "[I1 sysid 2] dodeca-sitl: --listen" in r.stdout and "Address already in use" in r.stdout
    assert "I1 sysid 2 ended before it started (exit status 2): stopping the others" in r.stderr


def _free_base_port() -> int:
    """A port P with P, P + 10 and P + 20 free on loopback UDP, below Linux's ephemeral range
    (32768..) so that no port-0 socket of a parallel test takes one meanwhile."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    for _ in range(200):
        base = rng.randrange(20_000, 32_000 - 10 * COUNT)
        socks = []
        try:
            for i in range(COUNT):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + 10 * i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise AssertionError("no free base port")


class Swarm:
    """The swarm process, its output lines (read by a thread) and its table rows."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl.app.cli", "swarm", *args],
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.rows = self._table()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._q.put(line)
        self._q.put(None)

    def _table(self) -> list[re.Match[str]]:
        rows: list[re.Match[str]] = []
        deadline = time.monotonic() + 2 * START_TIMEOUT_S  # three interpreters start at once
        while len(rows) < COUNT and time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            if line is None:
                break
            self.lines.append(line)
            if m := _ROW.match(line.rstrip("\n")):
                rows.append(m)
        if len(rows) < COUNT:
            self.kill()
            raise AssertionError("the swarm did not start:\n" + "".join(self.lines))
        return rows

    def stop(self) -> tuple[int, str]:
        """SIGINT by PID (a terminal's Ctrl-C), as a user ends it; (exit status, output)."""
        self.proc.send_signal(signal.SIGINT)
        code = self.proc.wait(timeout=60)
        while (line := self._q.get(timeout=10)) is not None:
            self.lines.append(line)
        return code, "".join(self.lines)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)

    def kill_children(self) -> None:
        """Teardown after a failure: end by PID any vehicle the swarm left running."""
        for row in self.rows:
            if not _gone(pid := int(row[3])):
                os.kill(pid, signal.SIGKILL)


def _recv(conn: Any, mtype: str, cond: Any = None, timeout: float = 30.0) -> Any:
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=mtype, blocking=True, timeout=min(left, 0.5))
        if msg is not None and (cond is None or cond(msg)):
            return msg
    raise AssertionError(f"no {mtype} within {timeout} s")


def _drain(conn: Any) -> None:
    """Drop the datagrams a client has not read (telemetry it was sent while we read another)."""
    conn.port.setblocking(False)
    try:
        while True:
            conn.port.recv(65536)
    except BlockingIOError:
        pass
    finally:
        conn.port.setblocking(True)


def _command(conn: Any, addr: tuple[str, int], sysid: int, command: int, *params: float) -> int:
    """COMMAND_LONG to one vehicle's port, addressed to its sysid -> the result of its ACK."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.port.sendto(conn.mav.command_long_encode(sysid, 1, command, 0, *p).pack(conn.mav), addr)
    ack = _recv(conn, "COMMAND_ACK", lambda m: m.command == command)
    assert ack.get_srcSystem() == sysid
    return int(ack.result)


def _gone(pid: int) -> bool:
    """The process has exited (a zombie not yet reaped by its new parent counts as gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def _armed(hb: Any) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


@pytest.mark.slow
def test_three_vehicles_own_ports_and_sysids_fly_to_10_m_and_land(tmp_path):
    base = _free_base_port()
    gcs = make_client()  # the shared --out address: a ground station seeing every vehicle
    logs = tmp_path / "logs"
    swarm = Swarm(
        [
            "--count",
            str(COUNT),
            "--spacing",
            str(SPACING_M),
            "--speed",
            "20",
            "--seed",
            str(SEED),
            "--listen",
            f"127.0.0.1:{base}",
            "--out",
            f"udp:127.0.0.1:{client_port(gcs)}",
            "--log-dir",
            str(logs),
        ],
        tmp_path,
    )
    own = [make_client() for _ in range(COUNT)]
    try:
        # the table: instance i has sysid i + 1 and port P + 10 i
        addrs, pids, log_paths = [], [], []
        for i, row in enumerate(swarm.rows):
            assert (int(row[1]), int(row[2]), int(row[5])) == (i, i + 1, base + 10 * i)
            addrs.append((row[4], int(row[5])))
            pids.append(int(row[3]))
            log_paths.append(Path(row[6]))
            assert log_paths[-1].name.endswith(f"_I{i}_sysid{i + 1}.mcap")

        # each on its own port: a client that sends there first hears that sysid, and only it
        for i, (conn, addr) in enumerate(zip(own, addrs, strict=True)):
            hb = conn.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            conn.port.sendto(hb.pack(conn.mav), addr)
            assert _recv(conn, "HEARTBEAT").get_srcSystem() == i + 1
            assert {_recv(conn, "GLOBAL_POSITION_INT").get_srcSystem() for _ in range(5)} == {i + 1}

        # the shared ground station sees all three, homes SPACING_M apart eastwards
        homes: dict[int, Any] = {}
        while len(homes) < COUNT:
            hp = _recv(gcs, "HOME_POSITION")
            homes[hp.get_srcSystem()] = hp
        assert sorted(homes) == [1, 2, 3]
        h0 = homes[1]
        origin = Home(h0.latitude * 1e-7, h0.longitude * 1e-7, h0.altitude * 1e-3)
        for i in range(COUNT):
            h = homes[i + 1]
            north, east, _ = origin.to_ned(h.latitude * 1e-7, h.longitude * 1e-7, 0.0)
            assert abs(north) < 0.02 and abs(east - i * SPACING_M) < 0.02

        # all three: GUIDED, arm, take off to 10 m, each through its own port
        for i, (conn, addr) in enumerate(zip(own, addrs, strict=True)):
            sysid = i + 1
            assert _command(conn, addr, sysid, M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
            ok = M.MAV_RESULT_ACCEPTED
            assert _command(conn, addr, sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ok
            assert _command(conn, addr, sysid, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == ok

        # watched on the shared address: each reaches 10 m +- 0.5 and holds it 5 s, then LAND
        top_mm = {s: -1_000_000 for s in range(1, COUNT + 1)}
        up_ms: dict[int, int] = {}
        landing: set[int] = set()
        deadline = time.monotonic() + 120
        while len(landing) < COUNT:
            assert time.monotonic() < deadline, f"not all at 10 m: highest {top_mm} mm"
            g = _recv(gcs, "GLOBAL_POSITION_INT")
            s = g.get_srcSystem()
            if s in landing:
                continue
            top_mm[s] = max(top_mm[s], g.relative_alt)
            assert top_mm[s] <= 10_500, f"sysid {s} overshot: {top_mm[s]} mm"
            if s not in up_ms and g.relative_alt >= 9_500:
                up_ms[s] = g.time_boot_ms
            if s in up_ms:
                assert g.relative_alt >= 9_500, f"sysid {s} sank to {g.relative_alt} mm"
                if g.time_boot_ms >= up_ms[s] + 5_000:
                    conn, addr = own[s - 1], addrs[s - 1]
                    _drain(conn)
                    assert _command(conn, addr, s, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
                    landing.add(s)

        # each lands and disarms by itself; on the ground afterwards
        disarmed: set[int] = set()
        deadline = time.monotonic() + 120
        while len(disarmed) < COUNT:
            assert time.monotonic() < deadline, f"only {sorted(disarmed)} disarmed"
            hb = _recv(gcs, "HEARTBEAT")
            if hb.custom_mode == 9 and not _armed(hb):
                disarmed.add(hb.get_srcSystem())
        on_ground: set[int] = set()
        while len(on_ground) < COUNT:
            g = _recv(gcs, "GLOBAL_POSITION_INT")
            assert abs(g.relative_alt) < 200
            on_ground.add(g.get_srcSystem())

        # stopped by its PID: every vehicle ended, every log closed and its own seed recorded
        code, out = swarm.stop()
        assert code == 0, out
        assert all(_gone(pid) for pid in pids)
    finally:
        swarm.kill()
        swarm.kill_children()
        for c in [gcs, *own]:
            c.close()
    from sitl.log.reader import read_log

    for i, path in enumerate(log_paths):
        run_log = read_log(path)
        assert run_log.complete and run_log.meta["seed"] == str(SEED + i)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_one_mavproxy_on_the_shared_address_commands_each_sysid(tmp_path):
    """MAVProxy on the shared --out address sees three vehicles; `vehicle N` picks the one that
    its commands reach (pymavlink's udpin writes to every vehicle, the others ignore them)."""
    import pexpect
    from conftest import client_program

    mp_port = _free_udp_port()
    watch = make_client()  # a second --out: what each vehicle really did
    swarm = Swarm(
        [
            "--count",
            str(COUNT),
            "--speed",
            "4",  # MAVProxy's own timers are wall time
            "--listen",
            f"127.0.0.1:{_free_base_port()}",
            "--out",
            f"udp:127.0.0.1:{mp_port}",
            "--out",
            f"udp:127.0.0.1:{client_port(watch)}",
            "--no-log",
        ],
        tmp_path,
    )
    mp = pexpect.spawn(
        sys.executable,
        [
            client_program("mavproxy.py"),
            f"--master=udpin:127.0.0.1:{mp_port}",
            f"--state-basedir={tmp_path}",
            "--default-modules=mode,arm,cmdlong,misc",
            "--nowait",
        ],
        encoding="utf-8",
        timeout=30,
        cwd=str(tmp_path),
        dimensions=(50, 200),
    )
    try:
        seen: set[int] = set()
        while len(seen) < COUNT:
            mp.expect(r"Detected vehicle (\d+):1")
            seen.add(int(mp.match.group(1)))
        assert seen == {1, 2, 3}
        for sysid in (2, 3):
            mp.sendline(f"vehicle {sysid}")
            mp.expect(f"Set vehicle {sysid}")
            mp.sendline("mode GUIDED")
            mp.expect("DO_SET_MODE: ACCEPTED")
            mp.sendline("arm throttle")
            mp.expect("COMPONENT_ARM_DISARM: ACCEPTED")
            _recv(watch, "HEARTBEAT", lambda m, s=sysid: m.get_srcSystem() == s and _armed(m))
        # every vehicle's next HEARTBEAT: 2 and 3 armed in GUIDED, 1 untouched
        last: dict[int, Any] = {}
        while len(last) < COUNT:
            hb = _recv(watch, "HEARTBEAT")
            last[hb.get_srcSystem()] = hb
        assert [(_armed(last[s]), last[s].custom_mode) for s in (1, 2, 3)] == [
            (False, 0),
            (True, 4),
            (True, 4),
        ]
        # the swarm killed outright: its vehicles go too (PR_SET_PDEATHSIG), none is orphaned
        swarm.kill()
        pids = [int(row[3]) for row in swarm.rows]
        deadline = time.monotonic() + 30
        while not all(_gone(pid) for pid in pids):
            assert time.monotonic() < deadline, f"vehicles left running: {pids}"
            time.sleep(0.1)
    finally:
        mp.sendline("exit")
        if mp.isalive():
            mp.terminate(force=True)
        swarm.kill()
        swarm.kill_children()
        watch.close()
