"""The live view's wall-time decimation, its stride, the scene's rotors, and that without
--foxglove nothing of the foxglove package is imported (sitl.app.live, docs/live.md)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from typing import Any

import pytest
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from sitl import load_params
from sitl.app.live import LiveView, WallGate, live_stride
from sitl.app.options import parse_foxglove
from sitl.errors import SitlError
from sitl.inputs import FlightMode
from sitl.log.scene import PathTrace, SceneModel, rotor_failed
from sitl.physics.plant import FailureKind, RotorFailure
from sitl.vehicle.facade import Vehicle


class Kept:
    """A Publisher that keeps what it is sent: (topic, log time ns, wall s, data)."""

    def __init__(self, clock: list[float], wanted: set[str] | None = None) -> None:
        self.clock = clock
        self.wanted_topics = wanted
        self.sent: list[tuple[str, int, float, bytes]] = []
        self.times: list[int] = []
        self.closed = False

    def channel(self, topic: str, schema_name: str, schema_data: bytes) -> Any:
        assert schema_data
        return topic

    def wanted(self, channel: Any) -> bool:
        return self.wanted_topics is None or channel in self.wanted_topics

    def send(self, channel: Any, data: bytes, time_ns: int) -> None:
        self.sent.append((channel, time_ns, self.clock[0], data))

    def set_time(self, time_ns: int) -> None:
        self.times.append(time_ns)

    def close(self) -> None:
        self.closed = True


def test_wall_gate_lets_through_at_most_rate_a_second():
    gate = WallGate(30.0)
    passed = [t / 1000 for t in range(3000) if gate.due(t / 1000)]  # a call every wall ms, 3 s
    assert 88 <= len(passed) <= 91  # 30 Hz at most; a call every ms: one every 34 ms
    assert min(b - a for a, b in zip(passed, passed[1:], strict=False)) >= 1 / 30 - 1e-12
    with pytest.raises(ValueError):
        WallGate(0.0)


def test_flat_out_the_view_sends_the_latest_sample_30_times_a_wall_second():
    """Sim time runs 100x faster than the wall clock: each channel still gets at most 30
    messages a wall second, each the sample of the tick at which it was sent."""
    vehicle = Vehicle(load_params())
    clock = [0.0]
    pub = Kept(clock)
    view = LiveView(pub, speed=None, clock=lambda: clock[0])
    view.on_start(vehicle, [], 0)
    stride = view.tick_stride
    assert stride == 100  # flat out: every 0.1 s of sim time, on the recorder's ticks
    sent_at: dict[int, int] = {}
    for _ in range(300):  # 30 s of sim time in 0.3 s of wall time: 1 ms of wall a stride
        vehicle.advance(stride)
        clock[0] += 0.001
        n = len(pub.sent)
        view.on_tick(vehicle)
        if len(pub.sent) > n:
            sent_at[vehicle.time_us * 1000] = vehicle.tick
    poses = [(t, w, d) for topic, t, w, d in pub.sent if topic == "/vehicle/pose"]
    assert 9 <= len(poses) <= 11  # 0.3 s of wall time at 30 Hz (and the one at start)
    for topic in ("/tf", "/scene", "/vehicle/state", "/autopilot", "/estimator", "/sensors"):
        assert sum(1 for s in pub.sent if s[0] == topic) == len(poses), topic
    walls = [w for _, w, _ in poses]
    assert min(b - a for a, b in zip(walls, walls[1:], strict=False)) >= 1 / 30 - 1e-9
    # the latest sample: stamped with the sim time of the tick at which it was sent
    for t, _, data in poses[1:]:
        assert t in sent_at
        pose = PoseInFrame.FromString(data)
        assert pose.timestamp.seconds * 10**9 + pose.timestamp.nanos == t
    assert pub.times == sorted(pub.times) and pub.times[-1] == poses[-1][0]
    assert sum(1 for s in pub.sent if s[0] == "/tf/rotors") <= 2  # once a wall second
    view.on_close()
    assert pub.closed


def test_nothing_is_encoded_for_a_channel_nobody_subscribed_to():
    vehicle = Vehicle(load_params())
    clock = [0.0]
    pub = Kept(clock, wanted={"/vehicle/pose"})
    view = LiveView(pub, speed=1.0, clock=lambda: clock[0])
    view.on_start(vehicle, [], 0)
    for _ in range(10):
        vehicle.advance(view.tick_stride)
        clock[0] += 0.05
        view.on_tick(vehicle)
    assert {s[0] for s in pub.sent} == {"/vehicle/pose"} and len(pub.sent) == 11


def test_stride_keeps_a_call_every_120th_of_a_wall_second():
    assert live_stride(None, 1000) == 100
    assert live_stride(1.0, 1000) == 5  # 5 ms of sim, 5 ms of wall
    assert live_stride(10.0, 1000) == 50
    assert live_stride(0.1, 1000) == 1
    assert live_stride(100.0, 400) == 40


def test_foxglove_option_takes_a_port_or_host_and_port():
    assert parse_foxglove("9000") == ("127.0.0.1", 9000)
    assert parse_foxglove("0.0.0.0:9001") == ("0.0.0.0", 9001)
    with pytest.raises(SitlError, match="--foxglove"):
        parse_foxglove("127.0.0.1:http")


def test_scene_colours_rotors_by_speed_and_marks_a_failed_one():
    params = load_params()
    model = SceneModel(params)
    top = params.rotor.max_speed_rad_s
    speeds = [0.0] + [top * 0.5] * 10 + [top]
    failures = [RotorFailure()] * 6 + [RotorFailure(FailureKind.STOPPED)] + [RotorFailure()] * 5
    failed = rotor_failed(failures, motors_failed=(3,))
    assert [i + 1 for i, f in enumerate(failed) if f] == [3, 7]
    upd = SceneUpdate.FromString(model.vehicle(5_000_000_000, speeds, failed))
    (e,) = upd.entities
    assert (e.id, e.frame_id, e.frame_locked, e.timestamp.seconds) == ("vehicle", "body", True, 5)
    colours = [(round(c.color.r, 2), round(c.color.g, 2), round(c.color.b, 2)) for c in e.cylinders]
    assert colours[0] == (0.55, 0.55, 0.55)  # stopped: grey
    assert colours[2] == colours[6] == (0.95, 0.05, 0.05)  # failed: red
    assert colours[1] == (1.0, 1.0, 0.1) and colours[11] == (1.0, 0.45, 0.1)  # half, full
    assert sorted(t.text for t in e.texts) == ["rotor 3 failed", "rotor 7 failed"]
    hub = e.cylinders[6].pose.position  # rotor 7: the lower rotor of arm 1, at 30 degrees
    assert (hub.x, hub.y, hub.z) == pytest.approx((1.7 * 0.75**0.5, 0.85, -0.15))


def test_path_keeps_points_half_a_metre_apart_and_thins_itself():
    path = PathTrace(spacing_m=0.5, max_points=100)
    for i in range(1000):
        path.add((0.1 * i, 0.0, -10.0))  # 100 m in 0.1 m steps
    assert len(path.points) < 100 and path.points[0] == (0.0, 0.0, -10.0)
    assert path.points[-1][0] == pytest.approx(99.9, abs=1.1)
    assert path.take_changed() and not path.take_changed()


def test_without_foxglove_the_run_imports_nothing_of_it():
    code = (
        "import sys, argparse\n"
        "from sitl.app.commands import run\n"
        "from sitl.app.options import build_hooks\n"
        "import sitl.app.runner\n"
        "p = argparse.ArgumentParser(); run.add_arguments(p)\n"
        "args = p.parse_args(['--no-log'])\n"
        "assert build_hooks(args, 'x') == []\n"
        "print(sorted(m for m in sys.modules if m == 'foxglove' or m.startswith('foxglove.')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_run_parses_foxglove_with_and_without_a_value():
    from sitl.app.commands import run

    p = argparse.ArgumentParser()
    run.add_arguments(p)
    assert p.parse_args([]).foxglove is None
    assert p.parse_args(["--foxglove"]).foxglove == "127.0.0.1:8765"
    assert p.parse_args(["--foxglove", "9000"]).foxglove == "9000"


def test_the_layout_file_is_the_one_the_code_makes():
    from pathlib import Path

    from sitl.app.live import foxglove_layout

    path = Path(__file__).resolve().parents[2] / "docs" / "foxglove_layout.json"
    assert path.read_text() == foxglove_layout()  # regenerate: see docs/live.md
    text = path.read_text()
    for topic in ("/scene", "/vehicle/pose", "/vehicle/state", "/autopilot", "/log"):
        assert f'"{topic}' in text, topic


def test_the_log_holds_the_scene_once_a_second_and_at_a_failure(tmp_path, params):
    """The recorder's /scene (and /tf/rotors once): what the live view shows, in the log."""
    from mcap.reader import make_reader
    from pinned import on_truth

    from sitl.inputs import Arm, InjectMotorFailure, MotorFailureType, SetMode, Takeoff
    from sitl.log.recorder import McapRecorder

    vehicle = Vehicle(on_truth(params))
    rec = McapRecorder(tmp_path / "run.mcap")
    rec.on_start(vehicle, [], 0)
    script = {
        5: SetMode(FlightMode.GUIDED),
        10: Arm(),
        15: Takeoff(5.0),
        1500: InjectMotorFailure(MotorFailureType.OFF, (7,)),
    }
    for _ in range(2500):
        if (cmd := script.get(vehicle.tick)) is not None:
            rec.on_input(vehicle.tick, cmd, vehicle.handle(cmd))
        vehicle.step()
        rec.on_tick(vehicle)
        vehicle.drain_events()
    rec.on_close()
    with open(tmp_path / "run.mcap", "rb") as f:
        msgs = [(ch.topic, m) for _, ch, m in make_reader(f).iter_messages()]
    hubs = [m for topic, m in msgs if topic == "/tf/rotors"]
    assert len(hubs) == 1 and hubs[0].log_time == 0
    scenes = [
        (m.log_time, SceneUpdate.FromString(m.data)) for topic, m in msgs if topic == "/scene"
    ]
    # ticks 0, 1000, 2000, and the failure's: the first record after it (tick 1500 + a stride)
    times_ms = [t // 1_000_000 for t, _ in scenes]
    assert times_ms[:2] == [0, 1000] and times_ms[3] == 2000 and 1500 <= times_ms[2] <= 1600
    for _, upd in scenes:
        (veh,) = [e for e in upd.entities if e.id == "vehicle"]
        assert len(veh.cylinders) == 12 and {e.id for e in upd.entities} >= {"home"}
    last = scenes[-1][1]
    (veh,) = [e for e in last.entities if e.id == "vehicle"]
    assert [t.text for t in veh.texts] == ["rotor 7 failed"]
    assert (round(veh.cylinders[6].color.r, 2), round(veh.cylinders[6].color.g, 2)) == (0.95, 0.05)
    ids = [e.id for _, upd in scenes for e in upd.entities]
    assert "target" in ids and any(i.startswith("path_") for i in ids)  # climbing to 5 m
