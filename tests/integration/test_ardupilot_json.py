"""The ArduPilot JSON backend (sitl.app.ardupilot) against a stand-in for ArduPilot's SITL: real
servo datagrams over loopback UDP, as `arducopter --model JSON` sends them, and the replies read
back as ArduPilot reads them (one newline-framed JSON object per frame)."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from sitl.app.ardupilot.backend import JsonBackend, RateError
from sitl.app.ardupilot.motors import AP_MOTOR_OF_ROTOR, PwmCurve, read_parm
from sitl.app.ardupilot.protocol import parse_servo, servo_datagram
from sitl.errors import SitlError
from sitl.params import Params

INSTANCE = 31  # udp:127.0.0.1:9312: clear of ArduPilot's own default ports
IDLE = (1000,) * 16


class Peer:
    """ArduPilot's side: sends frames to the backend, reads its replies (None: no reply)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.target = ("127.0.0.1", port)

    def send(self, data: bytes, wait: float | None = 5.0) -> dict | None:
        self.sock.sendto(data, self.target)
        self.sock.settimeout(wait)
        try:
            raw = self.sock.recv(65536)
        except TimeoutError:
            return None
        assert raw.startswith(b"\n") and raw.endswith(b"\n"), raw
        return json.loads(raw)

    def frame(self, count: int, pwm: tuple[int, ...] = IDLE, rate: int = 1000) -> dict:
        reply = self.send(servo_datagram(rate, count, pwm))
        assert reply is not None, f"no reply to frame {count}"
        return reply


@pytest.fixture
def backend(params: Params) -> Iterator[tuple[JsonBackend, Peer]]:
    be = JsonBackend(params, instance=INSTANCE)
    thread = threading.Thread(target=be.serve, kwargs={"quiet_s": 0.2}, daemon=True)
    thread.start()
    try:
        yield be, Peer(be.addr[1])
    finally:
        be.stop()
        thread.join(timeout=5)
        be.close()


