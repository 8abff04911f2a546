"""The 3D scene in the log: `/scene` (`foxglove.SceneUpdate`, `sitl.log.scene`) once a
simulated second and at each change of the rotors' failures, and `/tf/rotors` (the twelve hubs
under `body`, fixed) at the start, so that the log shows what the live view shows
(docs/live.md, docs/logs.md).

A `/scene` record holds the `vehicle` entity (its rotors coloured by speed, failed ones red),
`home`, `target` (or its deletion) and the path flown since the previous record as an entity of
its own (`path_1`, `path_2`, ...: a line from the previous record's last point), so that a
record's size does not grow with the flight; Foxglove keeps each segment while playing forward
(after a seek, the segments from there on). About 70 us a record: ~0.07 ms a simulated second.
"""

from __future__ import annotations

import time
from typing import Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from sitl.log.codec import file_descriptor_set
from sitl.log.scene import PathTrace, SceneModel, rotor_failed
from sitl.log.state_samples import autopilot_sample


class SceneRecords:
    """The /scene and /tf/rotors channels of a log (registered here) and their records: the
    first now, then at `tick` calls (every `every` ticks, or when the failures change)."""

    def __init__(self, sink: Any, vehicle: Any) -> None:
        self._sink = sink
        self._model = SceneModel(vehicle.params)
        self.every = int(vehicle.params.rates.physics_hz)  # one simulated second
        self._scene_cid = sink.proto_channel(
            "/scene", "foxglove.SceneUpdate", file_descriptor_set(SceneUpdate.DESCRIPTOR)
        )
        tf_cid = sink.proto_channel(
            "/tf/rotors",
            "foxglove.FrameTransforms",
            file_descriptor_set(FrameTransforms.DESCRIPTOR),
        )
        time_ns = int(vehicle.time_us) * 1000
        sink.add(tf_cid, time_ns, self._model.hub_transforms(time_ns), time.time_ns(), 0)
        self._path = PathTrace(spacing_m=0.5)
        self._segment = 0
        self._from = 0  # the path's first point not yet written (less the joining one)
        self._failures: Any = None
        self.sample(vehicle)

    def tick(self, vehicle: Any, tick: int) -> None:
        """After a recorder tick: a record once a simulated second, or now if a rotor's failure
        changed (`Plant.failures` is replaced on a change: an identity test)."""
        if tick % self.every == 0 or vehicle.plant.failures is not self._failures:
            self.sample(vehicle)

    def sample(self, vehicle: Any) -> None:
        plant = vehicle.plant
        state = plant.state()
        self._failures = plant.failures
        time_ns = int(state.time_us) * 1000
        ap = autopilot_sample(vehicle)  # the target: NaN where there is none
        monitor = getattr(vehicle, "monitor", None)
        found = tuple(i + 1 for i in getattr(monitor, "failed", ()))
        failed = rotor_failed(self._failures, found)
        model = self._model
        data = model.vehicle(time_ns, state.motor_speed_rad_s, failed)
        path = self._path
        path.add(state.pos_ned_m)
        points = path.points
        segment = points[max(0, self._from - 1) :]
        path.points = points[-1:]  # only the last point is kept: the next segment starts there
        self._from = len(path.points)
        target = ap.target_pos_ned_m if ap.armed else None
        path_id = None
        if len(segment) > 1:
            self._segment += 1
            path_id = f"path_{self._segment}"
        data += model.world(time_ns, segment, target, vehicle.home, path_id)
        self._sink.add(self._scene_cid, time_ns, data, time.time_ns(), 0)
