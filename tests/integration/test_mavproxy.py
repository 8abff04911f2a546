"""MAVProxy (PyPI `mavproxy`, headless, driven under a pty with pexpect) flies the simulator.

A pymavlink client on a second --out address watches the flight; MAVProxy's console says what it
understood. Runs at --speed 4: MAVProxy's own timers (parameter fetch, FTP retries) are wall time.
"""

from __future__ import annotations

import socket
import sys

import pexpect
import pytest
from conftest import client_program
from pymavlink import mavutil

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _mavproxy_cmd() -> list[str]:
    exe = client_program("mavproxy.py")
    return [sys.executable, exe]


def test_mavproxy_params_guided_takeoff_land_mode_switch(start_sim, tmp_path):
    port = _free_udp_port()
    sim = start_sim("--out", f"udp:127.0.0.1:{port}", speed="4")
    cmd = _mavproxy_cmd() + [
        f"--master=udpin:127.0.0.1:{port}",
        f"--state-basedir={tmp_path}",
        "--default-modules=param,mode,arm,cmdlong,misc,ftp,wp,rc",
        "--nowait",
    ]
    mp = pexpect.spawn(
        cmd[0], cmd[1:], encoding="utf-8", timeout=60, cwd=str(tmp_path), dimensions=(50, 200)
    )
    try:
        mp.expect(r"Received (\d+) parameters", timeout=90)
        loaded = int(mp.match.group(1))
        sim.send(sim.mav.mav.param_request_read_encode(1, 1, b"SR_ATTITUDE", -1))
        assert (
            loaded == sim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_ATTITUDE").param_count
        )  # every one
        mp.sendline("mode GUIDED")
        mp.expect(r"GUIDED> ", timeout=30)
        mp.sendline("arm throttle")
        mp.expect("ARMED", timeout=30)
        mp.sendline("takeoff 10")
        mp.expect("NAV_TAKEOFF: ACCEPTED", timeout=30)
        up = sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 9_500, timeout=90)
        assert up.relative_alt < 11_000
        mp.sendline("mode LAND")
        mp.expect(r"LAND> ", timeout=30)
        mp.expect("DISARMED", timeout=120)
        sim.recv("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=60)
        down = sim.recv(
            "GLOBAL_POSITION_INT"
        )  # the client reads in order: this one is after the disarm
        assert abs(down.relative_alt) < 200
        # the flight-mode switch: MAVProxy's `switch 3` overrides FLTMODE_CH (5) with 1425 us
        mp.sendline("param set FLTMODE3 5")
        sim.recv("PARAM_VALUE", lambda m: m.param_id == "FLTMODE3" and m.param_value == 5)
        mp.sendline("switch 3")
        mp.expect(r"LOITER> ", timeout=30)
        sim.recv("HEARTBEAT", lambda m: m.custom_mode == 5, timeout=30)
    finally:
        mp.sendline("exit")
        if mp.isalive():
            mp.terminate(force=True)
