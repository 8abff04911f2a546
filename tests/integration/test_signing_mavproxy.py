"""MAVProxy's signing module against `--signing-key`: refused without the key, obeyed with it.

MAVProxy (headless, under a pty) connects to a simulator whose key file holds a passphrase; its
unsigned `mode GUIDED` is refused with a STATUSTEXT it prints; after `signing key PASSPHRASE`
(the same SHA-256 of the passphrase) the same command is obeyed, which a second, pymavlink
client sees in the HEARTBEAT.
"""

from __future__ import annotations

import socket
import sys

import pexpect
import pytest
from conftest import client_program
from pymavlink import mavutil

pytestmark = pytest.mark.integration
PASSPHRASE = "soak-and-fuzz-passphrase"


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_mavproxy_signing_key(start_sim, tmp_path):
    keyfile = tmp_path / "sim.key"
    keyfile.write_text(PASSPHRASE + "\n")
    port = _free_udp_port()
    sim = start_sim("--signing-key", str(keyfile), "--out", f"udp:127.0.0.1:{port}", speed="4")
    exe = client_program("mavproxy.py")
    cmd = [
        sys.executable,
        exe,
        f"--master=udpin:127.0.0.1:{port}",
        f"--state-basedir={tmp_path}",
        "--default-modules=param,mode,arm,cmdlong,misc,signing",
        "--nowait",
    ]
    mp = pexpect.spawn(
        cmd[0], cmd[1:], encoding="utf-8", timeout=60, cwd=str(tmp_path), dimensions=(50, 200)
    )
    try:
        mp.expect(r"Received \d+ parameters", timeout=90)  # reads work unsigned
        mp.sendline("mode GUIDED")
        mp.expect("refused", timeout=30)
        assert sim.recv("HEARTBEAT").custom_mode != 4
        mp.sendline(f"signing key {PASSPHRASE}")
        mp.sendline("mode GUIDED")
        sim.recv("HEARTBEAT", lambda m: m.custom_mode == 4, timeout=30)
    finally:
        mp.sendline("exit")
        mp.terminate(force=True)
    hb = sim.recv(
        "HEARTBEAT"
    )  # the watcher has no key: it sees the signature flag, cannot check it
    assert (
        hb.type == mavutil.mavlink.MAV_TYPE_DODECAROTOR
        and hb.get_msgbuf()[2] & mavutil.mavlink.MAVLINK_IFLAG_SIGNED
    )