def test_one_reply_per_frame_with_the_state_after_the_step(backend) -> None:
    be, peer = backend
    assert be.addr == ("127.0.0.1", 9002 + 10 * INSTANCE)
    replies = [peer.frame(n) for n in range(200)]
    assert be.counts.frames == be.counts.replies == be.counts.stepped == 200
    # a 1000 Hz frame is one physics tick: the timestamp advances 1 ms a frame
    assert [r["timestamp"] for r in replies[:3]] == pytest.approx([0.001, 0.002, 0.003])
    rest = replies[-1]
    assert rest["imu"]["accel_body"] == pytest.approx(
        [0.0, 0.0, -9.80665], abs=1e-6
    )  # on the ground
    assert rest["imu"]["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert rest["position"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert rest["quaternion"] == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-9)
    assert rest["rng_1"] == pytest.approx(1.05)  # the CG's height above the ground


def test_full_throttle_lifts_it_and_a_resent_frame_does_not_step(backend) -> None:
    be, peer = backend
    full = (2000,) * 12 + (1000,) * 4
    for n in range(1500):
        last = peer.frame(n, full)
    assert last["velocity"][2] < -1.0 and last["position"][2] < -0.5  # climbing (NED: up is -)
    again = peer.frame(1499, full)  # ArduPilot resends a frame whose reply went missing
    assert again == last
    assert be.counts.resent == 1 and be.counts.stepped == 1500
    nxt = peer.frame(1500, full)
    assert nxt["timestamp"] == pytest.approx(last["timestamp"] + 0.001)


def test_lost_frames_are_counted_and_a_restart_resets_to_home(backend) -> None:
    be, peer = backend
    full = (2000,) * 12 + (1000,) * 4
    for n in range(1000):
        peer.frame(n, full)
    peer.frame(1005, full)  # five frames never arrived
    assert be.counts.lost == 5
    after = peer.frame(0)  # ArduPilot restarted
    assert be.counts.resets == 1
    assert after["timestamp"] == pytest.approx(0.001)
    assert after["position"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_bad_datagrams_are_counted_never_fatal(backend) -> None:
    be, peer = backend
    for bad in (
        b"",
        b"xyz",
        servo_datagram(1000, 1, IDLE)[:-2],
        b"\x00" * 40,
        b"\x1a\x48" + b"\0" * 38,
    ):
        assert peer.send(bad, wait=0.3) is None
    assert be.counts.bad == 5 and len(be.counts.bad_reasons) == 5
    assert peer.frame(0)["timestamp"] == pytest.approx(0.001)  # still serving


def test_rates_step_whole_ticks_and_a_settled_odd_rate_is_refused(params: Params) -> None:
    be = JsonBackend(params, instance=INSTANCE + 1)
    try:
        # ArduPilot boots at 1200 Hz and moves to SIM_RATE_HZ 1 Hz a frame: each steps one tick
        for n, rate in enumerate(range(1200, 999, -1)):
            reply = be.handle(servo_datagram(rate, n, IDLE))
            assert reply is not None
        assert be.time_s == pytest.approx(0.201)
        assert be.handle(servo_datagram(500, 201, IDLE)) is not None  # 500 Hz: two ticks
        assert be.time_s == pytest.approx(0.203)
        n = 202
        with pytest.raises(RateError, match=r"1200 Hz is not a whole number .* SIM_RATE_HZ"):
            for n in range(202, 600):
                be.handle(servo_datagram(1200, n, IDLE))
        assert n == 202 + 100  # after RATE_SETTLE_FRAMES at that rate
    finally:
        be.close()


def test_pwm_curve_inverts_arducopters_thrust_model_on_the_right_rotors(params: Params) -> None:
    curve = PwmCurve(spin_min=0.15, spin_max=0.95, thst_expo=0.65)
    wmax = params.rotor.max_speed_rad_s
    for t in (0.0, 0.1, 0.5, 0.9, 1.0):
        # ArduCopter: r from the thrust t, then actuator a and the PWM
        e = 0.65
        r = ((e - 1.0) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * t)) / (2.0 * e)
        pwm = 1000.0 + 1000.0 * (0.15 + 0.8 * r)
        assert curve.thrust_fraction(pwm) == pytest.approx(t, abs=1e-12)
        assert curve.speed_rad_s(pwm, wmax) == pytest.approx(wmax * math.sqrt(t), abs=1e-9)
    assert curve.thrust_fraction(1100.0) == 0.0 and curve.thrust_fraction(math.nan) == 0.0
    # ArduCopter's motor 2 (arm 1, CW) is the paper's rotor 1; motor 1 (arm 1, CCW) rotor 7
    pwm = [1000] * 16
    pwm[2 - 1] = 2000
    cmd = curve.commands(tuple(pwm), wmax)
    assert cmd[0] == pytest.approx(wmax) and sum(cmd) == pytest.approx(wmax)
    assert sorted(AP_MOTOR_OF_ROTOR) == list(range(1, 13))
    assert AP_MOTOR_OF_ROTOR[6] == 1


def test_the_shipped_parm_sets_the_rate_and_the_curve() -> None:
    from sitl.app.ardupilot.cli import DEFAULT_PARM

    parm = read_parm(DEFAULT_PARM)
    assert parm["SIM_RATE_HZ"] == 1000 and parm["FRAME_CLASS"] == 12
    curve = PwmCurve.from_parm([DEFAULT_PARM])
    assert (curve.pwm_min_us, curve.pwm_max_us, curve.thst_expo) == (1000, 2000, 1.0)


def test_bad_parm_files_and_options_get_one_clear_error(tmp_path) -> None:
    bad = tmp_path / "bad.parm"
    bad.write_text("MOT_PWM_MIN 1000\nMOT_SPIN_MIN\n")
    with pytest.raises(SitlError, match=r"bad.parm:2: 'MOT_SPIN_MIN': expected NAME VALUE"):
        read_parm(bad)
    for args, msg in (
        (["--fail", "x"], "--fail 'x': expected T:R"),
        (["--fail", "3:13"], "rotors 1..12"),
        (["--wind", "5"], "--wind '5': expected SPEED,FROM_DEG"),
        (["-I", "100"], "--instance 100: expected 0..99"),
    ):
        out = subprocess.run(
            [sys.executable, "-m", "sitl.app.cli", "run", "--autopilot", "ardupilot", *args],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert out.returncode != 0 and msg in out.stderr, (args, out.stderr)


def test_parse_servo_reads_both_frame_sizes() -> None:
    f16 = parse_servo(servo_datagram(1000, 7, tuple(range(1000, 1016))))
    f32 = parse_servo(servo_datagram(400, 8, tuple(range(1000, 1032))))
    assert (f16.frame_rate_hz, f16.frame_count, f16.pwm_us[15]) == (1000, 7, 1015)
    assert (f32.frame_rate_hz, f32.frame_count, len(f32.pwm_us)) == (400, 8, 32)


def test_reply_is_the_json_arducopter_parses(params: Params) -> None:
    """The formatted reply reads back as the same numbers json.dumps would write; a NaN goes out
    as 0 (ArduPilot would drop an invalid reply and resend forever)."""
    from sitl.app.ardupilot.protocol import reply

    args = (
        12.345,
        (0.1, -0.2, 1e-17),
        (0.0, -0.0, -9.80665),
        (1.0, 2.0, -3.5),
        (0.25, 0.5, -0.125),
        (0.7071067811865476, 0.0, 0.0, 0.7071067811865475),
    )
    raw = reply(*args, range_m=1.05)
    got = json.loads(raw)
    assert raw.startswith(b"\n{") and raw.endswith(b"}\n") and b" " not in raw
    assert got == {
        "timestamp": 12.345,
        "imu": {"gyro": [0.1, -0.2, 1e-17], "accel_body": [0.0, -0.0, -9.80665]},
        "position": [1.0, 2.0, -3.5],
        "velocity": [0.25, 0.5, -0.125],
        "quaternion": [0.7071067811865476, 0.0, 0.0, 0.7071067811865475],
        "rng_1": 1.05,
    }
    bad = json.loads(reply(1.0, (math.nan, 0.0, 0.0), *args[2:]))
    assert bad["imu"]["gyro"] == [0.0, 0.0, 0.0] and "rng_1" not in bad


def test_pwm_table_equals_the_curve(params: Params) -> None:
    curve = PwmCurve.from_parm(
        [Path(__file__).resolve().parents[2] / "params/ardupilot/dodeca_pav.parm"]
    )
    wmax = params.rotor.max_speed_rad_s
    table = curve.table(wmax)
    assert len(table) == 65536
    for pwm in (0, 999, 1000, 1150, 1151, 1500, 1950, 2000, 2001, 65535):
        assert table[pwm] == curve.speed_rad_s(float(pwm), wmax)


def test_a_logged_json_run_reruns_identical(tmp_path) -> None:
    """`run --autopilot ardupilot --log` keeps every servo frame and reply; `rerun` feeds the
    frames again and prints identical; a changed mass shows as a difference."""
    import re

    log = tmp_path / "json.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.app.cli", "run", "--autopilot", "ardupilot",
         "-I", str(INSTANCE + 2), "--log", str(log), "--duration", "3", "--fail", "1.5:4",
         "--wind", "6,90", "--turbulence", "5", "--out", "udp:127.0.0.1:9"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert "as ArduPilot's physics on udp:127.0.0.1:" in line, line
        port = int(re.search(r"udp:127\.0\.0\.1:(\d+)", line).group(1))  # type: ignore[union-attr]
        peer = Peer(port)
        peer.sock.settimeout(60.0)  # the first frame waits for the kernels to load
        n = 0
        while True:
            pwm = (2000 if n < 1200 else 1750,) * 12 + (1000,) * 4
            reply = peer.send(servo_datagram(1000, n, pwm), wait=60.0 if n == 0 else 10.0)
            if n == 500:
                assert peer.send(servo_datagram(1000, n, pwm)) == reply  # resent
                assert peer.send(b"junk", wait=0.3) is None  # bad, counted
            if reply is None or reply["timestamp"] >= 3.0:
                break
            n += 1
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    # 3000 new frames and one resent: one reply each
    assert "3001 frames, 3001 replies, 1 resent, 0 lost, 0 restarts, 1 bad" in out, out
    again = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "rerun", str(log)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert again.returncode == 0 and again.stdout.startswith("identical (3000 ticks"), again.stdout
    other = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "rerun", str(log), "--set", "vehicle.mass_kg=310"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert other.returncode == 1 and "first difference" in other.stdout, other.stdout


def test_sim_parameters_on_the_physics_side_port_are_applied_logged_and_rerun(tmp_path) -> None:
    """Our SIM_* parameters on the physics side's own MAVLink port (sysid 101 + N): read, set
    (a rotor stopped in flight), refused out of range with the value unchanged; the set is an
    input of the log, and rerun applies it at its tick: identical."""
    import re

    from tests.integration.conftest import make_client

    inst = INSTANCE + 3
    log = tmp_path / "sim.mcap"
    gcs = make_client()
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.app.cli", "run", "--autopilot", "ardupilot", "-I", str(inst),
         "--log", str(log), "--duration", "2.5", "--out", f"udp:127.0.0.1:{gcs.port.getsockname()[1]}"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        ports = [int(p) for p in re.findall(r"udp:127\.0\.0\.1:(\d+)", line)]
        assert ports[0] == 9002 + 10 * inst and ports[1] == 14555 + 10 * inst, line
        assert f"(sysid {101 + inst})" in line, line
        peer = Peer(ports[0])
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=60)
        assert hb is not None and hb.get_srcSystem() == 101 + inst
        assert hb.type == 18 and hb.autopilot == 8  # ONBOARD_CONTROLLER, AUTOPILOT_INVALID
        gcs.target_system = 101 + inst
        sim_port = ("127.0.0.1", ports[1])
        gcs.port.sendto(
            gcs.mav.param_set_encode(101 + inst, 1, b"SIM_WIND_SPD", 500.0, 9).pack(gcs.mav),
            sim_port,
        )
        full = (2000,) * 12 + (1000,) * 4
        answers = []
        for n in range(2600):
            reply = peer.frame(n, full if n < 1000 else (1700,) * 12 + (1000,) * 4)
            if n == 1200:  # in flight: rotor 4 stops (SIM_MOT_FAIL bit 3, paper order)
                gcs.port.sendto(
                    gcs.mav.param_set_encode(101 + inst, 1, b"SIM_MOT_FAIL", 8.0, 6).pack(gcs.mav),
                    sim_port,
                )
            while (msg := gcs.recv_match(blocking=False)) is not None:
                if msg.get_type() in ("PARAM_VALUE", "STATUSTEXT"):
                    answers.append(msg)
            if reply["timestamp"] >= 2.5:
                break
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        gcs.close()
    assert proc.returncode == 0, out
    values = {(a.param_id, a.param_value) for a in answers if a.get_type() == "PARAM_VALUE"}
    assert ("SIM_WIND_SPD", 0.0) in values  # refused: unchanged
    assert ("SIM_MOT_FAIL", 8.0) in values  # accepted
    assert any("SIM_WIND_SPD" in a.text for a in answers if a.get_type() == "STATUSTEXT")
    again = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "rerun", str(log)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert again.returncode == 0 and again.stdout.startswith("identical ("), again.stdout
