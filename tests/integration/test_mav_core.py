"""The runner and the core protocols over real loopback UDP, with pymavlink as the client."""

from __future__ import annotations

import math
import signal
import struct
from collections import Counter

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration
M = mavutil.mavlink


@pytest.fixture(scope="module")
def shared(start_module_sim):
    """One simulator for the tests that change nothing another test looks at (speed 10: streams in sim time)."""
    return start_module_sim("--peer-timeout", "300", speed="10")


@pytest.fixture
def csim(shared):
    """The shared simulator through a fresh client of this test's own."""
    view = shared.with_new_client()
    yield view
    view.close()


def test_heartbeat_identity(csim):
    hb = csim.recv("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1
    assert hb.type == M.MAV_TYPE_DODECAROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert (
        hb.base_mode & (M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        == 80
    )
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status in (M.MAV_STATE_STANDBY, M.MAV_STATE_BOOT)
    assert hb.mavlink_version == 3
    assert hb.get_header().mlen == 9 and csim.mav.WIRE_PROTOCOL_VERSION == "2.0"
    assert csim.mav.flightmode in (
        "STABILIZE",
        "GUIDED",
        "LOITER",
        "ALT_HOLD",
        "LAND",
    )  # pymavlink decodes ACM modes


def test_mav_type_and_sysid_options(start_sim):
    s = start_sim("--mav-type", "hexarotor", "--sysid", "7")
    hb = s.recv("HEARTBEAT", lambda m: m.get_srcSystem() == 7)
    assert hb.type == M.MAV_TYPE_HEXAROTOR
    ack = s.recv("SYS_STATUS")  # streams come from sysid 7 too
    assert ack.get_srcSystem() == 7


def test_streams_at_their_rates_in_sim_time(csim):
    """Each default stream within 10 % of its rate, counted against ATTITUDE's sim-time stamps."""
    s = csim
    rates = {
        "ATTITUDE": 25,
        "ATTITUDE_QUATERNION": 25,
        "LOCAL_POSITION_NED": 10,
        "GLOBAL_POSITION_INT": 10,
        "GPS_RAW_INT": 5,
        "VFR_HUD": 4,
        "SYS_STATUS": 2,
        "BATTERY_STATUS": 1,
        "HOME_POSITION": 1,
        "EXTENDED_SYS_STATE": 1,
        "SERVO_OUTPUT_RAW": 4,
        "RC_CHANNELS": 2,
        "ESC_TELEMETRY_1_TO_4": 2,
        "ESC_TELEMETRY_5_TO_8": 2,
        "ESC_TELEMETRY_9_TO_12": 2,
        "SYSTEM_TIME": 1,
        "MISSION_CURRENT": 1,
        "HEARTBEAT": 1,
    }
    t0 = s.recv("ATTITUDE").time_boot_ms + 500  # skip the first half second (start-up burst)
    window_ms = 20_000
    counts: Counter[str] = Counter()
    now = 0
    while now < t0 + window_ms:
        msg = s.recv(list(rates), timeout=20)
        if msg.get_type() == "ATTITUDE":
            now = msg.time_boot_ms
        if t0 <= now < t0 + window_ms and msg.get_srcSystem() == 1:
            counts[msg.get_type()] += 1
    for name, hz in rates.items():
        expected = hz * window_ms / 1000
        assert abs(counts[name] - expected) <= 0.1 * expected, (name, counts[name], expected)


def test_sys_status_and_battery_field_limits(csim):
    csim.set_ekf_type(
        10
    )  # "landed at home" within 20 degE7: the truth (the estimate is ~0.5 m off)
    try:
        _sys_status_and_battery_fields(csim)
    finally:
        csim.set_ekf_type(3)


def _sys_status_and_battery_fields(csim) -> None:
    st = csim.recv("SYS_STATUS")
    sensors = (
        M.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    )
    sensors |= M.MAV_SYS_STATUS_SENSOR_GPS
    assert st.onboard_control_sensors_present & sensors == sensors
    assert st.onboard_control_sensors_health & sensors == sensors
    assert st.voltage_battery == 65535  # a 24S pack does not fit uint16 millivolts: "not sent"
    bat = csim.recv("BATTERY_STATUS")
    assert bat.voltages[0] == 65534
    assert 79_000 <= 65534 + bat.voltages[1] <= 100_800
    assert all(v == 65535 for v in bat.voltages[2:])
    gps = csim.recv("GPS_RAW_INT")
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX
    home = csim.recv("HOME_POSITION")
    glob = csim.recv("GLOBAL_POSITION_INT")
    assert (
        abs(glob.lat - home.latitude) < 20 and abs(glob.lon - home.longitude) < 20
    )  # landed at home
    assert abs(glob.relative_alt) < 100


def test_set_message_interval_is_per_peer(csim, shared):
    s = csim
    other_view = shared.with_new_client()
    other = other_view.mav
    ack = s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 200_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ack = s.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    mi = s.recv("MESSAGE_INTERVAL", lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE)
    assert mi.interval_us == 200_000
    # the requester now gets 5 Hz, the other client still 25 Hz (stamps are sim time)
    for conn, period_ms in ((s.mav, 200), (other, 40)):
        s.recv("ATTITUDE", conn=conn)
        a = s.recv("ATTITUDE", conn=conn)
        b = s.recv("ATTITUDE", conn=conn)
        assert b.time_boot_ms - a.time_boot_ms == period_ms
    # -1 stops it; 0 restores the default
    assert (
        s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1).result
        == M.MAV_RESULT_ACCEPTED
    )
    s.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert (
        s.recv("MESSAGE_INTERVAL", lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE).interval_us
        == -1
    )
    assert (
        s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0).result
        == M.MAV_RESULT_ACCEPTED
    )
    s.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert (
        s.recv("MESSAGE_INTERVAL", lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE).interval_us
        == 40_000
    )
    # bad requests are denied and change nothing
    for p1, p2 in (
        (M.MAVLINK_MSG_ID_ATTITUDE, math.nan),
        (math.nan, 100_000),
        (M.MAVLINK_MSG_ID_ATTITUDE, 10),
        (99_999, 100_000),
        (1e12, 100_000),
    ):
        assert s.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, p1, p2).result == M.MAV_RESULT_DENIED, (
            p1,
            p2,
        )
    other_view.close()


