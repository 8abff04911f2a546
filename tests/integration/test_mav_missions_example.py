"""examples/mission.py, run as a user runs it, flies its square against the simulator, exits 0."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration
REPO = Path(__file__).resolve().parents[2]


def test_example_mission_script_flies_and_lands(start_sim):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start_sim("--out", f"udp:127.0.0.1:{port}")
    proc = subprocess.Popen(
        [
            sys.executable,
            str(REPO / "examples" / "mission.py"),
            "--connect",
            f"udpin:127.0.0.1:{port}",
            "--size",
            "12",
            "--alt",
            "6",
            "--timeout",
            "120",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        out, _ = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, out
    reached = [
        int(line.split()[-1]) for line in out.splitlines() if line.startswith("reached item")
    ]
    assert reached == [1, 2, 3, 4, 5]
    assert "landed and disarmed" in out
