"""Reading logs back: typed-input round trips, protobuf records, export, plot, info, bad files."""

from __future__ import annotations

import csv
import json
import math

import pytest
from test_recorder import fly  # tests/unit is on sys.path under pytest

from sitl import inputs as I
from sitl.app.cli import main
from sitl.log.codec import (
    DataclassProto,
    LogFormatError,
    decode_proto,
    input_from_dict,
    input_to_dict,
)
from sitl.log.reader import LogReadError, read_log
from sitl.log.recorder import McapRecorder
from sitl.physics.plant import FailureKind, PlantState, RotorFailure
from sitl.vehicle.facade import Vehicle

EVERY_INPUT = [
    None,
    I.PilotInput(roll=-0.25, pitch=0.1, yaw=1.0, throttle=0.123456789012345),
    I.Arm(force=True),
    I.Disarm(),
    I.SetMode(I.FlightMode.LOITER),
    I.Takeoff(12.5),
    I.GuidedTarget(pos_ned_m=(1.0, -2.0, -3.0000000000000004), yaw_rad=0.1),
    I.GuidedTarget(vel_ned_m_s=(0.5, 0.0, -0.1), yaw_rate_rad_s=-0.2),
    I.AttitudeTarget(q_body_to_ned=(1.0, 0.0, 0.0, 0.0), rates_frd_rad_s=None, thrust=0.55),
    I.Land(),
    I.ReturnToLaunch(),
    I.ChangeSpeed(7.0),
    I.SetHome(),
    I.SetHome((1.0, 2.0, 0.0)),
    I.UploadMission(
        (
            I.MissionItem(1, I.MissionCommand.NAV_TAKEOFF, (0.0, 0.0, -10.0)),
            I.MissionItem(
                2,
                I.MissionCommand.NAV_WAYPOINT,
                (50.0, 20.0, -10.0),
                param1=2.0,
                param2=1.5,
                autocontinue=False,
            ),
        )
    ),
    I.ClearMission(),
    I.StartMission(2),
    I.SetMissionCurrent(3),
    I.SetParam("SIM_MOT_FAIL", 1.0),
    I.GcsHeartbeat(254),
    I.CommandResult(I.Result.DENIED, "Arm: throttle not low"),
    RotorFailure(FailureKind.THRUST_LOSS, 0.25),
]


@pytest.mark.parametrize("item", EVERY_INPUT, ids=lambda x: type(x).__name__)
def test_every_typed_input_round_trips_through_json_exactly(item):
    text = json.dumps(input_to_dict(item))
    back = input_from_dict(json.loads(text))
    assert back == item and type(back) is type(item)


def test_non_finite_floats_round_trip_as_strings():
    info = I.ParamInfo("X", 1.0, min_value=-math.inf, max_value=math.inf)
    d = input_to_dict(info)
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert input_from_dict(d) == info


@pytest.mark.parametrize(
    "bad",
    [
        {"type": "os.system", "fields": {}},
        {"type": "sitl.inputs.NoSuchThing", "fields": {}},
        {"type": "sitl.inputs.Takeoff", "fields": {"alt_m": "high"}},
        {"type": "sitl.inputs.Takeoff", "fields": {"alt_m": "nan"}},
        {"type": "sitl.inputs.SetMode", "fields": {"mode": "HOVER"}},
        {"type": "sitl.inputs.Arm", "fields": {"force": True, "extra": 1}},
        {"fields": {}},
        "Arm",
    ],
)
def test_malformed_input_records_are_clear_errors(bad):
    with pytest.raises(LogFormatError):
        input_from_dict(bad)


def test_plant_state_round_trips_through_protobuf_bit_for_bit(params):
    from sitl import Plant, hover_trim

    trim = hover_trim(params)
    plant = Plant(params)
    plant.reset(
        (1.0, 2.0, -10.0),
        euler_rad=(0.1, -0.2, 3.0),
        motor_speed_rad_s=trim.speed_rad_s,
        motor_voltage_v=trim.voltage_v,
    )
    for _ in range(5):
        plant.step(trim.speed_rad_s)
    st = plant.state()
    codec = DataclassProto(PlantState)
    rec = decode_proto(codec.schema_data, codec.schema_name, codec.encode(st))
    for name in PlantState.__slots__:
        value = getattr(st, name)
        assert (tuple(rec[name]) if isinstance(value, tuple) else rec[name]) == value, name


@pytest.fixture(scope="module")
def log_path(tmp_path_factory, params):
    path = tmp_path_factory.mktemp("logread") / "run.mcap"
    vehicle = Vehicle(params, seed=2)
    rec = McapRecorder(path)
    rec.on_start(vehicle, ["dodeca-sitl"], 2)
    fly(vehicle, rec, 600)
    rec.on_close()
    return path