def test_request_data_stream_group(csim):
    csim.send(csim.mav.mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_EXTRA1, 2, 1))
    csim.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert (
        csim.recv(
            "MESSAGE_INTERVAL", lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE
        ).interval_us
        == 500_000
    )


def _download(csim):
    csim.send(csim.mav.mav.param_request_list_encode(1, 1))
    first = csim.recv("PARAM_VALUE")
    got = {first.param_index: first}
    while len(got) < first.param_count:
        m = csim.recv("PARAM_VALUE", timeout=20)
        assert m.param_count == first.param_count
        got[m.param_index] = m
    return got


def test_full_parameter_download_and_read(csim):
    got = _download(csim)
    n = next(iter(got.values())).param_count
    assert sorted(got) == list(range(n))
    names = {m.param_id: m for m in got.values()}
    assert len(names) == n and all(len(name) <= 16 for name in names)
    assert names["SR_ATTITUDE"].param_value == 25.0
    # by name and by index
    csim.send(csim.mav.mav.param_request_read_encode(1, 1, b"SR_GPS_RAW", -1))
    m = csim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_GPS_RAW")
    assert m.param_value == 5.0
    idx = names["SR_VFR_HUD"].param_index
    csim.send(csim.mav.mav.param_request_read_encode(1, 1, b"", idx))
    assert csim.recv("PARAM_VALUE", lambda m: m.param_index == idx).param_id == "SR_VFR_HUD"


