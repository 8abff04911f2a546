"""The recorder's state samples: the /autopilot record (`AutopilotSample`), and the batch
(`StateBatch`) that keeps the samples of up to 500 ticks as float rows (or a log tap's
rows) and writes them as fixed-size records (/vehicle/state, /vehicle/pose, /tf,
/autopilot), laid out once (`_Layout`) and made with numpy."""

from __future__ import annotations

import dataclasses
import math
import struct
import time
from typing import Any

from sitl.inputs import FlightMode
from sitl.log.codec import DataclassProto
from sitl.log.mcapfile import TimeOrder
from sitl.log.schema import RecorderError

_SQRT_HALF = math.sqrt(0.5)
_SMALL = tuple(bytes((n,)) for n in range(128))  # a length below 128 as its one-byte varint

# Hand-packed foxglove.PoseInFrame / FrameTransforms (their field numbers; proto3 wire format,
# see StateBatch). world (z-up ENU) -> ned: no translation, 180 degrees about the north-east
# diagonal.
_WORLD_TO_NED = (
    b"\x12\x05world\x1a\x03ned\x22\x1b"
    + struct.pack("<BdBdBd", 0x09, 0.0, 0x11, 0.0, 0x19, 0.0)
    + b"\x2a\x24"
    + struct.pack("<BdBdBdBd", 0x09, _SQRT_HALF, 0x11, _SQRT_HALF, 0x19, 0.0, 0x21, 0.0)
)


@dataclasses.dataclass(frozen=True, slots=True)
class AutopilotSample:
    """The /autopilot record, at the state's rate: the flight mode, arming, the setpoints the
    controllers track and the 12 ESC speed commands. `target_pos_ned_m` is NaN where there is no
    position target (disarmed, or a mode that flies attitude only)."""

    time_us: int
    mode: FlightMode
    armed: bool
    target_pos_ned_m: tuple[float, float, float]
    attitude_target_rad: tuple[float, float, float]  # shaped roll, pitch, yaw targets
    motor_cmd_rad_s: tuple[float, ...]


_NAN3 = (math.nan, math.nan, math.nan)


def autopilot_sample(vehicle: Any) -> AutopilotSample:
    """The vehicle's AutopilotSample now (what the recorder writes, and rerun compares)."""
    target, att = vehicle.cascade.telemetry_targets()
    armed = bool(vehicle.armed)
    return AutopilotSample(
        int(vehicle.time_us),
        vehicle.mode,
        armed,
        tuple(target) if target is not None and armed else _NAN3,  # type: ignore[arg-type]
        tuple(att),  # type: ignore[arg-type]
        tuple(vehicle.motor_cmd_rad_s),
    )


class _Layout:
    """A fixed-size record: constant bytes and named slots (each at one or more offsets), so
    that many records are made at once by numpy assignments into a (records x size) array."""

    def __init__(self) -> None:
        self.template = bytearray()
        self.slots: dict[str, tuple[list[int], int]] = {}

    def const(self, data: bytes) -> _Layout:
        self.template += data
        return self

    def slot(self, name: str, size: int) -> _Layout:
        offsets, _ = self.slots.setdefault(name, ([], size))
        offsets.append(len(self.template))
        self.template += bytes(size)
        return self

    def stamp(self) -> _Layout:
        """A google.protobuf.Timestamp field (number 1) with 5-byte varints: fixed size."""
        self.const(b"\x0a\x0c\x08").slot("sec", 5).const(b"\x10").slot("nanos", 5)
        return self


def _mcap_head(layout: _Layout, channel_id: int, data_size: int) -> _Layout:
    """An MCAP message record's head: opcode, record length, channel, sequence 0, times."""
    head = struct.pack("<BQHI", 5, 22 + data_size, channel_id, 0)
    return layout.const(head).slot("log", 8).slot("pub", 8)


