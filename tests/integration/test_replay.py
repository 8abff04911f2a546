"""`dodeca-sitl replay`: a pymavlink listener receives every recorded outgoing message, in order,
paced at the recorded timing divided by --speed; signed frames arrive unsigned or re-signed."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import all as mavlink

from sitl.log.recorder import McapRecorder
from sitl.vehicle.facade import Vehicle

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
PEER = ("127.0.0.1", 14550)
KEY_OLD = hashlib.sha256(b"the key of the recorded run").digest()
KEY_NEW = hashlib.sha256(b"the ground station's key today").digest()


def _encoder(signed: bool):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        mav.signing.secret_key = KEY_OLD
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 1
        mav.signing.timestamp = 1
    return mav


def record_flight(
    path: Path, params, seconds: float = 1.6, signed_every: int = 5
) -> list[tuple[str, int]]:
    """A log whose outgoing MAVLink is ATTITUDE at 50 Hz, HEARTBEAT at 1 Hz, some STATUSTEXT,
    every `signed_every`-th frame signed. Returns the (type, seq) of every frame in send order."""
    vehicle = Vehicle(params)
    rec = McapRecorder(path)
    rec.on_start(vehicle, ["test"], 0)
    plain, signed = _encoder(False), _encoder(True)
    sent: list[tuple[str, int]] = []
    n = 0
    for _ in range(int(seconds * 1000)):
        vehicle.step()
        rec.on_tick(vehicle)
        t = vehicle.tick
        msgs = []
        if t % 20 == 0:
            msgs.append(
                lambda m, t=t: m.attitude_encode(t, 0.01 * t, -0.002 * t, 1.0, 0.0, 0.0, 0.0)
            )
        if t % 1000 == 1:
            msgs.append(lambda m: m.heartbeat_encode(2, 3, 81, 0, 3))
        if t % 400 == 7:
            msgs.append(lambda m, t=t: m.statustext_encode(6, f"tick {t}".encode()))
        for build in msgs:
            n += 1
            enc = signed if n % signed_every == 0 else plain
            msg = build(enc)
            raw = msg.pack(enc)
            enc.seq = (enc.seq + 1) % 256
            if enc is signed:
                assert raw[2] & 0x01  # really signed
            rec.on_mavlink(vehicle.time_us, "out", PEER, raw, msg)
            sent.append((msg.get_type(), raw[4]))
    rec.on_close()
    return sent


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, params):
    path = tmp_path_factory.mktemp("replay") / "flight.mcap"
    return path, record_flight(path, params)


def parser(key=None):
    """A pymavlink parser; with a key, a signed frame whose signature does not verify is refused."""
    conn = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    conn.robust_parsing = True
    if key is not None:
        conn.signing.secret_key = key
        conn.signing.allow_unsigned_callback = lambda mav, msgid: True
    return conn


def run_replay(path: Path, speed: str, *extra: str):
    """Start a replay to a fresh UDP socket; collect every frame until the replay exits."""
    import socket

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # a burst must not overflow it
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    port = sock.getsockname()[1]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl.app.cli",
            "replay",
            str(path),
            "--out",
            f"udp:127.0.0.1:{port}",
            "--speed",
            speed,
            *extra,
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    frames: list[tuple[float, bytes]] = []
    deadline = time.monotonic() + 60.0
    try:
        while time.monotonic() < deadline:
            try:
                data, _ = sock.recvfrom(65535)
                frames.append((time.monotonic(), data))
            except TimeoutError:
                if proc.poll() is not None:
                    break
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sock.close()
    assert proc.returncode == 0, err
    return frames, out


def test_listener_receives_every_recorded_message_in_order_at_the_recorded_pace(recorded):
    path, sent = recorded
    frames, out = run_replay(path, "2")
    p = parser()
    got = []
    for _, data in frames:
        for m in p.parse_buffer(data) or []:
            assert m.get_type() != "BAD_DATA"
            got.append((m.get_type(), m.get_seq()))
            assert m.get_signed() is False  # old signatures stripped: sent unsigned
    assert got == sent
    span_recorded = 1.6 - 0.001 - 0.007  # first frame at tick 1, last at tick 1600 (ATTITUDE)
    span = frames[-1][0] - frames[0][0]
    assert 0.8 * span_recorded / 2 <= span <= 1.2 * span_recorded / 2, span
    assert f"replaying {len(sent)} messages" in out


def test_signed_frames_are_re_signed_with_the_current_key(recorded):
    path, sent = recorded
    frames, _ = run_replay(path, "50", "--signing-key", KEY_NEW.hex())
    p = parser(KEY_NEW)
    got = []
    for _, data in frames:
        for m in p.parse_buffer(data) or []:
            got.append((m.get_type(), m.get_seq(), m.get_signed()))
    types = [(t, s) for t, s, _ in got if t != "BAD_DATA"]
    assert types == sent  # re-signed ones verify with the new key; unsigned ones were never signed
    assert sum(1 for *_, signed in got if signed) == len(sent) // 5


def test_a_log_without_outgoing_mavlink_is_a_clear_error(tmp_path, params):
    vehicle = Vehicle(params)
    rec = McapRecorder(tmp_path / "quiet.mcap")
    rec.on_start(vehicle, [], 0)
    rec.on_close()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sitl.app.cli",
            "replay",
            str(tmp_path / "quiet.mcap"),
            "--out",
            "udp:127.0.0.1:9",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "nothing to replay" in proc.stderr


@pytest.mark.integration
def test_a_real_runs_telemetry_replays_frame_for_frame(tmp_path):
    """`dodeca-sitl run --log` for 2 simulated seconds, then its outgoing MAVLink replayed."""
    import socket

    from sitl.log.reader import read_log

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the run's --out: nobody reads it
    sink.bind(("127.0.0.1", 0))
    log = tmp_path / "run.mcap"
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "sitl.app.cli",
                "run",
                "--speed",
                "max",
                "--duration",
                "2",
                "--log",
                str(log),
                "--listen",
                "127.0.0.1:0",
                "--out",
                f"udp:127.0.0.1:{sink.getsockname()[1]}",
            ],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
            env=dict(
                os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")
            ),
        )
    finally:
        sink.close()
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run_log = read_log(log)
    recorded = []
    for topic in run_log.topics("/mavlink/out/"):
        for m, rec in run_log.decoded(topic):
            recorded.append((m.log_time_ns, m.sequence, rec["raw"]))
    recorded.sort()
    assert len(recorded) > 50 and {"/mavlink/out/HEARTBEAT", "/mavlink/out/ATTITUDE"} <= set(
        run_log.topics()
    )
    frames, _ = run_replay(log, "8")
    assert [data for _, data in frames] == [raw for *_, raw in recorded]  # unsigned: byte for byte