def test_param_set_accepts_and_refuses(sim):
    def param_set(name, value):
        sim.send(sim.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))

    param_set("SR_ATTITUDE", 10.0)
    assert sim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_ATTITUDE").param_value == 10.0
    a = sim.recv("ATTITUDE")
    b = sim.recv("ATTITUDE", lambda m: m.time_boot_ms > a.time_boot_ms)
    assert b.time_boot_ms - a.time_boot_ms == 100  # the new default rate is in effect
    for bad in (math.nan, math.inf, 1000.0, -1.0):
        param_set("SR_ATTITUDE", bad)
        echo = sim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_ATTITUDE")
        assert echo.param_value == 10.0  # the unchanged value
        text = sim.recv("STATUSTEXT", lambda m: "SR_ATTITUDE" in m.text)
        assert text.severity <= M.MAV_SEVERITY_WARNING
    param_set("NO_SUCH_PARAM", 1.0)
    assert "NO_SUCH_PARAM" in sim.recv("STATUSTEXT", lambda m: "NO_SUCH_PARAM" in m.text).text
    sim.send(sim.mav.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
    assert sim.poll("PARAM_VALUE", lambda m: m.param_id == "NO_SUCH_PARAM", timeout=1.0) is None


def test_unknown_and_bad_commands(csim):
    assert csim.command(31999, 1).result == M.MAV_RESULT_UNSUPPORTED
    for p1, p2 in (
        (math.nan, math.nan),
        (1, 1e9),
        (1, 7),
        (1, 4.5),
        (0, 4),
    ):  # NaN, unknown, fractional, no custom flag
        assert csim.command(M.MAV_CMD_DO_SET_MODE, p1, p2).result == M.MAV_RESULT_DENIED, (p1, p2)
    assert csim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan).result == M.MAV_RESULT_DENIED
    assert csim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 3).result == M.MAV_RESULT_DENIED
    assert (
        csim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan).result
        == M.MAV_RESULT_DENIED
    )
    assert csim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, -5).result == M.MAV_RESULT_DENIED
    assert (
        csim.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.nan, math.nan, 10).result
        == M.MAV_RESULT_DENIED
    )
    assert csim.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 91, 0, 10).result == M.MAV_RESULT_DENIED
    assert csim.command(M.MAV_CMD_DO_SET_STANDARD_MODE, 99).result == M.MAV_RESULT_DENIED
    assert csim.recv("HEARTBEAT").custom_mode == 0  # nothing acted on
    st = csim.recv("SYS_STATUS", lambda m: m.errors_comm >= 10)
    assert st.errors_comm >= 10  # every refusal counted


def test_requested_messages(csim):
    ack = csim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = csim.recv("AUTOPILOT_VERSION")
    for cap in (
        M.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        M.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
        M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
    ):
        assert av.capabilities & cap, cap
    assert not av.capabilities & M.MAV_PROTOCOL_CAPABILITY_FTP
    assert csim.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == M.MAV_RESULT_ACCEPTED
    csim.recv("AUTOPILOT_VERSION")
    assert csim.command(M.MAV_CMD_GET_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
    csim.recv("HOME_POSITION")
    # the standard modes protocol, as QGroundControl's generic plugin asks for it
    assert (
        csim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AVAILABLE_MODES, 0).result
        == M.MAV_RESULT_ACCEPTED
    )
    modes = {}
    while len(modes) < 7:
        m = csim.recv("AVAILABLE_MODES")
        modes[m.mode_index] = m
    assert {m.mode_name: m.custom_mode for m in modes.values()} == {
        "STABILIZE": 0,
        "ALT_HOLD": 2,
        "AUTO": 3,
        "GUIDED": 4,
        "LOITER": 5,
        "RTL": 6,
        "LAND": 9,
    }
    assert all(m.number_modes == 7 for m in modes.values())
    assert modes[7].standard_mode == M.MAV_STANDARD_MODE_LAND
    csim.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AVAILABLE_MODES, 2)
    assert csim.recv("AVAILABLE_MODES").mode_name == "ALT_HOLD"
    cm = csim.recv("CURRENT_MODE")
    assert cm.custom_mode == csim.recv("HEARTBEAT").custom_mode
    assert csim.command(M.MAV_CMD_REQUEST_MESSAGE, 99_999).result == M.MAV_RESULT_UNSUPPORTED


