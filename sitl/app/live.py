"""The live view: `dodeca-sitl run --foxglove [HOST:]PORT` serves the run over the Foxglove
WebSocket protocol (the `foxglove` SDK's server), in simulated time, on the topics and schemas
of the MCAP log, so that one Foxglove layout (docs/foxglove_layout.json) serves both
(docs/live.md).

`LiveView` is a run hook (as the recorder is: `on_start`, `on_tick` at multiples of its
`tick_stride`, `on_close`). At most every 1/30 s of WALL time (`WallGate`), at an `on_tick`,
it sends the latest sample on each channel a client has subscribed to: `/vehicle/pose`
(`foxglove.PoseInFrame`), `/tf` (`foxglove.FrameTransforms`: world -> ned -> body),
`/vehicle/state`, `/autopilot`, `/estimator`, `/sensors` (the log's protobuf records) and
`/scene` (`foxglove.SceneUpdate`, `sitl.log.scene`: the airframe and its rotors coloured by
speed, with the path flown, the target and home about once a second); `/tf/rotors` (the twelve
hubs under `body`) once a second; `/log` (`foxglove.Log`) the vehicle's events. Every message's
log time is simulated time (ns since tick 0) and the server's clock is broadcast with it
(`broadcast_time`), so a client's clock is the simulator's. `--speed max` sends no more than
at `--speed 1`: 30 messages a second a channel, each the newest.

Off (no `--foxglove`), nothing here is imported: `sitl.app.options.build_hooks` imports this
module only for the option. The `foxglove` package is imported by `FoxglovePublisher` alone;
a `LiveView` takes any `Publisher` (the unit tests give it one that keeps what it is sent).
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from sitl.errors import SitlError
from sitl.log.codec import DataclassProto, file_descriptor_set
from sitl.log.nav_samples import (
    EstimateSample,
    SensorsSample,
    estimate_row,
    sample_from_row,
    sensors_row,
)
from sitl.log.scene import PathTrace, SceneModel, rotor_failed
from sitl.log.schema import _LOG_LEVEL
from sitl.log.state_samples import AutopilotSample, autopilot_sample
from sitl.vehicle.runhooks import NoHooks

log = logging.getLogger(__name__)

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
LIVE_RATE_HZ = 30.0  # at most this many messages a wall second a channel
SLOW_PERIOD_S = 1.0  # the path, target, home and hub transforms: about once a wall second
_EVENTS_KEPT = 64  # events waiting for the next send (the oldest dropped beyond)
_SQRT_HALF = 0.5**0.5


class WallGate:
    """Lets a send through at most `rate_hz` times a second of wall time (`clock`, seconds):
    `due(now)` is True when at least 1/rate_hz has passed since the last True."""

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate {rate_hz!r} Hz: expected > 0")
        self.period_s = 1.0 / rate_hz
        self._last = -float("inf")

    def due(self, now_s: float) -> bool:
        if now_s - self._last < self.period_s:
            return False
        self._last = now_s
        return True


class Publisher(Protocol):
    """Where the live view's messages go (`FoxglovePublisher`: a Foxglove WebSocket server)."""

    def channel(self, topic: str, schema_name: str, schema_data: bytes) -> Any:
        """A protobuf channel (`schema_data`: a serialized FileDescriptorSet)."""
        ...

    def wanted(self, channel: Any) -> bool:
        """A client has subscribed to it (nothing is encoded for a channel nobody reads)."""
        ...

    def send(self, channel: Any, data: bytes, time_ns: int) -> None: ...

    def set_time(self, time_ns: int) -> None:
        """The clients' clock: simulated time (ns)."""
        ...

    def close(self) -> None: ...