def test_export_writes_one_csv_per_channel_with_the_logs_row_counts(log_path, tmp_path, capsys):
    assert main(["export", str(log_path), "--csv", str(tmp_path / "csv")]) == 0
    log = read_log(log_path)
    for topic in log.topics():
        name = topic.strip("/").replace("/", ".") + ".csv"
        with open(tmp_path / "csv" / name, newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == log.count(topic), topic
    with open(tmp_path / "csv" / "vehicle.state.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    states = [r for _, r in log.decoded("/vehicle/state")]
    assert [float(r["battery_v"]) for r in rows] == [s["battery_v"] for s in states]  # repr: exact
    assert float(rows[-1]["log_time_s"]) == pytest.approx(0.6)


def test_plot_writes_the_expected_pngs(log_path, tmp_path, capsys):
    assert main(["plot", str(log_path), "-o", str(tmp_path / "png")]) == 0
    names = sorted(p.name for p in (tmp_path / "png").iterdir())
    assert names == sorted(
        [
            "attitude.png",
            "position_velocity.png",
            "altitude.png",
            "rotors.png",
            "battery.png",
            "timeline.png",
        ]
    )
    for p in (tmp_path / "png").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_info_prints_channels_counts_duration_and_a_flight_summary(log_path, capsys):
    assert main(["info", str(log_path)]) == 0
    out = capsys.readouterr().out
    assert "duration 0.600 s" in out
    assert "/vehicle/state" in out and "     31 " in out  # 0.6 s at 50 Hz, and tick 0
    assert "maximum altitude" in out and "complete" in out


def test_a_file_that_is_not_a_log_is_a_clear_error(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogReadError, match="not an MCAP file"):
        read_log(junk)
    assert main(["info", str(junk)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert main(["info", str(tmp_path / "missing.mcap")]) == 2
    assert main(["rerun", str(junk)]) == 2


def test_bad_command_options_are_one_line_errors(log_path, tmp_path, capsys):
    assert main(["replay", str(log_path), "--out", "tcp:1.2.3.4"]) == 2
    assert main(["replay", str(log_path), "--speed", "nan"]) == 2
    assert main(["rerun", str(log_path), "--set", "vehicle.no_such_key=1"]) == 2
    blocker = tmp_path / "f"
    blocker.write_text("")
    assert main(["export", str(log_path), "--csv", str(blocker / "x")]) == 2
    err = capsys.readouterr().err
    assert "udp:HOST:PORT" in err and "positive number" in err and "no_such_key" in err


def test_mavlink_records_hold_raw_frame_header_peer_and_decoded_fields():
    from pymavlink.dialects.v20 import all as mavlink

    from sitl.log.codec import MavlinkProto

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for msg in (
        mav.attitude_encode(1234, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03),
        mav.param_value_encode(b"SIM_WIND_SPD", 1.5, 9, 100, 3),
        mav.statustext_encode(4, b"Mode LAND"),
        mav.gps_raw_int_encode(123456789012, 3, -353632610, 1491652300, 584000, 100, 100, 0, 0, 10),
        mav.rc_channels_override_encode(1, 1, *([1500] * 8)),
    ):
        raw = msg.pack(mav)
        back = mav.parse_char(raw)
        codec = MavlinkProto(back)
        fast = decode_proto(
            codec.schema_data,
            codec.schema_name,
            codec.encode("in", ("127.0.0.1", 14550), raw, back),
        )
        ref = decode_proto(
            codec.schema_data,
            codec.schema_name,
            codec.encode_reference("in", ("127.0.0.1", 14550), raw, back),
        )
        assert fast == ref
        assert (
            fast["raw"] == raw and fast["peer"] == "127.0.0.1:14550" and fast["direction"] == "in"
        )
        assert (fast["msgid"], fast["sysid"], fast["compid"]) == (back.get_msgId(), 1, 1)
        for name in back.fieldnames:
            want = getattr(back, name)
            got = fast["fields"][name]
            if isinstance(want, float):
                assert got == pytest.approx(want, rel=1e-7), name  # float32 on the wire
            else:
                assert got == (list(want) if isinstance(want, (list, bytes)) else want), name


def test_fast_encoders_write_the_protobuf_runtimes_bytes(params):
    from sitl.inputs import PilotInput
    from sitl.vehicle.facade import Vehicle

    vehicle = Vehicle(params, seed=1)
    vehicle.set_pilot(PilotInput(roll=0.3, throttle=0.5))
    for _ in range(50):
        vehicle.step()
    telem = vehicle.telemetry()
    for codec, obj in (
        (DataclassProto(PlantState), telem.plant),
        (DataclassProto(type(telem), "Autopilot", exclude=frozenset({"plant"})), telem),
    ):
        assert codec.encode(obj) == codec.encode_reference(obj)
