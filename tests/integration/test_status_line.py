"""`dodeca-sitl run` on a terminal (issue 18, item 3): under a pseudo terminal and an empty numba
cache it says that the kernels are being compiled and how long that took, prints the log's path
at the start and at the end, and keeps one live status line (mode, arming, height, speed,
battery, real-time factor, peers, log); a second run on the now warm cache says nothing about
compiling. The first run compiles for real: about 30-40 s of this suite."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pexpect
import pytest

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def _run_on_a_terminal(cache: Path, log: Path) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    env.pop("NUMBA_DISABLE_JIT", None)
    child = pexpect.spawn(
        sys.executable,
        ["-m", "sitl.app.cli", "run", "--duration", "3", "--speed", "2", "--log", str(log),
         "--listen", "127.0.0.1:0", "--out", "udp:127.0.0.1:9"],
        env=env,
        cwd=str(ROOT),
        encoding="utf-8",
        timeout=400,
        dimensions=(40, 250),
    )  # fmt: skip
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0, child.before
    return str(child.before)


def test_first_run_message_log_path_and_the_live_line(tmp_path):
    cache = tmp_path / "cache"
    log = tmp_path / "run.mcap"
    out = _run_on_a_terminal(cache, log)
    assert "dodeca-sitl: first run here: compiling the kernels" in out
    took = re.search(r"dodeca-sitl: kernels compiled in (\d+\.\d) s", out)
    assert took and float(took.group(1)) > 1.0, out[:2000]
    assert f"dodeca-sitl: logging to {log}" in out and f"dodeca-sitl: log {log}" in out
    assert out.index("logging to") < out.index("listening on") < out.index(f"log {log}\r")
    # the live line, rewritten in place (carriage return, erase line)
    lines = [part for part in out.split("\r\x1b[2K")[1:] if "| peers" in part]
    assert len(lines) >= 3, out[-2000:]
    last = lines[-1].splitlines()[0]
    assert re.match(
        r"STABILIZE disarmed \| alt +-?\d+\.\d m \| +\d+\.\d m/s \| batt +\d+ % \| +\d+\.\dx \| "
        r"peers \d+ \| log ",
        last,
    ), last
    rtf = float(re.search(r"\| +(\d+\.\d)x \|", last).group(1))
    assert 1.0 <= rtf <= 3.0  # --speed 2, measured over the run
    # warm: nothing about compiling
    again = _run_on_a_terminal(cache, tmp_path / "again.mcap")
    assert "compiling" not in again and "kernels compiled" not in again
    assert "| peers" in again