class FoxglovePublisher:
    """A Foxglove WebSocket server (`foxglove.start_server`, its own `Context`) on host:port,
    with the Time capability (its clock is simulated time)."""

    def __init__(self, host: str, port: int) -> None:
        import foxglove
        from foxglove.websocket import Capability

        self._foxglove = foxglove
        self._context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name="dodeca-sitl",
                host=host,
                port=port,
                capabilities=[Capability.Time],
                context=self._context,
            )
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise SitlError(f"--foxglove {host}:{port}: {exc}") from None
        self.host, self.port = host, int(self.server.port)

    def channel(self, topic: str, schema_name: str, schema_data: bytes) -> Any:
        fg = self._foxglove
        schema = fg.Schema(name=schema_name, encoding="protobuf", data=schema_data)
        return fg.Channel(topic, schema=schema, message_encoding="protobuf", context=self._context)

    def wanted(self, channel: Any) -> bool:
        return bool(channel.has_sinks())

    def send(self, channel: Any, data: bytes, time_ns: int) -> None:
        channel.log(data, log_time=time_ns)

    def set_time(self, time_ns: int) -> None:
        self.server.broadcast_time(time_ns)

    def close(self) -> None:
        self.server.stop()


def live_stride(speed: float | None, physics_hz: int) -> int:
    """Ticks between two `on_tick` calls: as many as keep a call at least every 1/120 s of wall
    time at `speed` (None: flat out), among the divisors of a tenth of a second of ticks (so the
    calls fall on the recorder's, and split no more of `Vehicle.advance`'s runs)."""
    tenth = max(1, physics_hz // 10)
    limit = tenth if speed is None else speed * physics_hz / (4.0 * LIVE_RATE_HZ)
    return max(d for d in range(1, tenth + 1) if tenth % d == 0 and (d <= limit or d == 1))


class LiveView(NoHooks):
    """The run hook of the live view (see the module docstring). `clock`: wall time (s)."""

    def __init__(
        self,
        publisher: Publisher,
        speed: float | None = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.publisher = publisher
        self.speed = speed
        self._clock = clock
        self._fast = WallGate(LIVE_RATE_HZ)
        self._slow = WallGate(1.0 / SLOW_PERIOD_S)
        self._events: deque[Any] = deque(maxlen=_EVENTS_KEPT)
        self._path = PathTrace(spacing_m=0.5, max_points=1000)
        self.tick_stride = 1  # set by on_start
        self.sent = 0  # messages handed to the publisher
        self._closed = False
        self._scene: SceneModel
        self._codecs: dict[str, DataclassProto] = {}
        self._ch: dict[str, Any] = {}

    # --- the hooks -----------------------------------------------------------------------------

    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        params = vehicle.params
        from sitl.physics.plant import PlantState

        self._scene = SceneModel(params)
        self._codecs = {
            "/vehicle/state": DataclassProto(PlantState, "VehicleState"),
            "/autopilot": DataclassProto(AutopilotSample),
            "/estimator": DataclassProto(EstimateSample),
            "/sensors": DataclassProto(SensorsSample),
        }
        pub = self.publisher
        well_known: Sequence[tuple[str, Any]] = (
            ("/vehicle/pose", PoseInFrame),
            ("/tf", FrameTransforms),
            ("/tf/rotors", FrameTransforms),
            ("/scene", SceneUpdate),
            ("/log", Log),
        )
        for topic, cls in well_known:
            self._ch[topic] = pub.channel(
                topic, cls.DESCRIPTOR.full_name, file_descriptor_set(cls.DESCRIPTOR)
            )
        for topic, codec in self._codecs.items():
            self._ch[topic] = pub.channel(topic, codec.schema_name, codec.schema_data)
        self.tick_stride = live_stride(self.speed, params.rates.physics_hz)
        self._tee_events(vehicle)
        self.on_tick(vehicle)

    def on_tick(self, vehicle: Any) -> None:
        """At a stride tick: the latest samples, if 1/30 s of wall time has passed."""
        now = self._clock()
        if self._closed or not self._fast.due(now):
            return
        try:
            self._send_fast(vehicle, self._slow.due(now))
        except Exception:  # noqa: BLE001 - the vehicle flies on whatever the live view does
            log.exception("dodeca-sitl: the live view failed: it is stopped")
            self.on_close()

    def on_mavlink_frames(
        self,
        time_us: int,
        direction: str,
        peer: tuple[str, int],
        frames: Sequence[tuple[bytes, Any]],
        data: bytes | None = None,
    ) -> None:
        """Nothing (present so that the bridge calls this once a datagram, not on_mavlink once
        a frame)."""

    def use_mavlink_decoder(self, decode: Any) -> None:
        """Nothing (present so that the bridge need not make message objects for us)."""

    def on_event(self, event: Any) -> None:
        """A vehicle event: a /log message at the next send."""
        self._events.append(event)

    def on_close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.publisher.close()
        except Exception:  # noqa: BLE001
            log.exception("dodeca-sitl: closing the live view failed")

    # --- the messages --------------------------------------------------------------------------

    def _tee_events(self, vehicle: Any) -> None:
        """See every event the runner drains from the vehicle, without taking them from it."""
        original = getattr(vehicle, "drain_events", None)
        if original is None:
            return
        on_event = self.on_event

        def drain_events() -> list[Any]:
            events: list[Any] = original()
            for e in events:
                on_event(e)
            return events

        try:
            vehicle.drain_events = drain_events
        except AttributeError:
            log.info("dodeca-sitl: vehicle events are not in the live view")

    def _send_fast(self, vehicle: Any, slow: bool) -> None:
        """The latest sample on every channel a client reads (with `slow`, the path, target,
        home and hub transforms too), stamped with the sim time now."""
        telem = vehicle.telemetry()
        ps = telem.plant
        time_ns = int(telem.time_us) * 1000
        self._path.add(ps.pos_ned_m)
        self.publisher.set_time(time_ns)
        self._send_pose(ps, time_ns)
        self._send_scene(vehicle, telem, time_ns, slow)
        self._send_records(vehicle, ps, time_ns)
        self._send_events()

    def _send(self, topic: str, make: Callable[[], bytes], time_ns: int) -> None:
        """`make()`'s bytes on `topic`, if a client reads it (else nothing is made)."""
        c = self._ch[topic]
        if self.publisher.wanted(c):
            self.publisher.send(c, make(), time_ns)
            self.sent += 1

    def _send_pose(self, ps: Any, time_ns: int) -> None:
        """/vehicle/pose (in `ned`) and /tf (world -> ned -> body), as the log's records."""
        sec, nanos = divmod(time_ns, 1_000_000_000)
        x, y, z = ps.pos_ned_m
        w, qx, qy, qz = ps.q_body_to_ned

        def pose() -> bytes:
            msg = PoseInFrame(frame_id="ned")
            msg.timestamp.seconds, msg.timestamp.nanos = sec, nanos
            p, q = msg.pose.position, msg.pose.orientation
            p.x, p.y, p.z, q.x, q.y, q.z, q.w = x, y, z, qx, qy, qz, w
            return msg.SerializeToString()

        def transforms() -> bytes:
            tf = FrameTransforms()
            world = tf.transforms.add(parent_frame_id="world", child_frame_id="ned")
            world.rotation.x = world.rotation.y = _SQRT_HALF  # 180 deg about north-east
            body = tf.transforms.add(parent_frame_id="ned", child_frame_id="body")
            for t in (world, body):
                t.timestamp.seconds, t.timestamp.nanos = sec, nanos
            body.translation.x, body.translation.y, body.translation.z = x, y, z
            r = body.rotation
            r.x, r.y, r.z, r.w = qx, qy, qz, w
            return tf.SerializeToString()

        self._send("/vehicle/pose", pose, time_ns)
        self._send("/tf", transforms, time_ns)

    def _send_scene(self, vehicle: Any, telem: Any, time_ns: int, slow: bool) -> None:
        """/scene: the vehicle; with `slow` also the path, target and home, and /tf/rotors."""
        scene = self._scene

        def update() -> bytes:
            failed = rotor_failed(vehicle.plant.failures, telem.motors_failed)
            data = scene.vehicle(time_ns, telem.plant.motor_speed_rad_s, failed)
            if slow:  # two SceneUpdate messages end to end are one with both entity lists
                target = telem.target_pos_ned_m
                data += scene.world(time_ns, self._path.points, target, telem.home_ned_m)
            return data

        self._send("/scene", update, time_ns)
        if slow:
            self._send("/tf/rotors", lambda: scene.hub_transforms(time_ns), time_ns)

    def _send_records(self, vehicle: Any, ps: Any, time_ns: int) -> None:
        """/vehicle/state, /autopilot, /estimator, /sensors: the log's protobuf records."""
        codecs = self._codecs
        records: tuple[tuple[str, Callable[[], Any]], ...] = (
            ("/vehicle/state", lambda: ps),
            ("/autopilot", lambda: autopilot_sample(vehicle)),
            ("/estimator", lambda: sample_from_row(EstimateSample, estimate_row(vehicle))),
            ("/sensors", lambda: sample_from_row(SensorsSample, sensors_row(vehicle))),
        )
        for topic, make in records:
            self._send(topic, lambda t=topic, m=make: codecs[t].encode(m()), time_ns)  # type: ignore[misc]

    def _send_events(self) -> None:
        """/log: the events drained since the last send, each at its own sim time."""
        while self._events:
            event = self._events.popleft()
            self._send("/log", lambda e=event: _log_record(e), int(event.time_us) * 1000)  # type: ignore[misc]


def _log_record(event: Any) -> bytes:
    """A vehicle event as a `foxglove.Log` message (as the log's /log records)."""
    m = Log()
    m.timestamp.seconds, m.timestamp.nanos = divmod(int(event.time_us) * 1000, 1_000_000_000)
    m.level = _LOG_LEVEL.get(int(event.severity), Log.INFO)
    m.message = str(event.text)
    m.name = f"event {event.kind}"
    return m.SerializeToString()


def live_hooks(host: str, port: int, speed_text: str = "1") -> list[Any]:
    """The live view's hook for `--foxglove HOST:PORT` at `--speed SPEED_TEXT` (checked by run
    already: a factor or max), its server listening (said on stdout)."""
    speed = None if speed_text.strip().lower() == "max" else float(speed_text)
    if not (host.startswith("127.") or host in ("localhost", "::1")):
        log.warning(
            "dodeca-sitl: WARNING: the live view on %s can be read by anyone who can reach it", host
        )
    pub = FoxglovePublisher(host, port)
    print(
        f"dodeca-sitl: live view on ws://{pub.host}:{pub.port} (Foxglove: Open connection, "
        "Foxglove WebSocket; layout docs/foxglove_layout.json)",
        flush=True,
    )
    return [LiveView(pub, speed)]


def foxglove_layout() -> str:
    """The Foxglove layout of docs/foxglove_layout.json (for the live view and for a log alike:
    the same topics), as JSON (`foxglove.layouts`; a unit test keeps the file equal to it)."""
    import json

    import foxglove.layouts as fl

    three_d = fl.ThreeDeePanel(
        title="Vehicle",
        config=fl.ThreeDeeConfig(
            follow_tf="body",
            fixed_frame="world",
            follow_mode="follow-position",
            topics={
                "/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                "/vehicle/pose": fl.BaseRendererPoseTopicSettings(
                    visible=True, type="arrow", arrow_scale=(2.0, 0.3, 0.3)
                ),
            },
        ),
    )

    def plot(title: str, *paths: tuple[str, str]) -> Any:
        series = [fl.PlotSeries(value=v, label=label, enabled=True) for v, label in paths]
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(paths=series, show_legend=True, following_view_width=30.0),
        )

    altitude = plot(
        "Down (m): truth, target, estimate",
        ("/vehicle/state.pos_ned_m[2]", "down"),
        ("/autopilot.target_pos_ned_m[2]", "target"),
        ("/estimator.pos_ned_m[2]", "estimate"),
    )
    rotors = plot(
        "Rotor speeds (rad/s)",
        *((f"/vehicle/state.motor_speed_rad_s[{i}]", f"rotor {i + 1}") for i in range(12)),
    )
    logs = fl.LogPanel(title="Log", config=fl.LogConfig(topic_to_render="/log"))
    raw = fl.RawMessagesPanel(
        title="Autopilot", config=fl.RawMessagesConfig(topic_path="/autopilot")
    )
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=3, content=three_d),
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=1, content=altitude),
                            fl.SplitItem(proportion=1, content=rotors),
                            fl.SplitItem(
                                proportion=1,
                                content=fl.TabContainer(
                                    tabs=[
                                        fl.TabItem(title="Log", content=logs),
                                        fl.TabItem(title="Autopilot", content=raw),
                                    ]
                                ),
                            ),
                        ],
                    ),
                ),
            ],
        )
    )
    return json.dumps(json.loads(layout.to_json()), indent=2) + "\n"
