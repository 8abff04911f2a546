"""The live view over the Foxglove WebSocket protocol (`run --foxglove`, docs/live.md): a client
speaking the protocol (advertise -> subscribe by channel id -> binary message data) receives
the pose in simulated time, the transforms and the 3D scene, decimated in wall time."""

from __future__ import annotations

import json
import socket
import struct
import time
from typing import Any

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from websockets.sync.client import connect

pytestmark = pytest.mark.integration

# The SDK's server speaks the v1 protocol under the name foxglove.sdk.v1 (0.30); older servers
# and clients call it foxglove.websocket.v1. Offered both, it picks the one it knows.
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
TOPICS = ("/vehicle/pose", "/tf", "/tf/rotors", "/scene", "/vehicle/state")
_GREY = (0.55, 0.55, 0.55)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _connect(port: int, deadline_s: float) -> Any:
    while True:
        try:
            return connect(
                f"ws://127.0.0.1:{port}",
                subprotocols=SUBPROTOCOLS,
                open_timeout=5,  # type: ignore[arg-type]
            )
        except OSError:
            if time.monotonic() > deadline_s:
                raise
            time.sleep(0.05)  # the server is bound before the start-up line: rarely reached


def _rgb(c: Any) -> tuple[float, float, float]:
    return (round(c.r, 2), round(c.g, 2), round(c.b, 2))


def test_a_foxglove_client_gets_pose_in_sim_time_transforms_and_scene(start_sim):
    port = _free_port()
    sim = start_sim("--foxglove", f"127.0.0.1:{port}", speed="10")
    assert f"live view on ws://127.0.0.1:{port}" in sim.output()
    with _connect(port, time.monotonic() + 10) as ws:
        channels: dict[int, str] = {}
        subs: dict[int, str] = {}
        got: dict[str, list[tuple[int, float, bytes]]] = {t: [] for t in TOPICS}
        clock_ns: list[int] = []
        armed = False
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            frame = ws.recv(timeout=5)
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    assert "time" in msg["capabilities"]
                elif msg["op"] == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch["topic"]
                        if ch["topic"] in TOPICS and ch["topic"] not in subs.values():
                            sub_id = len(subs) + 1
                            subs[sub_id] = ch["topic"]
                            new.append({"id": sub_id, "channelId": ch["id"]})
                    if new:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            op = frame[0]
            if op == 1:  # message data: subscription id, log time (ns), payload
                sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
                got[subs[sub_id]].append((log_ns, time.monotonic(), bytes(frame[13:])))
            elif op == 2:  # time: the server's clock
                clock_ns.append(struct.unpack_from("<Q", frame, 1)[0])
            if not armed and len(got["/vehicle/pose"]) >= 5:
                sim.arm()  # the rotors spin at idle: the scene colours them
                armed = True
            if armed and len(got["/vehicle/pose"]) >= 60 and len(got["/tf/rotors"]) >= 2:
                break

    assert set(channels.values()) >= set(TOPICS) | {"/log", "/autopilot", "/estimator"}
    poses = got["/vehicle/pose"]
    assert len(poses) >= 60, {t: len(v) for t, v in got.items()}
    times = [t for t, _, _ in poses]
    assert all(b > a for a, b in zip(times, times[1:], strict=False)), times  # advancing
    # simulated time: since the run's tick 0 (not the epoch), and at --speed 10 it runs ahead of
    # the wall clock the messages came by
    assert times[0] < 600e9
    sim_span_s = (times[-1] - times[0]) * 1e-9
    wall_span_s = poses[-1][1] - poses[0][1]
    assert 3.0 * wall_span_s < sim_span_s < 30.0 * wall_span_s, (sim_span_s, wall_span_s)
    # decimated in wall time: at most 30 a second (with slack for the socket's bunching; without
    # decimation the hook's 200 calls a wall second at --speed 10 would each send one)
    assert len(poses) <= 30.0 * wall_span_s + 15, (len(poses), wall_span_s)
    assert clock_ns and max(clock_ns) <= times[-1] + 1e9 and min(clock_ns) < 600e9
    pose = PoseInFrame.FromString(poses[-1][2])
    assert pose.frame_id == "ned"
    assert pose.timestamp.seconds * 10**9 + pose.timestamp.nanos == times[-1]
    assert abs(pose.pose.orientation.w) > 0.99  # standing level

    by_time = {t: PoseInFrame.FromString(d) for t, _, d in poses}
    log_ns, _, data = got["/tf"][-1]
    tf = FrameTransforms.FromString(data)
    pairs = [(t.parent_frame_id, t.child_frame_id) for t in tf.transforms]
    assert pairs == [("world", "ned"), ("ned", "body")]
    if log_ns in by_time:  # the same sample: the transform puts the body at the pose
        assert tf.transforms[1].translation.z == by_time[log_ns].pose.position.z

    hubs = FrameTransforms.FromString(got["/tf/rotors"][-1][2])
    assert [(t.parent_frame_id, t.child_frame_id) for t in hubs.transforms] == [
        ("body", f"rotor_{i}") for i in range(1, 13)
    ]
    assert hubs.transforms[0].translation.z < hubs.transforms[6].translation.z < 0  # upper above

    scenes = [SceneUpdate.FromString(d) for _, _, d in got["/scene"]]
    assert scenes
    ids = {e.id for s in scenes for e in s.entities}
    assert {"vehicle", "path", "home"} <= ids, ids
    vehicles = [e for s in scenes for e in s.entities if e.id == "vehicle"]
    assert all(e.frame_id == "body" and e.frame_locked for e in vehicles)
    assert all(len(e.cylinders) == 12 and not e.texts for e in vehicles)  # no rotor failed
    colours = [[_rgb(c.color) for c in e.cylinders] for e in vehicles]
    assert all(c == _GREY for c in colours[0])  # disarmed: stopped
    assert any(all(c != _GREY for c in rotors) for rotors in colours)  # armed: idle spin
    assert got["/vehicle/state"]