def test_ftp_nak_timesync_and_garbage(csim):
    # MAVProxy / QGroundControl open @PARAM/param.pck first: a NAK FileNotFound at once
    path = b"@PARAM/param.pck?withdefaults=1"
    payload = bytes([7, 0, 0, 4, len(path), 0, 0, 0, 0, 0, 0, 0]) + path
    csim.send(csim.mav.mav.file_transfer_protocol_encode(0, 1, 1, list(payload.ljust(251, b"\0"))))
    ftp = csim.recv("FILE_TRANSFER_PROTOCOL")
    p = bytes(ftp.payload)
    assert int.from_bytes(p[0:2], "little") == 8 and p[3] == 129 and p[5] == 4 and p[12] == 10
    csim.send(csim.mav.mav.timesync_encode(0, 123456789))
    ts = csim.recv("TIMESYNC", lambda m: m.ts1 == 123456789)
    later = csim.recv("ATTITUDE")
    assert ts.tc1 % 1000 == 0 and 0 <= ts.tc1 // 1_000_000 <= later.time_boot_ms  # csim time, in ns
    # garbage and a frame with a bad CRC are counted, and the loop goes on
    before = csim.recv("SYS_STATUS").errors_comm
    csim.mav.port.sendto(b"\xfd\x09\x00\x00\x00\xff\xbe\x00\x00\x00" + b"\x00" * 11, csim.addr)
    csim.mav.port.sendto(b"not mavlink at all", csim.addr)
    st = csim.recv("SYS_STATUS", lambda m: m.errors_comm > before)
    assert st.errors_comm > before
    csim.recv("HEARTBEAT")


def test_duration_and_sigterm_stop_cleanly(start_sim):
    s = start_sim("--duration", "2")
    deadline_ok = s.proc.wait(timeout=60)
    assert deadline_ok == 0
    code, out = s.stop()
    assert code == 0 and "stopped after 2.000 simulated s" in out
    s2, s3 = start_sim(speed="1"), start_sim(speed="1")
    for s, sig in ((s2, signal.SIGTERM), (s3, signal.SIGINT)):
        s.recv("HEARTBEAT")
        code, out = s.stop(sig)
        assert code == 0 and "stopped after" in out, sig


def _crc_extra(name: str, fields: list[tuple[str, str, int]]) -> int:
    """MAVLink's CRC_EXTRA of a message definition (fields in wire order)."""
    crc = mavutil.mavlink.x25crc(f"{name} ".encode())
    for ftype, fname, n in fields:
        crc.accumulate(f"{ftype} {fname} ".encode())
        if n:
            crc.accumulate(bytes([n]))
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


def test_protocol_version_on_request(csim):
    """PROTOCOL_VERSION (#300) is unknown to pymavlink 2.4.50: check the frame by hand."""
    assert csim.command(M.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1).result == M.MAV_RESULT_ACCEPTED
    frame = bytes(csim.recv("UNKNOWN_300").data)
    assert frame[0] == 0xFD and frame[5:7] == b"\x01\x01"
    payload = frame[10 : 10 + frame[1]].ljust(22, b"\0")
    assert struct.unpack_from("<HHH", payload) == (200, 200, 200)
    extra = _crc_extra(
        "PROTOCOL_VERSION",
        [
            ("uint16_t", "version", 0),
            ("uint16_t", "min_version", 0),
            ("uint16_t", "max_version", 0),
            ("uint8_t", "spec_version_hash", 8),
            ("uint8_t", "library_version_hash", 8),
        ],
    )
    assert (
        _crc_extra(
            "HEARTBEAT",
            [
                ("uint32_t", "custom_mode", 0),
                ("uint8_t", "type", 0),
                ("uint8_t", "autopilot", 0),
                ("uint8_t", "base_mode", 0),
                ("uint8_t", "system_status", 0),
                ("uint8_t", "mavlink_version", 0),
            ],
        )
        == 50
    )
    crc = mavutil.mavlink.x25crc(frame[1 : 10 + frame[1]])
    crc.accumulate(bytes([extra]))
    assert frame[10 + frame[1] : 12 + frame[1]] == struct.pack("<H", crc.crc)
    assert csim.command(M.MAV_CMD_REQUEST_MESSAGE, 300).result == M.MAV_RESULT_ACCEPTED
    csim.recv("UNKNOWN_300")


def test_home_option_sets_position_and_heading(start_sim):
    s = start_sim("--home", "47.397742,8.545594,488,90")
    s.set_ekf_type(10)  # the heading to 1e-3 rad: the truth (the estimate's is within ~0.5 deg)
    home = s.recv("HOME_POSITION")
    assert (home.latitude, home.longitude) == (473977420, 85455940)
    assert home.altitude == 488000
    att = s.recv("ATTITUDE")
    assert abs(att.yaw - math.pi / 2) < 1e-3  # standing on the ground, nose east
    vfr = s.recv("VFR_HUD")
    assert vfr.heading == 90
