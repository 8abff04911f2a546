"""Peers, retransmissions, home and saved parameters, over loopback UDP."""

from __future__ import annotations

import math
import struct
import time

import pytest
from conftest import make_client
from pymavlink import mavutil

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink


def _heartbeat(conn):
    return conn.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def test_a_peer_that_sends_gets_telemetry_until_it_falls_silent(start_sim):
    s = start_sim("--peer-timeout", "1", speed="2")
    gcs = make_client()  # not an --out address: it must send first
    try:
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None
        s.send(_heartbeat(gcs), gcs)
        hb = s.recv("HEARTBEAT", conn=gcs, timeout=10)
        assert hb.type == M.MAV_TYPE_DODECAROTOR
        ack = s.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, conn=gcs)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 255
        # silent now: dropped after about a second of wall time; the --out client still gets telemetry
        deadline = time.monotonic() + 30
        quiet_since = time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < 2.0:
            if gcs.recv_match(blocking=True, timeout=0.2) is not None:
                quiet_since = time.monotonic()
        assert time.monotonic() - quiet_since >= 2.0, "the silent peer was never dropped"
        s.recv("HEARTBEAT")
    finally:
        gcs.close()


@pytest.fixture(scope="module")
def msim(start_module_sim):
    return start_module_sim()


def test_retransmission_is_handled_once(msim):
    sim = msim
    before = sim.recv("SYS_STATUS").errors_comm
    a = sim.command(M.MAV_CMD_DO_SET_MODE, 1, math.nan)
    b = sim.command(
        M.MAV_CMD_DO_SET_MODE, 1, math.nan, confirmation=1
    )  # the same command, retransmitted
    assert a.result == b.result == M.MAV_RESULT_DENIED
    sim.recv("SYS_STATUS", lambda m: m.errors_comm > before)
    first = sim.recv("ATTITUDE").time_boot_ms
    sim.recv(
        "ATTITUDE", lambda m: m.time_boot_ms > first + 1000
    )  # a sim second later, nothing more counted
    assert sim.recv("SYS_STATUS").errors_comm == before + 1  # handled (and counted) once
    c = sim.command(
        M.MAV_CMD_DO_SET_MODE, 1, math.nan
    )  # a new command (confirmation 0) is handled again
    assert c.result == M.MAV_RESULT_DENIED
    assert sim.recv("SYS_STATUS", lambda m: m.errors_comm == before + 2)


def test_set_home_moves_home_position(msim):
    sim = msim
    sim.set_ekf_type(10)  # 5 m below the new home to 5 cm: the truth (the estimate: ~7 cm off)
    try:
        _set_home_moves_home_position(sim)
    finally:
        sim.set_ekf_type(3)


def _set_home_moves_home_position(sim) -> None:
    home = sim.recv("HOME_POSITION")
    lat = home.latitude * 1e-7 + 0.001  # about 111 m north
    ack = sim.command(
        M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, home.longitude * 1e-7, home.altitude * 1e-3 + 5
    )
    assert ack.result == M.MAV_RESULT_ACCEPTED
    moved = sim.recv("HOME_POSITION", lambda m: m.latitude != home.latitude)
    lat32 = struct.unpack("<f", struct.pack("<f", lat))[
        0
    ]  # COMMAND_LONG carries float32: ~0.4 m here
    assert abs(moved.latitude - round(lat32 * 1e7)) <= 1
    assert abs(moved.x - 111.0) < 1.0 and abs(moved.z + 5.0) < 0.01
    pos = sim.recv("GLOBAL_POSITION_INT", lambda m: m.time_boot_ms > moved.time_usec // 1000)
    assert abs(pos.relative_alt + 5000) < 50  # the vehicle is 5 m below the new home
    # COMMAND_INT, relative altitude frame, back to where it was
    ack = sim.command_int(
        M.MAV_CMD_DO_SET_HOME,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        (0, 0, 0, 0),
        home.latitude,
        home.longitude,
        -5.0,
    )
    assert ack.result == M.MAV_RESULT_ACCEPTED
    back = sim.recv("HOME_POSITION", lambda m: m.latitude == home.latitude)
    assert abs(back.altitude - home.altitude) <= 10


def test_save_params_round_trip(start_sim, tmp_path):
    path = tmp_path / "saved.toml"
    s = start_sim("--save-params", str(path))
    s.send(s.mav.mav.param_set_encode(1, 1, b"SR_GPS_RAW", 2.0, M.MAV_PARAM_TYPE_REAL32))
    assert s.recv("PARAM_VALUE", lambda m: m.param_id == "SR_GPS_RAW").param_value == 2.0
    code, _ = s.stop()
    assert code == 0
    assert "SR_GPS_RAW = 2.0" in path.read_text()
    s2 = start_sim("--save-params", str(path))
    s2.send(s2.mav.mav.param_request_read_encode(1, 1, b"SR_GPS_RAW", -1))
    assert s2.recv("PARAM_VALUE", lambda m: m.param_id == "SR_GPS_RAW").param_value == 2.0
    a = s2.recv("GPS_RAW_INT")
    b = s2.recv("GPS_RAW_INT")
    assert b.time_usec - a.time_usec == 500_000


@pytest.mark.parametrize(
    "args, needle",
    [
        (("--speed", "fast"), "--speed"),
        (("--out", "tcp:1.2.3.4:5"), "--out"),
        (("--home", "1,2,3"), "--home"),
        (("--home", "91,0,0,0"), "--home"),
        (("--sysid", "0"), "--sysid"),
        (("--duration", "nan"), "--duration"),
        (("--listen", "127.0.0.1:99999"), "--listen"),
        (("--peer-timeout", "-1"), "--peer-timeout"),
    ],
)
def test_bad_options_are_one_line_errors(args, needle, capsys):
    from sitl.app.cli import main

    assert main(["run", "--no-log", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_no_subcommand_runs_the_simulator_with_home(capsys):
    """`dodeca-sitl` alone is `dodeca-sitl run`; --home sets where GLOBAL_POSITION_INT and HOME_POSITION are.

    (Its heading reaches the vehicle as params.home.heading_deg; the vehicle does not use it yet.)"""
    from sitl.app.cli import main

    client = make_client()
    try:
        port = client.port.getsockname()[1]
        args = ["--no-log", "--speed", "max", "--duration", "1", "--listen", "127.0.0.1:0"]
        args += ["--out", f"udp:127.0.0.1:{port}", "--home", "47.25,8.5,500,90"]
        assert main(args) == 0
        out = capsys.readouterr().out
        assert "listening on udp:127.0.0.1:" in out and "stopped after 1.000 simulated s" in out
        home = client.recv_match(type="HOME_POSITION", blocking=True, timeout=5)
        assert (home.latitude, home.longitude, home.altitude) == (472_500_000, 85_000_000, 500_000)
        pos = client.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5)
        assert abs(pos.lat - 472_500_000) < 10 and abs(pos.alt - 500_000) < 100
    finally:
        client.close()
