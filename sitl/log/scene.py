"""The vehicle as a 3D scene (`foxglove.SceneUpdate`) and its rotor hubs as transforms
(`foxglove.FrameTransforms`), for the live view (`sitl.app.live`) and the log's `/scene` and
`/tf/rotors` channels (docs/live.md, docs/logs.md).

Frames, as on `/tf`: `world` (z up, east-north-up), `ned` below it (the simulator's local frame,
origin at home), `body` (forward-right-down, at the CG) and, fixed under `body`, `rotor_1` ..
`rotor_12` at the hubs of the airframe (`sitl.physics.airframe.rotor_layout`: paper rotor
numbers, uppers 1-6). No frame spins with a rotor: a rotor is a disc whose colour says its speed.

Entities of `/scene` (replaced by id at each update):
- `vehicle` (frame `body`, frame-locked): the six arms, the cabin, the twelve rotor discs
  coloured by speed (grey stopped, green to orange up to `rotor.max_speed_rad_s`), a failed
  rotor red with its number;
- `path` (frame `ned`): the path flown, a line through points at least `PathTrace.spacing_m`
  apart (thinned by half when it holds `PathTrace.max_points`);
- `target` (frame `ned`): the position controller's target, a sphere (absent without one);
- `home` (frame `ned`): home, a flat disc on the ground.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from sitl.physics.airframe import N_ARMS, N_ROTORS, rotor_layout

Vec3 = tuple[float, float, float]

_GREY = (0.55, 0.55, 0.55, 0.9)
_RED = (0.95, 0.05, 0.05, 1.0)
_ARM = (0.2, 0.2, 0.25, 1.0)
_CABIN = (0.85, 0.85, 0.9, 0.9)
_PATH = (0.1, 0.6, 1.0, 1.0)
_TARGET = (1.0, 0.8, 0.0, 0.9)
_HOME = (0.1, 0.8, 0.3, 0.6)


def speed_color(fraction: float) -> tuple[float, float, float, float]:
    """The colour of a rotor at `fraction` of its maximum speed (RGBA, 0..1): grey below 2 %,
    then green (slow) through yellow to orange (full speed)."""
    if not fraction >= 0.02:  # NaN too
        return _GREY
    f = min(fraction, 1.0)
    return (min(1.0, 2.0 * f), 1.0 - 0.55 * max(0.0, 2.0 * f - 1.0), 0.1, 1.0)


def _set_color(c: Any, rgba: Sequence[float]) -> None:
    c.r, c.g, c.b, c.a = rgba


def _stamp(msg: Any, time_ns: int) -> None:
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(int(time_ns), 1_000_000_000)


class PathTrace:
    """The path flown, NED (m): a point whenever the vehicle has moved `spacing_m` from the last
    one; at `max_points` every other point is dropped (the path keeps its shape, coarser)."""

    def __init__(self, spacing_m: float = 0.5, max_points: int = 4000) -> None:
        self.spacing_m = spacing_m
        self.max_points = max_points
        self.points: list[Vec3] = []
        self.changed = False  # a point was added since the last `take_changed`

    def add(self, pos_ned_m: Sequence[float]) -> None:
        p = (float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2]))
        if not all(math.isfinite(v) for v in p):
            return
        pts = self.points
        if pts:
            last = pts[-1]
            if math.dist(last, p) < self.spacing_m:
                return
        pts.append(p)
        self.changed = True
        if len(pts) >= self.max_points:
            self.points = pts[::2] if pts[-1] is pts[::2][-1] else [*pts[::2], pts[-1]]

    def take_changed(self) -> bool:
        changed, self.changed = self.changed, False
        return changed


class SceneModel:
    """The scene and hub transforms of one airframe (`params`), as serialized protobuf bytes."""

    def __init__(self, params: Any) -> None:
        lay = rotor_layout(params)
        self.hubs: tuple[Vec3, ...] = tuple(zip(lay.x_m, lay.y_m, lay.z_m, strict=True))
        self.max_speed_rad_s = float(params.rotor.max_speed_rad_s)
        g = params.geometry
        self._diameter_m = float(g.rotor_diameter_m)
        self._vehicle = self._make_vehicle(g)
        self._tf = FrameTransforms()
        for i, (x, y, z) in enumerate(self.hubs):
            t = self._tf.transforms.add()
            t.parent_frame_id, t.child_frame_id = "body", f"rotor_{i + 1}"
            t.translation.x, t.translation.y, t.translation.z = x, y, z
            t.rotation.w = 1.0
        self._world = SceneUpdate()

    def _make_vehicle(self, g: Any) -> SceneUpdate:
        upd = SceneUpdate()
        e = upd.entities.add()
        e.frame_id, e.id, e.frame_locked = "body", "vehicle", True
        arms = e.lines.add()
        arms.type = LinePrimitive.LINE_LIST
        arms.thickness = 0.08
        arms.pose.orientation.w = 1.0
        _set_color(arms.color, _ARM)
        for j in range(N_ARMS):  # CG to the hub, and the mast joining upper and lower rotor
            up, low = self.hubs[j], self.hubs[j + N_ARMS]
            for p in ((0.0, 0.0, low[2]), low, low, up):
                q = arms.points.add()
                q.x, q.y, q.z = p
        cabin = e.cubes.add()
        cabin.pose.orientation.w = 1.0
        cabin.size.x, cabin.size.y, cabin.size.z = 1.0, 0.8, 0.9
        _set_color(cabin.color, _CABIN)
        for x, y, z in self.hubs:
            disc = e.cylinders.add()
            disc.pose.position.x, disc.pose.position.y, disc.pose.position.z = x, y, z
            disc.pose.orientation.w = 1.0
            disc.size.x = disc.size.y = self._diameter_m
            disc.size.z = 0.03
            disc.bottom_scale = disc.top_scale = 1.0
            _set_color(disc.color, _GREY)
        return upd

    def hub_transforms(self, time_ns: int) -> bytes:
        """`foxglove.FrameTransforms`: body -> rotor_1 .. rotor_12 (fixed)."""
        for t in self._tf.transforms:
            _stamp(t, time_ns)
        return self._tf.SerializeToString()

    def vehicle(self, time_ns: int, speeds_rad_s: Sequence[float], failed: Sequence[bool]) -> bytes:
        """The `vehicle` entity: its rotors coloured by speed, a failed rotor red and numbered."""
        e = self._vehicle.entities[0]
        _stamp(e, time_ns)
        top = self.max_speed_rad_s
        for i, disc in enumerate(e.cylinders):
            _set_color(disc.color, _RED if failed[i] else speed_color(speeds_rad_s[i] / top))
        del e.texts[:]
        for i in range(N_ROTORS):
            if failed[i]:
                x, y, z = self.hubs[i]
                t = e.texts.add()
                t.pose.position.x, t.pose.position.y, t.pose.position.z = x, y, z - 0.4
                t.pose.orientation.w = 1.0
                t.billboard, t.font_size, t.scale_invariant = True, 0.5, False
                t.text = f"rotor {i + 1} failed"
                _set_color(t.color, _RED)
        return self._vehicle.SerializeToString()

    def world(
        self,
        time_ns: int,
        path: Sequence[Vec3],
        target_ned_m: Sequence[float] | None,
        home_ned_m: Sequence[float],
        path_id: str | None = "path",
    ) -> bytes:
        """The `path` (named `path_id`; none if None), `target` and `home` entities (frame
        `ned`); a `target` deletion when there is none."""
        upd = self._world
        upd.Clear()
        sec, nanos = divmod(int(time_ns), 1_000_000_000)
        if path_id is not None:
            e = upd.entities.add(frame_id="ned", id=path_id)
            e.timestamp.seconds, e.timestamp.nanos = sec, nanos
            line = e.lines.add(type=LinePrimitive.LINE_STRIP, thickness=0.1)
            line.pose.orientation.w = 1.0
            _set_color(line.color, _PATH)
            for x, y, z in path:
                p = line.points.add()
                p.x, p.y, p.z = x, y, z
        e = upd.entities.add(frame_id="ned", id="home")
        e.timestamp.seconds, e.timestamp.nanos = sec, nanos
        disc = e.cylinders.add(bottom_scale=1.0, top_scale=1.0)
        disc.pose.position.x, disc.pose.position.y, disc.pose.position.z = home_ned_m
        disc.pose.orientation.w = 1.0
        disc.size.x = disc.size.y = 2.0
        disc.size.z = 0.02
        _set_color(disc.color, _HOME)
        if target_ned_m is not None and all(math.isfinite(v) for v in target_ned_m):
            e = upd.entities.add(frame_id="ned", id="target")
            e.timestamp.seconds, e.timestamp.nanos = sec, nanos
            s = e.spheres.add()
            s.pose.position.x, s.pose.position.y, s.pose.position.z = target_ned_m
            s.pose.orientation.w = 1.0
            s.size.x = s.size.y = s.size.z = 0.6
            _set_color(s.color, _TARGET)
        else:
            d = upd.deletions.add(id="target")
            d.timestamp.seconds, d.timestamp.nanos = sec, nanos
        return upd.SerializeToString()


def rotor_failed(failures: Sequence[Any], motors_failed: Sequence[int]) -> tuple[bool, ...]:
    """Per rotor (paper order): failed in the plant (`Plant.failures`, an injected failure) or
    found failed by the autopilot (`VehicleTelemetry.motors_failed`, rotor numbers 1..12)."""
    from sitl.physics.plant import FailureKind

    found = set(motors_failed)
    return tuple(f.kind is not FailureKind.NONE or i + 1 in found for i, f in enumerate(failures))


__all__ = ["PathTrace", "SceneModel", "rotor_failed", "speed_color"]
