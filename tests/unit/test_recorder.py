"""The MCAP recorder, driven in process the way the runner drives it, and its log read back."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from pinned import on_truth

from sitl.inputs import Arm, FlightMode, PilotInput, SetMode, SetParam, Takeoff
from sitl.log.reader import read_log
from sitl.log.recorder import McapRecorder, RecorderError, default_log_path
from sitl.vehicle.facade import Vehicle

SCRIPT = {
    5: [SetMode(FlightMode.GUIDED)],
    10: [Arm()],
    15: [Takeoff(5.0)],
    400: [SetParam("NO_SUCH_PARAM", 1.0)],
}


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about the log and fly from boot (pinned.py)."""
    return on_truth(params)


def fly(vehicle, rec, ticks, script=SCRIPT, pilot_every=50, seen=None):
    """What the runner does each tick: inputs (told to the hooks), step, on_tick, drain events."""
    for _ in range(ticks):
        t = vehicle.tick
        if pilot_every and t % pilot_every == 0:
            p = PilotInput(throttle=0.5, roll=0.01 * (t % 7))
            vehicle.set_pilot(p)
            rec.on_input(t, p, "manual_control")
        for cmd in script.get(t, []):
            rec.on_input(t, cmd, vehicle.handle(cmd))
        vehicle.step()
        rec.on_tick(vehicle)
        if seen is not None and vehicle.tick % rec_period(vehicle, rec) == 0:
            seen[vehicle.tick] = vehicle.telemetry()
        vehicle.drain_events()


def rec_period(vehicle, rec):
    return round(vehicle.params.rates.physics_hz / rec.log_rate_hz)


@pytest.fixture(scope="module")
def flown(tmp_path_factory, params):
    tmp_path = tmp_path_factory.mktemp("flown")
    vehicle = Vehicle(params, seed=7)
    rec = McapRecorder(tmp_path / "run.mcap")
    rec.on_start(vehicle, ["dodeca-sitl", "run", "--seed", "7"], 7)
    seen = {0: vehicle.telemetry()}
    fly(vehicle, rec, 1000, seen=seen)
    rec.on_close()
    return tmp_path / "run.mcap", vehicle, seen, rec