def _varint5(v: Any) -> Any:
    """Non-negative integers below 2**35 (a numpy int64 array) as 5-byte protobuf varints, one
    row each: longer than the shortest encoding where small, which protobuf readers accept, so
    that every record of a channel has one size."""
    import numpy as np

    out = np.empty((len(v), 5), dtype=np.uint8)
    for i in range(4):
        out[:, i] = ((v >> (7 * i)) & 0x7F) | 0x80
    out[:, 4] = (v >> 28) & 0x7F
    return out


class StateBatch:
    """The state samples (/vehicle/state, /vehicle/pose, /tf, /autopilot) of up to ROWS ticks,
    kept as one float row each and written as four blocks of fixed-size records.

    A sample costs a compiled plant sample and a few array assignments (~5 us) instead of ~35
    us of encoding; `emit` (when the batch is full, and before every flush, sync and close)
    makes the records of the whole batch with numpy. The bytes are those `DataclassProto.encode`
    gives (a test decodes them with the protobuf runtime), except that pose and transform
    timestamps use 5-byte varints so that every record of a channel has one size."""

    ROWS = 500  # 10 s at the default 50 Hz; a flush (every flush_interval_s of wall time) is sooner
    # A sample's source row of bytes at `emit` (the offsets of `src` in __init__): the plant's
    # 77 floats, then log time, publish time, time (int64), target, attitude target, motor
    # commands (float64), mode (int32), landed, armed (one byte each), the timestamp varints.

    def __init__(
        self,
        vehicle: Any,
        writer: TimeOrder,
        state_codec: DataclassProto,
        ap_codec: DataclassProto,
        channels: tuple[int, int, int, int],
    ) -> None:
        import numpy as np

        self._np = np
        self._writer = writer
        plant = vehicle.plant
        self._plant = plant
        st = plant.state()
        self._float_fields = [
            f.name for f in dataclasses.fields(st) if f.name not in ("time_us", "landed")
        ]
        n_floats = sum(
            len(getattr(st, n)) if isinstance(getattr(st, n), tuple) else 1
            for n in self._float_fields
        )
        if n_floats != 77:
            raise RecorderError(f"a plant state of {n_floats} floats: expected 77")
        # One compiled call copies the plant's sample and the autopilot's setpoints and commands
        # (the first TELEMETRY_FLOATS floats of its state array, `Vehicle.status_slots`) into a
        # row here; the targets are made from them at `emit` (`Cascade.telemetry_rows`).
        self._rows_of = vehicle.cascade.telemetry_rows
        self.ap_state, self._mode_at = vehicle.status_slots()
        self._ap_n = int(vehicle.cascade.TELEMETRY_FLOATS)
        # a row: the plant's 77 floats, the autopilot's first _ap_n, time, mode, armed, landed
        # and (written by a log tap only, see `use_tap`) the plant's running digest
        self._rows = np.zeros((self.ROWS, 77 + self._ap_n + 5))
        self._pubs: list[int] = []  # each row's publish time (wall ns)
        self.tap: Any = None  # with a log tap: the array whose rows the compiled plant writes
        self._tap_pub = 0  # ... and the wall time (ns) at which its rows were last read
        self._channels = channels
        # /vehicle/state: the codec's own record, its float fields copied from the row in order
        layout = state_codec.packed_layout(st)
        if layout is None:
            raise RecorderError("the vehicle state record is not fixed-width")
        data, offsets = layout
        self._state = self._record(channels[0], data, {"time_us": 8, "landed": 1}, offsets)
        sample = autopilot_sample(vehicle)
        ap = ap_codec.packed_layout(sample)
        if ap is None:
            raise RecorderError("the autopilot record is not fixed-width")
        ap_data, ap_off = ap
        self._ap = self._record(
            channels[3],
            ap_data,
            {
                "time_us": 8,
                "mode": 4,
                "armed": 1,
                "target_pos_ned_m": 24,
                "attitude_target_rad": 24,
                "motor_cmd_rad_s": 96,
            },
            ap_off,
        )
        pose = _Layout().stamp().const(b"\x12\x03ned\x1a\x43\x0a\x1b")
        self._vec3(pose, "p").const(b"\x12\x24")
        self._quat(pose, "q")
        body = _Layout().stamp().const(b"\x12\x03ned\x1a\x04body\x22\x1b")
        self._vec3(body, "p").const(b"\x2a\x24")
        self._quat(body, "q")
        world = _Layout().stamp().const(_WORLD_TO_NED)
        tf = _Layout().const(b"\x0a" + _SMALL[len(world.template)])
        self._append(tf, world)
        tf.const(b"\x0a" + _SMALL[len(body.template)])
        self._append(tf, body)
        self._pose = self._wrap(channels[1], pose)
        self._tf = self._wrap(channels[2], tf)
        # where each slot's bytes are in a sample's source row (see `sample` and `emit`)
        src = {f"p{i}": (8 * i, 8) for i in range(3)}
        src |= {f"q{i}": (8 * (9 + (i + 1) % 4), 8) for i in range(4)}  # x, y, z, w from w-first
        src |= {"log": (616, 8), "pub": (624, 8), "time_us": (632, 8)}
        src |= {"target_pos_ned_m": (640, 24), "attitude_target_rad": (664, 24)}
        src |= {"motor_cmd_rad_s": (688, 96), "mode": (784, 4), "landed": (788, 1)}
        src |= {"armed": (789, 1), "sec": (790, 5), "nanos": (795, 5)}
        # Each record: its template (constant bytes: keys, lengths, frame names), then its
        # variable bytes copied from the source row in runs (destination, source, length).
        self._moves = []
        for rec in (self._state, self._pose, self._tf, self._ap):
            runs: list[tuple[int, int, int]] = []
            for name, (slot_at, width) in rec.slots.items():
                at, n = src[name]
                if n != width:
                    raise RecorderError(f"state batch: slot {name} of {width} bytes, source {n}")
                runs.extend((o, at, width) for o in slot_at)
            if rec is self._state:  # the plant's floats, one run a field (the row starts with them)
                at = 0
                for name in self._float_fields:
                    v = getattr(st, name)
                    n = 8 * (len(v) if isinstance(v, tuple) else 1)
                    runs.append((31 + offsets[name], at, n))
                    at += n
            self._moves.append((np.frombuffer(bytes(rec.template), dtype=np.uint8), sorted(runs)))

    def use_tap(self, mode: float, period: int, dt_us: int) -> Any:
        """Keep the rows in a log tap (the TAP layout of sitl.physics.layout) from now on, for
        the compiled plant to write (Plant.attach_tap, with `ap_state` as its source), reading
        the mode and arming where `Vehicle.status_slots` says (the mode's number is `mode`
        now); `emit` reads the tap's rows. Returns the tap. Rows kept so far are written out
        first."""
        from sitl.physics import layout as kn

        self.emit()
        width = self._rows.shape[1]
        tap = self._np.zeros(kn.T_ROWS + self.ROWS * width)
        tap[kn.T_CAP], tap[kn.T_PERIOD], tap[kn.T_WIDTH] = self.ROWS, period, width
        tap[kn.T_NSRC], tap[kn.T_MODE], tap[kn.T_DT_US] = self._ap_n, self._mode_at, dt_us
        tap[kn.T_LAST_MODE], tap[kn.T_MODE_ROW] = mode, -1.0
        self._rows = tap[kn.T_ROWS :].reshape(self.ROWS, width)
        self.tap = tap
        self._tap_pub = time.time_ns()
        return tap

    def drop_tap(self) -> None:
        """No tap after all (the plant would not take it): rows are sampled by `sample`."""
        self.tap = None

    @property
    def rows(self) -> Any:
        """The rows kept (a ROWS x width float64 array; with a tap, a view of its rows)."""
        return self._rows

    @property
    def column(self) -> int:
        """Where a row's time is (mode, armed, landed and the tap's digest follow it)."""
        return 77 + self._ap_n

    # --- layouts -------------------------------------------------------------------------------

    @staticmethod
    def _vec3(layout: _Layout, name: str) -> _Layout:
        for i, key in enumerate((0x09, 0x11, 0x19)):
            layout.const(bytes((key,))).slot(f"{name}{i}", 8)
        return layout

    @staticmethod
    def _quat(layout: _Layout, name: str) -> _Layout:
        for i, key in enumerate((0x09, 0x11, 0x19, 0x21)):  # x, y, z, w
            layout.const(bytes((key,))).slot(f"{name}{i}", 8)
        return layout

    @staticmethod
    def _append(outer: _Layout, inner: _Layout) -> None:
        base = len(outer.template)
        outer.template += inner.template
        for name, (offsets, size) in inner.slots.items():
            mine, _ = outer.slots.setdefault(name, ([], size))
            mine.extend(base + o for o in offsets)

    def _wrap(self, channel_id: int, body: _Layout) -> _Layout:
        rec = _mcap_head(_Layout(), channel_id, len(body.template))
        self._append(rec, body)
        return rec

    def _record(
        self, channel_id: int, data: bytes, sizes: dict[str, int], offsets: dict[str, int]
    ) -> _Layout:
        rec = _mcap_head(_Layout(), channel_id, len(data))
        base = len(rec.template)
        rec.template += data
        for name, size in sizes.items():
            rec.slots[name] = ([base + offsets[name]], size)
        return rec

    # --- the hot path --------------------------------------------------------------------------

    def sample(self, vehicle: Any) -> None:
        """Keep this tick's sample: one compiled call and a tuple (~3 us); records at `emit`."""
        plant = self._plant
        pubs = self._pubs
        plant.sample_into(
            self._rows,
            len(pubs),
            self.ap_state,
            self._ap_n,
            plant.time_us,
            vehicle.mode,
            1.0 if vehicle.armed else 0.0,
        )
        pubs.append(time.time_ns())
        if len(pubs) >= self.ROWS:
            self.emit()

    def emit(self) -> None:
        """Write the samples kept so far as four blocks of records (one per channel): each
        sample's values as one row of bytes, then each record's bytes gathered from it at once."""
        np = self._np
        tap = self.tap
        if tap is None:
            pubs: Any = self._pubs
            n = len(pubs)
            if not n:
                return
            self._pubs = []
        else:  # the compiled plant wrote them: publish times spread over since the last read
            n = int(tap[0])
            if not n:
                return
            now = time.time_ns()
            pubs = self._tap_pub + ((now - self._tap_pub) * np.arange(1, n + 1)) // n
            self._tap_pub = now
        rows = self._rows[:n]
        j = 77 + self._ap_n  # time, mode, armed, landed
        time_us = rows[:, j].astype(np.int64)  # whole microseconds, exact in a double
        armed = rows[:, j + 2] != 0.0
        target, att, cmd = self._rows_of(rows[:, 77:j], armed)
        ints = np.stack((time_us * 1000, np.array(pubs, dtype=np.int64), time_us), axis=1).astype(
            "<i8"
        )
        floats = np.concatenate((target, att, cmd), axis=1).astype("<f8")
        parts: tuple[Any, ...] = (
            np.ascontiguousarray(rows[:, :77], dtype="<f8").view(np.uint8),
            ints.view(np.uint8),
            floats.view(np.uint8),
            rows[:, j + 1 : j + 2].astype("<i4").view(np.uint8),
            np.stack((rows[:, j + 3] != 0.0, armed), axis=1).astype(np.uint8),
        )
        times_us = time_us
        sec, usec = np.divmod(times_us, 1_000_000)
        src = np.concatenate((*parts, _varint5(sec), _varint5(usec * 1000)), axis=1)
        log_ns = times_us * 1000
        add = self._writer.add_record_block
        for cid, (template, runs) in zip(self._channels, self._moves, strict=True):
            block = np.empty((n, len(template)), dtype=np.uint8)
            block[:] = template
            for dst, at, length in runs:
                block[:, dst : dst + length] = src[:, at : at + length]
            add(cid, log_ns, block.reshape(-1))  # its bytes, without a copy
        if self.tap is not None:
            self.tap[0] = 0.0  # emptied: the plant writes from the first row again