def test_log_holds_every_channel_with_counts_matching_the_rates(flown):
    path, vehicle, seen, rec = flown
    log = read_log(path)
    assert log.complete and log.truncated == ""
    for topic in ("/vehicle/state", "/vehicle/pose", "/tf", "/autopilot"):
        assert log.count(topic) == 1000 // 20 + 1, topic  # 50 Hz over 1 s, and tick 0
    assert log.count("/pilot") == 1000 // 50
    assert log.count("/inputs") == 4
    assert log.count("/parameters") >= 1
    assert log.count("/mode") >= 1
    # the plant's running digest (folded every tick) sampled at each multiple of the stride;
    # the compiled plant writes the samples itself, so on_tick is needed only every full digest
    assert (
        rec.tick_stride == 100
        and log.meta["tick_digest"] == "fold"
        and log.meta["tick_stride"] == "20"
    )
    assert sum(len(r["fold"]) for _, r in log.decoded("/digest")) == 8 * (1000 // 20 + 1)
    assert sorted(log.digests()) == list(range(0, 1001, 20))
    assert rec.error is None and rec.dropped == 0


def test_log_times_are_sim_time_in_order_and_publish_times_are_wall_time(flown):
    path, *_ = flown
    log = read_log(path)
    for topic in log.topics():
        times = [m.log_time_ns for m in log.messages(topic)]
        assert times == sorted(times), topic
    states = log.messages("/vehicle/state")
    assert [m.log_time_ns for m in states] == [k * 20_000_000 for k in range(51)]
    assert all(
        m.publish_time_ns > 1.6e18 for m in states
    )  # nanoseconds since the epoch, after 2020


def file_order(path):
    """(topic, log time ns) of every message, in file order, read with the non-seeking reader
    (what `mcap cat`, a streaming player or a killed run's reader sees); EndOfFile ends a file
    cut short."""
    topics, out = {}, []
    with open(path, "rb") as fh:
        try:
            for r in StreamReader(fh).records:
                if isinstance(r, Channel):
                    topics[r.id] = r.topic
                elif isinstance(r, Message):
                    out.append((topics[r.channel_id], r.log_time))
        except EndOfFile:
            pass
    return out


def test_the_file_read_front_to_back_never_goes_back_in_log_time(flown):
    path, _, _, rec = flown
    records = file_order(path)
    times = [t for _, t in records]
    assert times == sorted(times) and len(records) == sum(rec.counts.values())
    assert rec.late_records == 0


def test_states_read_back_equal_the_ones_the_api_reported(flown):
    path, vehicle, seen, _ = flown
    log = read_log(path)
    got = {m.log_time_ns // 1_000_000: rec for m, rec in log.decoded("/vehicle/state")}
    assert set(got) == set(seen)
    for tick, telem in seen.items():
        st = telem.plant
        rec = got[tick]
        for name in (
            "pos_ned_m",
            "vel_ned_m_s",
            "q_body_to_ned",
            "euler_rad",
            "rates_frd_rad_s",
            "accel_ned_m_s2",
            "motor_speed_rad_s",
            "motor_current_a",
            "rotor_thrust_n",
        ):
            assert tuple(rec[name]) == tuple(getattr(st, name)), (tick, name)  # bit for bit
        assert (rec["battery_v"], rec["battery_a"], rec["battery_soc"], rec["landed"]) == (
            st.battery_v,
            st.battery_a,
            st.battery_soc,
            st.landed,
        )
    autopilot = {m.log_time_ns // 1_000_000: rec for m, rec in log.decoded("/autopilot")}
    for tick, telem in seen.items():
        ap = autopilot[tick]
        assert tuple(ap["motor_cmd_rad_s"]) == tuple(telem.motor_cmd_rad_s)
        assert ap["mode"] == int(telem.mode) and ap["armed"] == telem.armed
        assert tuple(ap["attitude_target_rad"]) == tuple(telem.attitude_target_rad)
        target = ap["target_pos_ned_m"]  # NaN where the vehicle has no position target
        if telem.target_pos_ned_m is None:
            assert all(v != v for v in target), tick
        else:
            assert tuple(target) == tuple(telem.target_pos_ned_m), tick
    assert any(telem.target_pos_ned_m is not None for telem in seen.values())


def test_pose_and_transforms_put_the_vehicle_right_way_up_in_a_z_up_world(flown):
    path, *_ = flown
    log = read_log(path)
    _, tf = next(log.decoded("/tf"))
    world, body = tf["transforms"]
    assert (world["parent_frame_id"], world["child_frame_id"]) == ("world", "ned")
    assert (body["parent_frame_id"], body["child_frame_id"]) == ("ned", "body")
    # The ned frame is world (ENU) rotated 180 degrees about the north-east diagonal: down is -z.
    q = world["rotation"]
    assert (q["w"], q["z"]) == (0.0, 0.0) and q["x"] == pytest.approx(0.5**0.5) == q["y"]
    _, pose = next(log.decoded("/vehicle/pose"))
    assert pose["frame_id"] == "ned" and pose["pose"]["orientation"]["w"] == 1.0


def test_inputs_and_answers_are_recorded_typed(flown):
    path, *_ = flown
    log = read_log(path)
    fed = [(r.tick, r.item) for r in log.inputs() if not isinstance(r.item, PilotInput)]
    assert fed == [(t, c) for t, cmds in sorted(SCRIPT.items()) for c in cmds]
    answers = [rec["result"] for _, rec in log.decoded("/inputs")]
    assert answers[-1]["fields"]["result"] in ("UNSUPPORTED", "DENIED")  # an unknown parameter
    pilots = [rec for _, rec in log.decoded("/pilot")]
    assert pilots[1]["source"] == "manual_control" and pilots[1]["roll"] == 0.01 * (50 % 7)


def test_metadata_names_build_machine_parameters_seed_and_command_line(flown, params):
    path, *_ = flown
    log = read_log(path)
    meta = log.meta
    for key in ("version", "python", "numpy", "kernel", "cpu", "params", "seed", "argv"):
        assert meta[key], key
    assert meta["seed"] == "7"
    assert json.loads(meta["argv"]) == ["dodeca-sitl", "run", "--seed", "7"]
    assert json.loads(meta["params"])["vehicle"]["mass_kg"] == params.vehicle.mass_kg
    assert [a.name for a in log.attachments] == [Path(params.source).name]
    assert log.attachments[0].data == Path(params.source).read_bytes()


def test_file_has_summary_indexes_statistics_and_zstd_chunks(flown):
    path, *_ = flown
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count > 0
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    assert all(c.message_index_offsets for c in summary.chunk_indexes)
    # Every message index entry points at a message of its channel with its log time.
    import io
    import struct

    import zstandard
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, MessageIndex

    data = path.read_bytes()
    checked = 0
    for ci in summary.chunk_indexes:
        chunk = Chunk.read(
            ReadDataStream(
                io.BytesIO(
                    data[ci.chunk_start_offset + 9 : ci.chunk_start_offset + ci.chunk_length]
                )
            )
        )
        raw = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
        assert len(raw) == ci.uncompressed_size
        for cid, off in ci.message_index_offsets.items():
            (length,) = struct.unpack_from("<Q", data, off + 1)
            index = MessageIndex.read(ReadDataStream(io.BytesIO(data[off + 9 : off + 9 + length])))
            for log_time, offset in index.records:
                opcode, _, channel, _, t, _ = struct.unpack_from("<BQHIQQ", raw, offset)
                assert (opcode, channel, t) == (5, cid, log_time)
                checked += 1
    assert checked == summary.statistics.message_count


def test_every_tick_rate_on_request(tmp_path, params):
    vehicle = Vehicle(params, seed=1)
    rec = McapRecorder(tmp_path / "fast.mcap", log_rate_hz=params.rates.physics_hz)
    rec.on_start(vehicle, [], 1)
    fly(vehicle, rec, 100, script={})
    rec.on_close()
    assert read_log(tmp_path / "fast.mcap").count("/vehicle/state") == 101


def test_an_unflushed_file_reads_back_up_to_its_last_chunk(tmp_path, params):
    vehicle = Vehicle(params, seed=1)
    rec = McapRecorder(tmp_path / "live.mcap", flush_interval_s=0.0)  # a chunk every 16 ticks
    rec.on_start(vehicle, [], 1)
    fly(vehicle, rec, 320, script={})
    rec.sync()  # the writer thread has written every chunk handed to it
    shutil.copy(tmp_path / "live.mcap", tmp_path / "killed.mcap")  # what a SIGKILL leaves
    rec.on_close()
    log = read_log(tmp_path / "killed.mcap")
    assert not log.complete
    assert log.count("/vehicle/state") == 320 // 20 + 1
    n = 0
    with open(tmp_path / "killed.mcap", "rb") as fh:  # the mcap library itself reads it too
        with pytest.raises(EndOfFile):
            for record in StreamReader(fh).records:
                n += isinstance(record, Message)
    assert n == sum(log.count(t) for t in log.topics())


def test_log_that_cannot_be_written_is_a_clear_error_at_start(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RecorderError, match="cannot be written"):
        McapRecorder(blocker / "sub" / "run.mcap")
    with pytest.raises(RecorderError, match="cannot be written"):
        McapRecorder("/dev/full")
    with pytest.raises(RecorderError, match="log rate"):
        McapRecorder(tmp_path / "a.mcap", log_rate_hz=float("nan"))


def test_a_rate_that_does_not_divide_the_physics_rate_is_refused(tmp_path, params):
    rec = McapRecorder(tmp_path / "a.mcap", log_rate_hz=33.0)
    with pytest.raises(RecorderError, match="divides the physics rate"):
        rec.on_start(Vehicle(params), [], 0)
    assert not (tmp_path / "a.mcap").exists()


def test_default_log_path_is_utc_time_and_airframe(tmp_path):
    p = default_log_path(tmp_path / "logs", "dodeca pav/x")
    assert p.parent == tmp_path / "logs" and p.suffix == ".mcap"
    stamp, _, name = p.stem.partition("_")
    assert (
        stamp.endswith("Z") and len(stamp) == len("20261213T145000.123Z") and name == "dodeca_pav_x"
    )


_FAILING_DISK = r"""
import resource, signal, sys
from sitl import load_params
from sitl.log.recorder import McapRecorder
from sitl.vehicle.facade import Vehicle
sys.path.insert(0, sys.argv[2])
from pinned import on_truth
from test_recorder import fly
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a full disk: writes fail with EFBIG, no signal
rec = McapRecorder(sys.argv[1], flush_interval_s=0.0)
vehicle = Vehicle(on_truth(load_params()), seed=1)  # armed from boot: the truth (pinned.py)
rec.on_start(vehicle, [], 1)
seen = []
drain = vehicle.drain_events
vehicle.drain_events = lambda: seen.extend(drain()) or seen[len(seen):]
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))
fly(vehicle, rec, 3000)
rec.on_close()
print("ticks", vehicle.tick, "alt", -vehicle.telemetry().plant.pos_ned_m[2])
print("error", rec.error)
print("events", [(e.kind, e.text, int(e.severity)) for e in seen if e.kind == "log_failed"])
"""


def test_a_write_failure_in_flight_stops_the_log_not_the_vehicle(tmp_path):
    import subprocess
    import sys

    here = Path(__file__).resolve().parent
    proc = subprocess.run(
        [sys.executable, "-c", _FAILING_DISK, str(tmp_path / "full.mcap"), str(here)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=here.parents[1],
    )
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines())
    assert lines["ticks"].startswith("3000")  # the vehicle flew on: every tick stepped
    assert "write failed" in lines["error"] and "recording stopped" in lines["error"]
    assert "write failed" in proc.stderr  # reported once, through logging
    # and told to the pilot: an event the bridge sends as STATUSTEXT (severity ERROR = 3)
    assert lines["events"] == "[('log_failed', 'Log write failed: recording stopped', 3)]"
    log = read_log(tmp_path / "full.mcap")  # and what was written reads back
    assert not log.complete and log.count("/vehicle/state") > 10


def test_mavlink_messages_of_new_types_keep_their_times_and_order(tmp_path, params):
    # A type's codec is made at the next on_tick: the messages that waited keep their log time,
    # publish time and sequence, and nothing is lost when the run ends before that tick.
    from mavlink_bridge.wire import make_encoder

    enc = make_encoder(1, 1)
    vehicle = Vehicle(params, seed=1)
    rec = McapRecorder(tmp_path / "mav.mcap")
    rec.on_start(vehicle, [], 1)
    peer = ("127.0.0.1", 14550)
    sent = []
    for k in range(45):
        t = vehicle.time_us
        for msg in (
            enc.heartbeat_encode(2, 3, 0, 0, 4),
            enc.attitude_encode(t // 1000, 0.1 * k, 0.0, 0.0, 0.0, 0.0, 0.0),
            enc.statustext_encode(6, f"text {k}".encode()),
        ):
            raw = msg.pack(enc)
            rec.on_mavlink(t, "out", peer, raw, msg)
            sent.append((msg.get_type(), t, raw))
        vehicle.step()
        rec.on_tick(vehicle)
    rec.on_close()
    log = read_log(tmp_path / "mav.mcap")
    for name in ("HEARTBEAT", "ATTITUDE", "STATUSTEXT"):
        got = [(m.log_time_ns // 1000, r["raw"]) for m, r in log.decoded(f"/mavlink/out/{name}")]
        assert got == [(t, raw) for n, t, raw in sent if n == name], name
    att = [r["fields"]["roll"] for _, r in log.decoded("/mavlink/out/ATTITUDE")]
    assert att == [float(np_f32(0.1 * k)) for k in range(45)]
    seqs = sorted(
        (m.sequence, m.topic) for t in log.topics("/mavlink/out/") for m in log.messages(t)
    )
    assert [s for s, _ in seqs] == list(range(1, 3 * 45 + 1))
    assert [topic for _, topic in seqs[:3]] == [
        "/mavlink/out/HEARTBEAT",
        "/mavlink/out/ATTITUDE",
        "/mavlink/out/STATUSTEXT",
    ]
    assert log.count("/log") >= 45  # every STATUSTEXT, straight away


def np_f32(x):
    import struct

    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_the_writer_thread_writes_the_same_file_as_the_caller_would(tmp_path):
    import io

    from sitl.log.mcapfile import McapFileWriter

    def write(background):
        buf = io.BytesIO()
        w = McapFileWriter(buf, chunk_size=4096, background=background)
        w.start(library="test")
        sid = w.register_schema("s", "jsonschema", b"{}")
        chans = [w.register_channel(f"/c{k}", "json", sid) for k in range(3)]
        w.add_metadata("m", {"a": "1"})
        for i in range(2000):
            w.add_message(chans[i % 3], i * 1000, b'{"i":%d}' % i, 7, i)
            if i % 500 == 0:
                w.flush()
                w.add_attachment(1, i, f"a{i}", "text/plain", b"x" * i)
            if i == 1000:
                w.add_messages(i * 1000, 7, ((chans[0], b"{}"), (chans[1], b"[]")))
        w.finish()
        return buf.getvalue()

    same = write(False)
    assert write(True) == same
    (tmp_path / "w.mcap").write_bytes(same)
    with open(tmp_path / "w.mcap", "rb") as fh:  # the mcap library reads it, summary and all
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 2002 and summary.statistics.chunk_count > 10
        assert sum(1 for _ in reader.iter_messages()) == 2002


def test_the_recorded_state_and_autopilot_records_are_what_the_api_reports(tmp_path, params):
    """/vehicle/state and /autopilot hold, tick for tick, what the vehicle's API reports."""
    vehicle = Vehicle(params, seed=7)
    rec = McapRecorder(tmp_path / "ref.mcap")
    rec.on_start(vehicle, ["dodeca-sitl"], 7)
    seen = {0: vehicle.telemetry()}
    fly(vehicle, rec, 300, seen=seen)
    rec.on_close()
    log = read_log(tmp_path / "ref.mcap")
    states = {m.log_time_ns // 1_000_000: r for m, r in log.decoded("/vehicle/state")}
    autopilot_recs = {m.log_time_ns // 1_000_000: r for m, r in log.decoded("/autopilot")}
    assert set(states) == set(seen) == set(autopilot_recs)
    for tick, telem in seen.items():
        assert tuple(states[tick]["pos_ned_m"]) == telem.plant.pos_ned_m
        assert tuple(states[tick]["motor_speed_rad_s"]) == telem.plant.motor_speed_rad_s
        assert states[tick]["landed"] == telem.plant.landed
        ap = autopilot_recs[tick]
        assert tuple(ap["motor_cmd_rad_s"]) == telem.motor_cmd_rad_s
        assert ap["mode"] == int(telem.mode) and ap["armed"] == telem.armed
        assert tuple(ap["attitude_target_rad"]) == tuple(telem.attitude_target_rad)
        want = telem.target_pos_ned_m
        assert (
            all(v != v for v in ap["target_pos_ned_m"])
            if want is None
            else tuple(ap["target_pos_ned_m"]) == want
        )


def test_each_mode_change_is_one_mode_record_at_its_tick(tmp_path, params):
    # As the runner flies flat out: on_tick inside Vehicle.advance at its stride, the vehicle's
    # events drained only every 250 ticks; modes changed by command (between batches) and by a
    # battery failsafe (inside a batch, by the autopilot). The change at 1700 reaches the log's
    # on_event (at 1750) before the next on_tick (1800); the others come after one.
    vehicle = Vehicle(params, seed=5)
    path = tmp_path / "modes.mcap"
    rec = McapRecorder(path)
    rec.on_start(vehicle, ["test"], 5)
    every = ((rec.tick_stride, rec.on_tick),)
    script = {
        100: [SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0)],
        1500: [SetParam("SIM_BATT_SOC", 30.0)],  # below BATT_LOW_MAH, above BATT_CRT_MAH: RTL
        1700: [SetMode(FlightMode.GUIDED)],
        3000: [SetMode(FlightMode.LAND)],
    }
    changes = []  # (tick, mode name) of each change, from the vehicle's own events
    dt_us = params.rates.dt_us
    for t0 in range(0, 4000, 50):
        for cmd in script.get(t0, []):
            rec.on_input(t0, cmd, vehicle.handle(cmd))
        vehicle.advance(50, every)
        if vehicle.tick % 250 == 0:
            changes += [
                (e.time_us // dt_us, FlightMode(int(e.value)).name)
                for e in vehicle.drain_events()
                if e.kind == "mode"
            ]
    rec.on_close()
    assert [name for _, name in changes] == ["GUIDED", "RTL", "GUIDED", "LAND"]
    assert (1700, "GUIDED") in changes
    got = [(r["tick"], r["name"]) for _, r in read_log(path).decoded("/mode")]
    assert [name for _, name in got] == ["STABILIZE"] + [name for _, name in changes]
    period = rec_period(vehicle, rec)
    for (tick, _), (changed, _) in zip(got[1:], changes, strict=True):
        assert changed <= tick <= changed + period  # its own tick, or the first sample after
    assert (1700, "GUIDED") in got  # told by the event before a sample showed it: its own tick


def test_a_caller_that_skips_on_tick_loses_no_sample_and_still_reruns(tmp_path, params):
    # The plant writes the samples into the recorder's tap by itself; 30 s without one on_tick
    # fill it three times over. Every sample is there; the digests of the ticks at which the
    # control digest was never taken are left out, the others still rerun as identical.
    from sitl.app.commands.rerun import rerun_log

    vehicle = Vehicle(params, seed=2)
    path = tmp_path / "skipped.mcap"
    rec = McapRecorder(path)
    rec.on_start(vehicle, ["test"], 2)
    for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0)):
        rec.on_input(0, cmd, vehicle.handle(cmd))
    vehicle.advance(30_000)
    final = vehicle.telemetry().plant
    rec.on_close()
    assert rec.error is None and rec.dropped == 0
    log = read_log(path)
    states = list(log.decoded("/vehicle/state"))
    assert [m.log_time_ns // 20_000_000 for m, _ in states] == list(range(1501))
    assert states[-1][1]["pos_ned_m"] == list(final.pos_ned_m)
    times = [t for _, t in file_order(path)]
    assert times == sorted(times) and rec.late_records == 0
    ticks = sorted(log.digests())
    assert 0 in ticks and 30_000 in ticks  # taken at start and at close
    assert [t for t in ticks if 0 < t < 30_000] == [t for t in range(20, 30_000, 20) if t % 100]
    assert rerun_log(log).identical
