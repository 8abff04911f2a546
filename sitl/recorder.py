"""The MCAP recorder: every run, every input, every MAVLink message, in one file.

`McapRecorder(path, log_rate_hz=50.0)` implements `sitl.runhooks.RunHooks`. The runner calls
`on_start` before the first tick, `on_input` for each typed input it hands the vehicle,
`on_mavlink` for each message in and out, `on_tick` after each physics step and `on_close` at
the end. The file is chunked and zstd-compressed, with message indexes, statistics and summary.
Log time is sim time (ns since the run's tick 0); publish time is wall time (ns since the epoch).

Channels (see docs/logs.md): `/vehicle/state` (the plant state, protobuf), `/vehicle/pose`
(`foxglove.PoseInFrame` in the `ned` frame), `/tf` (`foxglove.FrameTransforms`: `world` is
z-up ENU, `ned` below it, `body` the FRD body), `/autopilot` (the rest of the telemetry:
mode, targets, the 12 motor commands), `/pilot`, `/inputs` (every typed input with its tick
and the vehicle's answer, JSON), `/mode` (on change), `/events` (JSON) and `/log`
(`foxglove.Log`: events and STATUSTEXT), `/parameters` (all at start, then each change),
`/digest` (the vehicle's state digest, see `TickDigest`, one record per
`digest_interval_ticks`), `/mavlink/in/NAME`, `/mavlink/out/NAME` (raw frame, peer and
decoded fields), and `/mavlink/bad_count`, `/mavlink/bad` (packets the bridge rejected: every
one counted, once a second; the raw bytes of at most BAD_RAW_PER_S a second).

The runner calls `on_tick` only at multiples of `tick_stride` (set by `on_start`): with the
plant's running digest nothing is due in between. With the compiled plant and autopilot the
plant writes the state samples itself (a log tap, `_tap_tick`), and `tick_stride` is the full
digest's interval (100 ticks). Chunks are compressed and written on a writer thread
(`McapFileWriter(background=True)`), off the loop.

Time order: every record waits in a merge stage (`sitl.mcapfile.TimeOrder`) and a flush writes
out those up to the watermark (`_watermark_ns`: the earliest time a source may still produce)
merged in log-time order, so that the file read front to back never goes back in time, across
channels and within each. Interruption: a flush comes at least every `flush_interval_s` of wall
time (and once _RELEASE_BYTES wait), so a killed run loses at most that much, plus the ~0.1 s
of sim time behind the watermark, and the file reads back up to its last complete chunk. A
write that fails in flight stops the recording (logged once, kept in `error`) and never the
vehicle; a file that cannot be written at all is a `RecorderError` at construction.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import math
import os
import platform
import re
import struct
import sys
import time
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from .errors import SitlError
from .inputs import FlightMode, Severity
from .logcodec import (
    DataclassProto,
    FrameBatch,
    MavlinkProto,
    file_descriptor_set,
    input_to_dict,
    mavlink_codec,
    mavlink_codec_of_id,
    peer_fields,
    write_blocks,
)
from .mcapfile import McapFileWriter, TimeOrder

log = logging.getLogger(__name__)

FORMAT = "dodeca-sitl-log/1"
METADATA_NAME = "dodeca-sitl"
_SQRT_HALF = math.sqrt(0.5)


class RecorderError(SitlError):
    """The log cannot be written (raised at start; failures in flight are reported instead)."""


@dataclasses.dataclass(frozen=True, slots=True)
class DigestRecord:
    """The vehicle's state digest at ticks first_tick, first_tick + stride, + 2 stride, ...

    Tick digest "fold" (see `TickDigest`): `fold` packs them as little-endian uint64, 8 bytes a
    sample, one sample every `stride` ticks. Tick digests "work" and "x": `crc32` packs them as
    little-endian uint32, 4 bytes a tick (stride 1).
    """

    first_tick: int
    crc32: bytes
    stride: int = 1
    fold: bytes = b""


def default_log_path(log_dir: str | os.PathLike[str], airframe_name: str) -> Path:
    """`<log_dir>/<UTC time>_<airframe>.mcap`, e.g. logs/20261213T145000.123Z_dodeca_pav.mcap."""
    now = _dt.datetime.now(_dt.UTC)
    stamp = now.strftime("%Y%m%dT%H%M%S") + f".{now.microsecond // 1000:03d}Z"
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in airframe_name) or "vehicle"
    return Path(log_dir) / f"{stamp}_{safe}.mcap"


_JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "dodeca.Input": {
        "type": "object",
        "title": "dodeca.Input",
        "properties": {
            "seq": {"type": "integer"},
            "tick": {"type": "integer"},
            "time_us": {"type": "integer"},
            "input": {"type": "object"},
            "result": {"type": ["object", "null"]},
            "before_start": {"type": "boolean"},
        },
    },
    "dodeca.Pilot": {
        "type": "object",
        "title": "dodeca.Pilot",
        "properties": {
            "seq": {"type": "integer"},
            "tick": {"type": "integer"},
            "present": {"type": "boolean"},
            "roll": {"type": "number"},
            "pitch": {"type": "number"},
            "yaw": {"type": "number"},
            "throttle": {"type": "number"},
            "source": {"type": "string"},
            "before_start": {"type": "boolean"},
        },
    },
    "dodeca.Mode": {
        "type": "object",
        "title": "dodeca.Mode",
        "properties": {
            "tick": {"type": "integer"},
            "mode": {"type": "integer"},
            "name": {"type": "string"},
        },
    },
    "dodeca.Event": {
        "type": "object",
        "title": "dodeca.Event",
        "properties": {
            "time_us": {"type": "integer"},
            "kind": {"type": "string"},
            "text": {"type": "string"},
            "severity": {"type": "integer"},
            "value": {"type": "number"},
        },
    },
    "dodeca.BadPacket": {
        "type": "object",
        "title": "dodeca.BadPacket",
        "properties": {
            "time_us": {"type": "integer"},
            "peer": {"type": "string"},
            "reason": {"type": "string"},
            "length": {"type": "integer"},
            "raw_hex": {"type": "string"},
            "truncated": {"type": "boolean"},
        },
    },
    "dodeca.BadPacketCount": {
        "type": "object",
        "title": "dodeca.BadPacketCount",
        "properties": {
            "time_us": {"type": "integer"},
            "second": {"type": "integer"},
            "count": {"type": "integer"},
            "total": {"type": "integer"},
            "raw_recorded": {"type": "integer"},
            "raw_dropped": {"type": "integer"},
            "reasons": {"type": "object", "additionalProperties": {"type": "integer"}},
        },
    },
    "dodeca.Parameters": {
        "type": "object",
        "title": "dodeca.Parameters",
        "properties": {
            "kind": {"type": "string", "enum": ["all", "change"]},
            "tick": {"type": "integer"},
            "params": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "name": {"type": "string"},
                        "value": {"type": "number"},
                        "is_int": {"type": "boolean"},
                    },
                },
            },
        },
    },
}

# Bad packets (datagrams and frames the bridge rejected): every one is counted, in one
# /mavlink/bad_count record per second of sim time that had any; the raw bytes of the first
# BAD_RAW_PER_S of each second go to /mavlink/bad, cut to BAD_RAW_MAX_BYTES (a MAVLink 2 frame
# is at most 280 bytes). A flood of garbage thus adds at most about 4 kB per second to the log.
BAD_RAW_PER_S = 10
BAD_RAW_MAX_BYTES = 300
_BAD_REASONS_MAX = 32  # distinct reasons kept per count record; more are counted as "other"
_DIGITS = re.compile(r"0x[0-9a-fA-F]+|\d+")
_SMALL = tuple(bytes((n,)) for n in range(128))  # a length below 128 as its one-byte varint
# MAVLink messages kept for the next batch (`McapRecorder._mav_catch_up`); with more, a flush
_MAV_LATER_MAX = 4096
_MAV_BLOCK_MIN = 4  # fewer frames of one channel, peer and shape are encoded one by one
# Records held for the log-time merge beyond which on_tick flushes before flush_interval_s
# when no MAVLink frames wait (with them, the flush at _MAV_LATER_MAX frames comes first: ~40
# simulated s with one peer; a flush catches the frames up, and small MAVLink batches cost
# more), and beyond which a flush no longer waits for the digest in progress (a caller that
# never calls on_tick: 32 MB is about 8 simulated minutes).
_RELEASE_BYTES = 4 << 20
_MERGE_BUFFER_BYTES = 3 << 20  # made at start for the merge (more is made if needed)
_HOLD_MAX_BYTES = 32 << 20
# an MCAP message record's header: opcode 5, record length, channel id (then its sequence, log
# time and publish time, little-endian: 4, 8 and 8 bytes)
_MCAP_HEAD = struct.Struct("<BQH")
_LOG_LEVEL = {
    0: Log.FATAL,
    1: Log.FATAL,
    2: Log.FATAL,
    3: Log.ERROR,
    4: Log.WARNING,
    5: Log.INFO,
    6: Log.INFO,
    7: Log.DEBUG,
}


# Hand-packed foxglove.PoseInFrame / FrameTransforms (their field numbers; proto3 wire format,
# see _StateBatch). world (z-up ENU) -> ned: no translation, 180 degrees about the north-east
# diagonal.
_WORLD_TO_NED = (
    b"\x12\x05world\x1a\x03ned\x22\x1b"
    + struct.pack("<BdBdBd", 0x09, 0.0, 0x11, 0.0, 0x19, 0.0)
    + b"\x2a\x24"
    + struct.pack("<BdBdBdBd", 0x09, _SQRT_HALF, 0x11, _SQRT_HALF, 0x19, 0.0, 0x21, 0.0)
)


def _num(v: float) -> float | str:
    return v if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))


class TickDigest:
    """The digest that `on_tick` records; `rerun` computes the same.

    Kind "fold" (the compiled kernel, whose plant keeps `Plant.digest`): the plant folds its whole
    state (state vector, ESC loops, bus current, landed flag, tick) into a running 64-bit digest
    after every physics tick, in compiled code. The recorder samples it every `stride` ticks
    (the state's period and the full digest's interval have it as a divisor: 20 ticks at the
    default 50 Hz), so a difference at any tick changes every later sample, and the first
    differing sample names the tick at which it appeared to within `stride` ticks. Every
    `full_every` ticks the sample also holds `vehicle.control_digest()` (a CRC-32 of the state
    beyond the plant's: autopilot, timers, mode, mission, gusts; ~8 us) in its low 32 bits
    (xored in); a vehicle without it, the CRC-32 of `vehicle.state_digest()`.

    Kinds "work" and "x" (another kernel, a plant without `digest`): a CRC-32 every tick.
    Every tick it covers the plant's whole state: with the compiled kernel, its work array (the
    state vector, ESC loops, battery, held inputs, failures and wind: one `zlib.crc32` of the
    buffer, ~0.3 us); otherwise the state vector, landed flag, bus current and tick. Every
    `full_every` ticks it also folds in `vehicle.state_digest()` (the autopilot's integrators
    and filters, timers, mode, mission, the gust generator), which costs ~50-70 us a call, two to
    three times a whole loop tick with the compiled kernel: at the default (`FULL_DIGEST_TICKS`,
    100 ms) it costs ~0.6 us a tick. A difference anywhere in the plant shows at the very tick it
    appears; one inside the autopilot shows on the next tick its output moves the plant, and at
    the latest at the next full digest.
    """

    def __init__(self, vehicle: Any, full_every: int, kind: str | None = None) -> None:
        self.vehicle = vehicle
        self.full_every = full_every
        self.full = getattr(vehicle, "state_digest", None)
        plant = vehicle.plant
        work = _plant_work_state(plant)
        usable = work is not None
        self.kind = kind or ("work" if usable else "x")
        if self.kind == "work" and not usable:
            raise RecorderError("tick digest 'work': this plant has no work array (another kernel)")
        self._work = work
        self._pack = struct.Struct(f"<{len(plant.x)}d?dq").pack
        if self.kind == "fold" and getattr(plant, "digest", None) is None:
            raise RecorderError(
                "tick digest 'fold': this plant keeps no running digest (another kernel)"
            )
        self.fn = self._make_fn()

    @staticmethod
    def default_kind(vehicle: Any) -> str | None:
        """ "fold" where the plant keeps its running digest, else None (TickDigest's own choice)."""
        return "fold" if getattr(vehicle.plant, "digest", None) is not None else None

    def _make_fn(self) -> Any:
        """The digest as a closure over what it reads (the per-tick path: ~1 us)."""
        plant, full, every, crc32 = self.vehicle.plant, self.full, self.full_every, zlib.crc32
        if self.kind == "fold":
            # the plant folds its own state in every tick: the rest is the vehicle's control state
            control = getattr(self.vehicle, "control_digest", None)
            reader = getattr(plant, "digest_reader", None)
            if full is not None and control is not None and reader is not None:
                digest = reader()

                def fold_control() -> int:
                    d: int = digest()
                    if plant.tick % every == 0:
                        d ^= control()
                    return d

                return fold_control

            def fold_digest() -> int:
                d: int = plant.digest
                if full is not None and plant.tick % every == 0:
                    d ^= crc32(full())
                return d

            return fold_digest
        if self.kind == "work":
            buf = memoryview(self._work).cast("B")  # the kernel's array lives as long as the plant

            def work_digest() -> int:
                crc = crc32(buf)
                if full is not None and plant.tick % every == 0:
                    crc = crc32(full(), crc)
                return crc

            return work_digest
        pack = self._pack

        def state_digest() -> int:
            crc = crc32(
                pack(*plant.x, bool(plant.landed), float(plant.bus_current_a), int(plant.tick))
            )
            if full is not None and plant.tick % every == 0:
                crc = crc32(full(), crc)
            return crc

        return state_digest

    def __call__(self) -> int:
        return int(self.fn())


FULL_DIGEST_TICKS = 100


def _plant_work_state(plant: Any) -> Any:
    """The state part of the compiled kernel's work array (a view, without its scratch space,
    which `plant.state()` overwrites), or None for another kernel."""
    work = getattr(getattr(plant, "_core", None), "work", None)
    if work is None or getattr(work, "dtype", None) is None:
        return None
    try:
        from .kernel_numba import W_V_DOWN
    except ImportError:
        return None
    view = work[: W_V_DOWN + 1]
    return view if view.flags.c_contiguous else None


def default_full_digest_ticks(params: Any) -> int:
    """Ticks between full digests: 100 (10 Hz at 1 kHz physics), a whole number of autopilot
    periods."""
    rates = params.rates
    hz = getattr(rates, "autopilot_hz", None)
    period = max(1, rates.physics_hz // hz) if hz else 1
    return max(period, (FULL_DIGEST_TICKS // period) * period)


class McapRecorder:
    """Records a run to an MCAP file (see the module docstring for the channels)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        log_rate_hz: float = 50.0,
        *,
        digest_interval_ticks: int = 1000,
        full_digest_ticks: int | None = None,
        flush_interval_s: float = 0.5,
        chunk_size: int = 1 << 20,
    ) -> None:
        if (
            not isinstance(log_rate_hz, (int, float))
            or not math.isfinite(log_rate_hz)
            or log_rate_hz <= 0
        ):
            raise RecorderError(f"log rate {log_rate_hz!r} Hz: expected a positive rate")
        if not isinstance(digest_interval_ticks, int) or digest_interval_ticks < 1:
            raise RecorderError(
                f"digest interval {digest_interval_ticks!r}: expected a positive number of ticks"
            )
        self.path = Path(path)
        self.log_rate_hz = float(log_rate_hz)
        self.digest_interval_ticks = digest_interval_ticks
        if full_digest_ticks is not None and (
            not isinstance(full_digest_ticks, int) or full_digest_ticks < 1
        ):
            raise RecorderError(
                f"full digest every {full_digest_ticks!r} ticks: expected a positive integer"
            )
        self.full_digest_ticks = full_digest_ticks
        self.flush_interval_s = flush_interval_s
        self.error: str | None = None  # the write failure that stopped the recording, if any
        self.dropped = 0  # records that could not be encoded (logged, not fatal)
        self._closed = False
        self._started = False
        self._live = False  # started, not closed, no write failure
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in on_close
            self._writer = McapFileWriter(self._file, chunk_size=chunk_size, background=True)
            # every message waits here and reaches the file in log-time order (see _flush)
            self._order = TimeOrder(self._writer)
            self._add = self._order.add_message
            self._writer.start(profile="", library=f"dodeca-sitl {_version()}")
            self._writer.flush()
            self._writer.sync()
        except OSError as exc:
            self._stop_writer()
            raise RecorderError(
                f"log {self.path}: cannot be written ({exc.strerror or exc})"
            ) from None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._mavlink: dict[tuple[str, str], tuple[int, MavlinkProto]] = {}
        self._mav_later: list[tuple[Any, ...]] = []  # messages kept for the next batch
        self._last_flush = time.monotonic()
        self._crcs: list[int] = []
        self._digest_first = 0
        self._input_seq = 0
        self._mav_seq = 0
        self._mode: Any = None
        self._vehicle: Any = None
        self._pending: list[tuple[int, Any, Any]] = []
        self._before_start = False
        self.tick_stride = 1  # set by on_start: the runner calls on_tick at multiples of it
        self._digest_stride = 1  # ticks between digest samples (tick_stride but with a tap)
        # the log tap (`_tap_tick`): the rows the compiled plant writes, what has been read of them
        self._tap: Any = None
        self._ctrl: dict[int, int] = {}  # control digests taken, by tick, not yet folded in
        self._ctrl_upto = -1  # the last tick at which on_tick took one
        self._row_mode: Any = None  # the mode of the last row scanned
        self._tap_pend: list[tuple[Any, Any]] = []  # (ticks, fold digests) not yet in _crcs
        self.bad_packets = 0  # bad packets told to on_bad_packet while recording
        self._bad_sec = -1  # the second of sim time the count in progress is for
        self._bad_n = 0
        self._bad_raw = 0
        self._bad_dropped = 0
        self._bad_last_us = 0
        self._bad_reasons: dict[str, int] = {}
        self._period = 1
        self._take_vehicle_events: Any = None  # the vehicle's own drain_events, once teed
        self._events_held: list[Any] = []  # taken by a flush, for the vehicle's caller
        self._batch: _StateBatch | None = None
        self._sample_state: Any = self._write_state  # the batch's own sample once started

    # --- channels ------------------------------------------------------------------------------

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._writer.register_schema(name=name, encoding=encoding, data=data)
            self._schemas[name] = sid
        return sid

    def _channel(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
    ) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schema(schema_name, schema_encoding, schema_data)
            cid = self._writer.register_channel(
                topic=topic, message_encoding=message_encoding, schema_id=sid
            )
            self._channels[topic] = cid
        return cid

    def _json_channel(self, topic: str, schema: str) -> int:
        return self._channel(
            topic, schema, "jsonschema", json.dumps(_JSON_SCHEMAS[schema]).encode(), "json"
        )

    def _proto_channel(self, topic: str, schema_name: str, schema_data: bytes) -> int:
        return self._channel(topic, schema_name, "protobuf", schema_data, "protobuf")

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, by topic."""
        if self._live:
            self._mav_catch_up()
            self._emit_state()
        by_id = self._writer.counts_so_far()
        for cid, n in self._order.counts().items():
            by_id[cid] = by_id.get(cid, 0) + n
        return {topic: by_id.get(cid, 0) for topic, cid in self._channels.items()}

    def _write(self, cid: int, topic: str, time_us: int, data: bytes, sequence: int = 0) -> None:
        self._add(cid, time_us * 1000, data, time.time_ns(), sequence)

    def _write_json(
        self, topic: str, schema: str, time_us: int, obj: dict[str, Any], sequence: int = 0
    ) -> None:
        cid = self._channels.get(topic) or self._json_channel(topic, schema)
        self._write(cid, topic, time_us, json.dumps(obj, separators=(",", ":")).encode(), sequence)

    # --- failure handling ----------------------------------------------------------------------

    @property
    def active(self) -> bool:
        return self._live

    @property
    def late_records(self) -> int:
        """Records that came after the log had been written past their time (written out of
        log-time order; 0 unless a caller stamps a record with an earlier time than the sim
        time it was told before)."""
        return self._order.late

    def _fail(self, exc: BaseException) -> None:
        if isinstance(exc, OSError) or (isinstance(exc, ValueError) and "closed file" in str(exc)):
            self._live = False
            if self.error is None:
                why = getattr(exc, "strerror", None) or exc
                self.error = f"log {self.path}: write failed ({why}); recording stopped"
                log.error("dodeca-sitl: %s", self.error)
                notify = getattr(self._vehicle, "notify", None)
                if notify is not None:  # an event: the bridge sends it as STATUSTEXT
                    notify("log_failed", "Log write failed: recording stopped", Severity.ERROR)
            self._stop_writer()
            self._order.discard()
            try:
                self._file.close()
            except OSError:
                pass
            self._closed = True
        else:
            self.dropped += 1
            if self.dropped == 1:
                log.warning("dodeca-sitl: log record dropped: %s: %s", type(exc).__name__, exc)

    # --- hooks ---------------------------------------------------------------------------------

    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        if self._closed:
            return
        params = vehicle.params
        rates = params.rates
        period = rates.physics_hz / self.log_rate_hz
        if self.log_rate_hz > rates.physics_hz or abs(period - round(period)) > 1e-9:
            self.on_close()
            try:
                self.path.unlink()  # a refused start leaves no empty log behind
            except OSError:
                pass
            raise RecorderError(
                f"log rate {self.log_rate_hz:g} Hz: expected a rate that divides the physics rate "
                f"{rates.physics_hz} Hz into whole ticks"
            )
        self._period = int(round(period))
        self._vehicle = vehicle
        if self.full_digest_ticks is None:
            self.full_digest_ticks = default_full_digest_ticks(params)
        self._digest = TickDigest(vehicle, self.full_digest_ticks, TickDigest.default_kind(vehicle))
        self._digest_fn = self._digest.fn
        # With the plant's running digest, nothing is due between multiples of the stride: the
        # runner calls on_tick only there (it reads tick_stride once on_start has returned).
        stride = (
            math.gcd(self._period, self.full_digest_ticks) if self._digest.kind == "fold" else 1
        )
        self.tick_stride = stride if vehicle.tick % stride == 0 else 1
        self._digest_stride = self.tick_stride
        self._dt_us = rates.dt_us
        try:
            self._setup_channels()
            self._write_metadata(vehicle, argv, seed)
            self._attach_params(params)
            self._write_param_table(vehicle)
            self._tee_events(vehicle)
            self._order.reserve(_MERGE_BUFFER_BYTES)
            self._started = True
            self._live = True
            self._before_start = True  # inputs the runner applied before calling on_start
            for pending in self._pending:
                self.on_input(*pending)
            self._before_start = False
            self._pending = []
            self._digest_first = vehicle.tick
            self._crcs = [self._digest_fn()]
            self._has_mode = hasattr(vehicle, "mode")
            self._mode = getattr(vehicle, "mode", None)
            if self._mode is not None:
                self._write_mode(vehicle.tick, self._mode)
            self._write_state(vehicle)
            if self._batch is not None:
                self._sample_state = self._batch.sample
            tapped = self._tap_tick(vehicle)
            if tapped is not None:  # the usual case: the compiled plant writes the samples
                self.on_tick = tapped  # type: ignore[method-assign]
            self._emit_state()
            self._order.release(self._watermark_ns())
            self._writer.flush()
            self._writer.sync()  # a file that cannot take the start is an error now, not later
        except OSError as exc:
            self._stop_writer()
            raise RecorderError(
                f"log {self.path}: cannot be written ({exc.strerror or exc})"
            ) from None

    def on_input(self, tick: int, item: Any, result: Any = None) -> None:
        if not self._started and not self._closed:
            self._pending.append((tick, item, result))  # recorded (flagged) once on_start comes
            return
        if not self.active:
            return
        try:
            self._input_seq += 1
            seq = self._input_seq
            time_us = tick * self._dt_us
            if item is None or type(item).__name__ == "PilotInput":
                rec: dict[str, Any] = {
                    "seq": seq,
                    "tick": tick,
                    "present": item is not None,
                    "source": result if isinstance(result, str) else "",
                }
                if item is not None:
                    rec.update(
                        roll=item.roll, pitch=item.pitch, yaw=item.yaw, throttle=item.throttle
                    )
                if self._before_start:
                    rec["before_start"] = True
                self._write_json("/pilot", "dodeca.Pilot", time_us, rec, seq)
                return
            res = input_to_dict(result) if dataclasses.is_dataclass(result) else None
            rec = {
                "seq": seq,
                "tick": tick,
                "time_us": time_us,
                "input": input_to_dict(item),
                "result": res,
            }
            if self._before_start:
                rec["before_start"] = True
            self._write_json("/inputs", "dodeca.Input", time_us, rec, seq)
            if type(item).__name__ == "SetParam" and (
                result is None or getattr(result, "ok", False)
            ):
                getter = getattr(self._vehicle, "get_param", None)
                value = getter(item.name) if getter is not None else None
                value = item.value if value is None else value
                self._write_json(
                    "/parameters",
                    "dodeca.Parameters",
                    time_us,
                    {
                        "kind": "change",
                        "tick": tick,
                        "params": [{"name": item.name, "value": _num(float(value))}],
                    },
                )
        except Exception as exc:  # noqa: BLE001 - the vehicle flies on whatever the log does
            self._fail(exc)

    def on_mavlink(
        self, time_us: int, direction: str, peer: tuple[str, int], raw: bytes, msg: Any
    ) -> None:
        """One MAVLink message in or out (see `on_mavlink_frames`, which the bridge calls with
        a datagram's frames at once)."""
        raw = raw if type(raw) is bytes else bytes(raw)
        self.on_mavlink_frames(time_us, direction, peer, ((raw, msg),), raw)

    # A frame decoder (bytes -> message or None) given by the bridge (`use_mavlink_decoder`): with
    # it a datagram of several frames is kept as its bytes only (see `on_mavlink_frames`).
    _mav_decode: Any = None

    def use_mavlink_decoder(self, decode: Any) -> None:
        """`decode(raw)`: the message of a whole frame, or None (the bridge's pymavlink). The
        bridge calls this before the run: the batches' compiled functions are loaded now
        (compiled, the first time on a machine: ~2 s), not at the first batch, inside the loop."""
        self._mav_decode = decode
        from .logcodec_numba import warm_up

        warm_up()

    def on_mavlink_frames(
        self,
        time_us: int,
        direction: str,
        peer: tuple[str, int],
        frames: Sequence[tuple[bytes, Any]],
        data: bytes | None = None,
    ) -> None:
        """The frames of one datagram ((raw bytes, msg) pairs, in order; `data` their bytes end
        to end, if the caller has them), each with its own sequence number. The loop pays one
        append here, nothing per frame: the datagram is kept (its bytes only where there are
        several frames and a decoder, else its frames too: they must not change afterwards)
        and its frames become records, and a STATUSTEXT a /log record, in batches
        (`_mav_catch_up`, at every flush; once _MAV_LATER_MAX frames wait, a flush comes)."""
        if not self._live:
            return
        try:
            first = self._mav_seq
            n = len(frames)
            seq = self._mav_seq = first + n
            keep = frames if n == 1 or data is None or self._mav_decode is None else None
            later = self._mav_later
            later.append((time_us, direction, peer, data, n, keep, time.time_ns(), first))
            if seq - later[0][7] >= _MAV_LATER_MAX:
                self._flush()  # their batch, and what it lets the merge write out
            elif (
                seq >> 6 != first >> 6
                and time.monotonic() - self._last_flush >= self.flush_interval_s
            ):
                self._flush()  # on_tick flushes too; this is for a run whose ticks are far apart
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def _mav_text(self, time_us: int, publish_ns: int, direction: str, msg: Any) -> None:
        """A STATUSTEXT's /log record: `_write_log`'s, with its datagram's publish time."""
        m = self._log_msg
        m.timestamp.seconds, m.timestamp.nanos = divmod(time_us * 1000, 1_000_000_000)
        m.level = _LOG_LEVEL.get(int(getattr(msg, "severity", 6)), Log.INFO)
        m.message = str(getattr(msg, "text", ""))
        m.name = f"STATUSTEXT {direction}"
        self._add(self._log_cid, time_us * 1000, m.SerializeToString(), publish_ns, 0)

    def _mav_entry(
        self, key: tuple[str, str], msg: Any, codec: MavlinkProto | None = None
    ) -> tuple[int, MavlinkProto]:
        """The (channel id, codec) of a direction and message type, made on first use (from
        `codec`, else from `msg`)."""
        entry = self._mavlink.get(key)
        if entry is None:
            direction, name = key
            if codec is None:
                codec = mavlink_codec(msg if name != "BAD_DATA" else _Bad())
            topic = f"/mavlink/{direction}/{name}"
            entry = (self._proto_channel(topic, codec.schema_name, codec.schema_data), codec)
            self._mavlink[key] = entry
        return entry

    def _mav_catch_up(self) -> None:
        """Write the MAVLink frames kept (see `on_mavlink_frames`), each with its own log time,
        publish time and sequence, and each STATUSTEXT's /log record, in the order they came.

        The datagrams are split into frames at once (`_MavFrames`). A frame's channel is its
        direction and type: for a whole frame, its message id's (`mavlink_codec_of_id`, else
        the type of its message), else its message's (BAD_DATA if it has none). Whole frames of
        a `blockable` type are grouped by channel, peer and shape (magic, length, payload
        length); a group of _MAV_BLOCK_MIN frames or more is a block of records (MCAP message
        headers included), all blocks made in one compiled pass (`write_blocks`), written in
        runs of consecutive frames of a channel; the other frames are encoded one by one, with
        their message. All go to the merge stage, which puts them in log-time order with the
        other sources' records at the next flush."""
        later = self._mav_later
        if not later:
            return
        self._mav_later = []
        f = _MavFrames(later, self._mav_decode)
        if not f.n:
            return
        chans, slot, groups = self._mav_channels(f)
        texts = [c for c, (cid, codec) in enumerate(chans) if codec.msg_name == "STATUSTEXT"]
        if texts:
            import numpy as np

            for k in np.flatnonzero(np.isin(slot, texts)).tolist():
                d = int(f.dgram[k])
                self._mav_text(f.times[d], f.pubs[d], f.dirs[d], f.msg(k))
        self._mav_write(f, chans, slot, *self._mav_blocks(f, chans, groups))

    def _mav_channels(self, f: _MavFrames) -> tuple[list[tuple[int, MavlinkProto]], Any, Any]:
        """The batch's channels ((channel id, codec) each), each frame's channel (an index
        into them), and the groups of whole frames: (frames sorted by channel, peer and shape,
        where each group starts in that order, each group's channel)."""
        import numpy as np

        chans: list[tuple[int, MavlinkProto]] = []
        chan_of_key: dict[tuple[str, str], int] = {}

        def chan(key: tuple[str, str], msg: Any, codec: MavlinkProto | None = None) -> int:
            c = chan_of_key.get(key)
            if c is None:
                c = chan_of_key[key] = len(chans)
                chans.append(self._mav_entry(key, msg, codec))
            return c

        b = f.batch
        whole = np.flatnonzero(b.ok)
        key = (f.dir_of_peer[f.peer_of[whole]] << 24 | b.msgid[whole]) << 34
        key |= f.peer_of[whole] << 17 | (b.magic[whole] & 1) << 16
        key |= b.lengths[whole] << 8 | b.plen[whole]  # (a frame is at most 280 bytes)
        by_key = np.argsort(key, kind="stable")
        whole, key = whole[by_key], key[by_key]
        bounds = np.array([0, *(np.flatnonzero(key[1:] != key[:-1]) + 1).tolist(), len(whole)])
        group_chan = []
        of_id: dict[int, int] = {}  # (direction, message id) -> channel
        firsts, codes = whole[bounds[:-1]].tolist(), (key[bounds[:-1]] >> 34).tolist()
        for k, code in zip(firsts, codes, strict=True):
            c = of_id.get(code)
            if c is None:
                direction = f.directions[code >> 24]
                codec = mavlink_codec_of_id(code & 0xFFFFFF)
                msg = f.msg(k) if codec is None else None
                get_type = getattr(msg, "get_type", None)
                if codec is not None:
                    c = chan((direction, codec.msg_name), None, codec)
                elif callable(get_type):
                    c = chan((direction, get_type()), msg)
                else:  # no message or no type: each frame of this id by its own
                    c = -1
                of_id[code] = c
            group_chan.append(c)
        slot = np.full(f.n, -1, dtype=np.int64)
        slot[whole] = np.repeat(group_chan, np.diff(bounds))
        for k in np.flatnonzero(slot < 0).tolist():  # few: not whole frames, untyped messages
            msg = f.msg(k)
            try:
                name = msg.get_type()
            except AttributeError:
                name = "BAD_DATA"
            slot[k] = chan((f.directions[f.dir_of_peer[f.peer_of[k]]], name), msg)
        return chans, slot, (whole, bounds, group_chan)

    def _mav_blocks(
        self, f: _MavFrames, chans: list[tuple[int, MavlinkProto]], groups: Any
    ) -> tuple[Any, Any, list[Any]]:
        """The blocks of records: each frame's block (-1: none) and row in it, and each block's
        records (a frames x record size uint8 array, MCAP message headers included)."""
        import numpy as np

        whole, bounds, group_chan = groups
        sizes = np.diff(bounds)
        blockable = [c >= 0 and chans[c][1].blockable for c in group_chan]
        big = (sizes >= _MAV_BLOCK_MIN) & np.array(blockable, dtype=bool)
        block = np.full(f.n, -1, dtype=np.int64)
        block[whole] = np.repeat(np.where(big, np.cumsum(big) - 1, -1), sizes)
        row = np.zeros(f.n, dtype=np.int64)
        row[whole] = np.arange(len(whole)) - np.repeat(bounds[:-1], sizes)
        if not big.any():
            return block, row, []
        b = f.batch
        made = []  # (program, frames, peer, head) of each block
        for g in np.flatnonzero(big).tolist():
            k0 = int(whole[bounds[g]])
            peer = int(f.peer_of[k0])
            cid, codec = chans[group_chan[g]]
            shape = (int(b.lengths[k0]), int(b.magic[k0]), int(b.plen[k0]))
            prog = codec.block_program(*shape, len(f.peer_fields[peer]))
            head = _MCAP_HEAD.pack(5, 22 + len(prog.template), cid)
            made.append((prog, int(sizes[g]), peer, head))
        in_block = whole[np.repeat(big, sizes)]
        heads = np.stack((f.seq[in_block], f.log_ns[in_block], f.pub_ns[in_block]), axis=1)
        out = write_blocks(b, in_block, made, f.peer_fields, heads, (4, 8, 8))
        blocks = []
        at = 0
        for prog, rows, _, head in made:
            width = len(head) + 20 + len(prog.template)
            blocks.append(out[at : at + rows * width].reshape(rows, width))
            at += rows * width
        return block, row, blocks

    def _mav_write(
        self,
        f: _MavFrames,
        chans: list[tuple[int, MavlinkProto]],
        slot: Any,
        block: Any,
        row: Any,
        blocks: list[Any],
    ) -> None:
        """Each channel's frames in order: runs of one block as record blocks, the others one by
        one (a whole frame of a blockable type without its message: fields from its payload)."""
        import numpy as np

        order = np.argsort(slot.astype(np.int16 if len(chans) < 2**15 else np.int64), kind="stable")
        by, bl = slot[order], block[order]
        cuts = np.flatnonzero((by[1:] != by[:-1]) | (bl[1:] != bl[:-1]) | (bl[1:] < 0)) + 1
        run_at = [0, *cuts.tolist()]
        first = order[run_at]
        log_ns = f.log_ns[order]  # numpy: a block's index entries are packed from it at once
        log_times = log_ns.tolist()
        add, add_block = self._add, self._order.add_record_block
        runs = zip(
            run_at,
            [*run_at[1:], f.n],
            by[run_at].tolist(),
            bl[run_at].tolist(),
            row[first].tolist(),
            first.tolist(),
            strict=True,
        )
        for a, end, c, g, r, k in runs:
            cid, codec = chans[c]
            if g >= 0:
                add_block(cid, log_ns[a:end], blocks[g][r : r + end - a].reshape(-1))
                continue
            d = int(f.dgram[k])
            # a whole frame of a blockable type: its fields come from its payload, so a message
            # is passed only if one was kept (none is decoded for it)
            msg = f.kept_msg(k) if codec.blockable and f.batch.ok[k] else f.msg(k)
            data = codec.encode(f.dirs[d], f.peers[d], f.raw(k), msg)
            add(cid, log_times[a], data, f.pubs[d], int(f.seq[k]))

    def on_bad_packet(self, time_us: int, peer: tuple[str, int], raw: bytes, reason: str) -> None:
        """A datagram or frame the bridge rejected (bad CRC, truncated, unknown id, refused by
        signing...): counted; its bytes recorded if fewer than BAD_RAW_PER_S came this second."""
        if not self._live:
            return
        try:
            sec = time_us // 1_000_000
            if sec != self._bad_sec:
                self._write_bad_count(time_us)
                self._bad_sec = sec
            self.bad_packets += 1
            self._bad_n += 1
            self._bad_last_us = time_us
            key = _DIGITS.sub("N", str(reason))[
                :80
            ]  # "unknown message id N": one key, not thousands
            reasons = self._bad_reasons
            if key not in reasons and len(reasons) >= _BAD_REASONS_MAX:
                key = "other"
            reasons[key] = reasons.get(key, 0) + 1
            if self._bad_raw >= BAD_RAW_PER_S:
                self._bad_dropped += 1
                return
            self._bad_raw += 1
            data = bytes(raw)
            self._write_json(
                "/mavlink/bad",
                "dodeca.BadPacket",
                time_us,
                {
                    "time_us": time_us,
                    "peer": f"{peer[0]}:{peer[1]}",
                    "reason": str(reason)[:200],
                    "length": len(data),
                    "raw_hex": data[:BAD_RAW_MAX_BYTES].hex(),
                    "truncated": len(data) > BAD_RAW_MAX_BYTES,
                },
            )
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def _write_bad_count(self, now_us: int) -> None:
        """The count of the second in progress, logged at the end of that second (or `now_us`,
        sim time now, if sooner: the run ends): no later record is earlier, which keeps the
        log in time order without holding the others back for it."""
        if not self._bad_n:
            return
        self._write_json(
            "/mavlink/bad_count",
            "dodeca.BadPacketCount",
            min((self._bad_sec + 1) * 1_000_000, now_us),
            {
                "time_us": self._bad_last_us,
                "second": self._bad_sec,
                "count": self._bad_n,
                "total": self.bad_packets,
                "raw_recorded": self._bad_raw,
                "raw_dropped": self._bad_dropped,
                "reasons": self._bad_reasons,
            },
        )
        self._bad_n = self._bad_raw = self._bad_dropped = 0
        self._bad_reasons = {}

    def on_tick(self, vehicle: Any) -> None:
        """After a physics step: the digest, the state when due, the mode if it changed, a flush
        when due. Between multiples of `tick_stride` nothing is due (a runner that calls every
        tick costs one test here)."""
        tick = vehicle.tick
        if tick % self.tick_stride or not self._live:
            return
        try:
            samples = self._crcs
            samples.append(self._digest_fn())
            if len(samples) * self.tick_stride >= self.digest_interval_ticks:
                self._write_digest(tick)
            if tick % self._period == 0:
                self._sample_state(vehicle)
            mode = vehicle.mode if self._has_mode else None
            if mode is not self._mode and mode != self._mode:
                self._mode = mode
                self._write_mode(tick, mode)
            if self._bad_n and tick * self._dt_us // 1_000_000 != self._bad_sec:
                self._write_bad_count(tick * self._dt_us)  # the second is over
            if (self.tick_stride > 1 or tick & 15 == 0) and (
                time.monotonic() - self._last_flush >= self.flush_interval_s
                or (not self._mav_later and self._order.held_bytes > _RELEASE_BYTES)
            ):
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    # --- the log tap -----------------------------------------------------------------------------

    def _tap_tick(self, vehicle: Any) -> Any:
        """`on_tick` with a log tap: the compiled plant writes each state sample itself, in its
        tick loop (`Plant.attach_tap`: the plant's sample, the autopilot's setpoints and commands,
        time, mode, arming, landed flag and the running digest, one row every `_period` ticks),
        so the runner calls on_tick only every `full_digest_ticks`, for the control digest, the
        rows' mode changes, the batch and the flush. The records and digests are those of the
        per-tick path; publish times are spread over the wall time between two reads of the rows.
        None where it does not apply (the Python plant or autopilot, a log period that does not
        divide the full digest's)."""
        batch = self._batch
        plant = vehicle.plant
        slots = getattr(vehicle, "status_slots", lambda: None)()
        control = getattr(vehicle, "control_digest", None)
        full = int(self.full_digest_ticks or 0)
        if (
            batch is None
            or not batch._compiled
            or slots is None
            or slots[0] is not batch._ap_state
            or control is None
            or getattr(vehicle, "state_digest", None) is None
            or self._digest.kind != "fold"
            or self._digest_stride != self._period
            or full % self._period
            or vehicle.tick % full
            or not self._has_mode
            or not hasattr(plant, "attach_tap")
        ):
            return None
        tap = batch.use_tap(slots[1], float(vehicle.mode.value), self._period, self._dt_us)
        if not plant.attach_tap(tap, slots[0], self._tap_full):
            batch.tap = None
            return None
        self._tap = tap
        self.tick_stride = full
        self._row_mode = float(vehicle.mode.value)
        ctrl, dt_us = self._ctrl, self._dt_us
        from .kernel_numba import T_MODE_ROW as mode_row

        drain_at = batch.ROWS - full // self._period - 1  # so that one more stride cannot fill it
        monotonic = time.monotonic
        order = self._order

        def on_tick(v: Any) -> None:
            tick = plant.tick
            if tick % full or not self._live:
                return
            try:
                ctrl[tick] = control()
                self._ctrl_upto = tick
                k = int(tap[0])
                if tap[mode_row] >= 0.0:  # a row whose mode differs from the one before it
                    self._tap_modes(k)
                if k >= drain_at:
                    self._tap_drain()
                if self._bad_n and tick * dt_us // 1_000_000 != self._bad_sec:
                    self._write_bad_count(tick * dt_us)  # the second is over
                if monotonic() - self._last_flush >= self.flush_interval_s or (
                    not self._mav_later and order.held_bytes > _RELEASE_BYTES
                ):
                    self._flush()
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)

        return on_tick

    def _tap_modes(self, k: int) -> None:
        """/mode records for the mode changes in the tap's first k rows, from the first row the
        plant marked (T_MODE_ROW), each at the tick of the first row that shows it, unless
        on_event has written it already."""
        from .kernel_numba import T_MODE_ROW

        tap, batch = self._tap, self._batch
        assert batch is not None
        first = int(tap[T_MODE_ROW])
        if first < 0:
            return
        tap[T_MODE_ROW] = -1.0
        col = batch.column
        rows = batch._rows
        kind = type(self._mode)
        for i in range(first, k):
            m = rows[i, col + 1]
            if m == self._row_mode:
                continue
            self._row_mode = m
            tick = int(rows[i, col]) // self._dt_us
            mode = kind(int(m))
            if mode != self._mode:  # else on_event has written it, at the change's own tick
                self._mode = mode
                self._write_mode(tick, mode)

    def _tap_full(self) -> None:
        """The plant filled the tap (on_tick was not called for a while): read it out."""
        if not self._live:
            self._detach_tap()
            return
        try:
            self._tap_drain()
            if self._order.held_bytes > _HOLD_MAX_BYTES:  # on_tick has not come for minutes
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
            if self._tap is not None:
                self._detach_tap()

    def _tap_drain(self) -> None:
        """The tap's rows as records (`_StateBatch.emit`), their digests into `_crcs`."""
        tap, batch = self._tap, self._batch
        assert batch is not None
        k = int(tap[0])
        if not k:
            return
        self._tap_modes(k)
        import numpy as np

        col = batch.column
        rows = batch._rows[:k]
        ticks = rows[:, col].astype(np.int64) // self._dt_us
        bits = np.ascontiguousarray(rows[:, col + 4]).view(np.uint64)
        self._tap_pend.append((ticks, bits))
        batch.emit()  # empties the tap
        self._tap_digests()

    def _tap_digests(self) -> None:
        """The tap's digest samples into `_crcs` (and /digest records), each at a multiple of
        `full_digest_ticks` with its control digest folded in as `TickDigest` does; those whose
        control digest on_tick has not taken yet wait. A sample whose tick on_tick was never
        called at (a caller that skipped it) is left out: the records go on after a gap."""
        import numpy as np

        if not self._tap_pend:
            return
        ticks = np.concatenate([t for t, _ in self._tap_pend])
        bits = np.concatenate([b for _, b in self._tap_pend])
        ctrl, full = self._ctrl, int(self.full_digest_ticks or 1)
        stride, crcs = self._digest_stride, self._crcs
        n = int(np.searchsorted(ticks, self._ctrl_upto, side="right"))  # the rest wait
        due = np.flatnonzero(ticks[:n] % full == 0)
        due_ticks = ticks[due].tolist()
        start = self._digest_first + len(crcs) * stride
        if (
            n
            and ticks[0] == start
            and ticks[n - 1] - ticks[0] == (n - 1) * stride
            and all(t in ctrl for t in due_ticks)
        ):  # the usual case: in step, every control digest there
            bits[due] ^= np.array([ctrl.pop(t) for t in due_ticks], dtype=np.uint64)
            vals = bits[:n]
            per = -(-self.digest_interval_ticks // stride)  # samples a record
            if crcs:  # the record in progress first
                take = per - len(crcs)
                crcs.extend(vals[:take].tolist())
                vals = vals[take:]
                if len(crcs) >= per:
                    self._write_digest()
                    crcs = self._crcs
            while len(vals) >= per:  # whole records straight from the array
                self._write_digest_values(vals[:per])
                vals = vals[per:]
            crcs.extend(vals.tolist())
        else:
            for tick, d in zip(ticks[:n].tolist(), bits[:n].tolist(), strict=True):
                if tick % full == 0:
                    c = ctrl.pop(tick, None)
                    if c is None:  # never taken: a gap
                        if crcs:
                            self._write_digest(tick)
                            crcs = self._crcs
                        self._digest_first = tick + stride
                        continue
                    d ^= c
                if tick != self._digest_first + len(crcs) * stride:
                    if crcs:
                        self._write_digest(tick)
                        crcs = self._crcs
                    self._digest_first = tick
                crcs.append(d)
                if len(crcs) * stride >= self.digest_interval_ticks:
                    self._write_digest(tick)
                    crcs = self._crcs
        self._tap_pend = [(ticks[n:], bits[n:])] if n < len(ticks) else []
        for t in [t for t in ctrl if t <= self._ctrl_upto and t < self._digest_first]:
            del ctrl[t]  # taken at a tick with no row (cannot happen while the period divides)

    def _tap_close(self, tick: int) -> None:
        """At the end: the control digest of the last tick if due and not taken, every row."""
        control = getattr(self._vehicle, "control_digest", None)
        full = int(self.full_digest_ticks or 1)
        if tick % full == 0 and tick > self._ctrl_upto and control is not None:
            self._ctrl[tick] = control()
        self._ctrl_upto = max(self._ctrl_upto, tick)
        self._tap_drain()
        self._tap_digests()

    def _detach_tap(self) -> None:
        if self._tap is None:
            return
        self._tap = None
        self._vehicle.plant.detach_tap()

    def _emit_state(self) -> None:
        """Write out the state samples kept (the batch's, or the tap's rows)."""
        if self._tap is not None:
            self._tap_drain()
        elif self._batch is not None:
            self._batch.emit()

    def on_event(self, event: Any) -> None:
        """A VehicleEvent (arming, failsafe, fault, hard landing, mission progress)."""
        if not self.active:
            return
        try:
            time_us = int(event.time_us)
            sev = int(event.severity)
            if event.kind == "mode" and self._mode is not None:  # the mode record at its own tick
                mode = type(self._mode)(int(event.value))
                if mode != self._mode:
                    self._mode = mode
                    self._write_mode(time_us // self._dt_us, mode)
            self._write_json(
                "/events",
                "dodeca.Event",
                time_us,
                {
                    "time_us": time_us,
                    "kind": event.kind,
                    "text": event.text,
                    "severity": sev,
                    "value": _num(float(event.value)),
                },
            )
            self._write_log(time_us, sev, event.text, f"event {event.kind}")
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def on_close(self) -> None:
        if self._closed:
            return
        self._take_events()  # those the vehicle's caller has not drained yet are logged too
        self._closed = True
        self._live = False
        try:
            if self._started and self._vehicle is not None and self.error is None:
                self._mav_catch_up()
                tick = self._vehicle.tick
                self._write_bad_count(tick * self._dt_us)
                if self._tap is not None:
                    self._tap_close(tick)
                if len(self._crcs) > 0:
                    self._write_digest(tick)
                if (
                    tick > self._digest_first - self._digest_stride
                ):  # the last ticks, short of a stride
                    self._crcs = [self._digest_fn()]
                    rec = (
                        DigestRecord(tick, b"", 1, struct.pack("<Q", self._crcs[0]))
                        if (self._digest.kind == "fold")
                        else DigestRecord(tick, struct.pack("<I", self._crcs[0]))
                    )
                    self._write(
                        self._digest_cid,
                        "/digest",
                        tick * self._dt_us,
                        self._digest_codec.encode(rec),
                    )
                    self._crcs = []
            self._emit_state()
            self._order.release()  # all of it: nothing comes after
            self._writer.finish()
            self._file.flush()
            self._file.close()
        except (OSError, ValueError) as exc:
            if self.error is None:
                self.error = (
                    f"log {self.path}: close failed ({getattr(exc, 'strerror', None) or exc})"
                )
                log.error("dodeca-sitl: %s", self.error)
            try:
                self._file.close()
            except OSError:
                pass
        finally:
            self._detach_tap()  # the plant steps on without it

    # --- what is written -----------------------------------------------------------------------

    def _setup_channels(self) -> None:
        from .plant import PlantState

        self._state_codec = DataclassProto(PlantState, "VehicleState")
        self._state_cid = self._proto_channel(
            "/vehicle/state", self._state_codec.schema_name, self._state_codec.schema_data
        )
        self._pose_cid = self._proto_channel(
            "/vehicle/pose", "foxglove.PoseInFrame", file_descriptor_set(PoseInFrame.DESCRIPTOR)
        )
        self._tf_cid = self._proto_channel(
            "/tf", "foxglove.FrameTransforms", file_descriptor_set(FrameTransforms.DESCRIPTOR)
        )
        self._log_msg = Log()
        self._log_cid = self._proto_channel(
            "/log", "foxglove.Log", file_descriptor_set(Log.DESCRIPTOR)
        )
        self._digest_codec = DataclassProto(DigestRecord)
        self._digest_cid = self._proto_channel(
            "/digest", self._digest_codec.schema_name, self._digest_codec.schema_data
        )
        self._autopilot_codec: DataclassProto | None = None

    def _write_metadata(self, vehicle: Any, argv: list[str], seed: int) -> None:
        import numpy

        from .bench import cpu_name
        from .params import params_to_dict

        params = vehicle.params
        kernel = getattr(getattr(vehicle, "plant", None), "kernel", None)
        meta = {
            "format": FORMAT,
            "version": _version(),
            "build": build_id(),
            "python": sys.version.split()[0],
            "numpy": numpy.__version__,
            "kernel": str(getattr(kernel, "name", type(kernel).__name__)),
            "autopilot": str(getattr(vehicle, "autopilot", "")),
            "cpu": cpu_name(),
            "machine": platform.machine(),
            "platform": platform.platform(),
            "airframe": str(params.vehicle.name),
            "params_source": str(params.source),
            "params": json.dumps(params_to_dict(params), separators=(",", ":")),
            "seed": str(int(seed)),
            "argv": json.dumps([str(a) for a in argv]),
            "physics_hz": str(params.rates.physics_hz),
            "dt_us": str(params.rates.dt_us),
            "log_rate_hz": repr(self.log_rate_hz),
            "digest_interval_ticks": str(self.digest_interval_ticks),
            "full_digest_ticks": str(self.full_digest_ticks),
            "tick_digest": self._digest.kind,
            "tick_stride": str(self._digest_stride),  # ticks between digest samples
            "start_tick": str(int(vehicle.tick)),
            "started_utc": _dt.datetime.now(_dt.UTC).isoformat(),
        }
        self._writer.add_metadata(METADATA_NAME, meta)

    def _attach_params(self, params: Any) -> None:
        source = Path(str(params.source))
        try:
            data = source.read_bytes()
        except OSError:
            return  # parameters built in memory: the metadata holds the full set anyway
        now = time.time_ns()
        self._writer.add_attachment(
            create_time=now, log_time=0, name=source.name, media_type="application/toml", data=data
        )

    def _write_param_table(self, vehicle: Any) -> None:
        table = vehicle.param_table() if hasattr(vehicle, "param_table") else []
        rows = [
            {
                "name": p.name,
                "value": _num(float(p.value)),
                "is_int": bool(p.is_int),
                "min": _num(float(p.min_value)),
                "max": _num(float(p.max_value)),
            }
            for p in table
        ]
        self._write_json(
            "/parameters",
            "dodeca.Parameters",
            vehicle.time_us,
            {"kind": "all", "tick": vehicle.tick, "params": rows},
        )

    def _tee_events(self, vehicle: Any) -> None:
        """Record every event the runner drains from the vehicle, without taking them from it."""
        original = getattr(vehicle, "drain_events", None)
        if original is None:
            return

        def drain_events() -> list[Any]:
            events = original()
            for e in events:
                self.on_event(e)
            held = self._events_held
            if held:  # taken from the vehicle by a flush (recorded then): theirs, first
                self._events_held = []
                events = held + events
            return events

        try:
            vehicle.drain_events = drain_events
        except AttributeError:  # a slotted vehicle: events reach the log as STATUSTEXT only
            log.info("dodeca-sitl: vehicle events are not teed into the log")
            return
        self._take_vehicle_events = original

    def _write_state(self, vehicle: Any) -> None:
        """The state sample (/vehicle/state, /vehicle/pose, /tf, /autopilot), into the batch."""
        batch = self._batch
        if batch is None:
            ap = DataclassProto(AutopilotSample)
            self._autopilot_codec = ap
            self._autopilot_cid = self._proto_channel("/autopilot", ap.schema_name, ap.schema_data)
            batch = self._batch = _StateBatch(
                vehicle,
                self._order,
                self._state_codec,
                ap,
                (self._state_cid, self._pose_cid, self._tf_cid, self._autopilot_cid),
            )
        batch.sample(vehicle)

    def _write_mode(self, tick: int, mode: Any) -> None:
        self._write_json(
            "/mode",
            "dodeca.Mode",
            tick * self._dt_us,
            {"tick": tick, "mode": int(mode), "name": getattr(mode, "name", str(mode))},
        )

    def _write_log(self, time_us: int, severity: int, text: str, name: str) -> None:
        m = self._log_msg
        m.timestamp.seconds, m.timestamp.nanos = divmod(time_us * 1000, 1_000_000_000)
        m.level = _LOG_LEVEL.get(severity, Log.INFO)
        m.message = text
        m.name = name
        self._write(self._log_cid, "/log", time_us, m.SerializeToString())

    def _write_digest(self, end_tick: int | None = None) -> None:
        """A /digest record of the samples in `_crcs` (logged at `end_tick`, else at the last
        sample's tick)."""
        n = len(self._crcs)
        kind = "Q" if self._digest.kind == "fold" else "I"
        self._put_digest(struct.pack(f"<{n}{kind}", *self._crcs), n, end_tick)
        self._crcs = []

    def _write_digest_values(self, values: Any) -> None:
        """A /digest record of `values` (a numpy uint64 array, the "fold" kind) from
        `_digest_first` on, with nothing kept in `_crcs`."""
        self._put_digest(values.astype("<u8").tobytes(), len(values))

    def _put_digest(self, data: bytes, n: int, end_tick: int | None = None) -> None:
        first, stride = self._digest_first, self._digest_stride
        if end_tick is None:
            end_tick = first + (n - 1) * stride
        rec = (
            DigestRecord(first, b"", stride, data)
            if self._digest.kind == "fold"
            else DigestRecord(first, data)
        )
        self._write(
            self._digest_cid, "/digest", end_tick * self._dt_us, self._digest_codec.encode(rec)
        )
        self._digest_first = first + n * stride

    def _flush(self) -> None:
        """Everything held up to the watermark to the writer in log-time order, the chunk to
        the writer thread."""
        self._take_events()
        self._mav_catch_up()
        self._emit_state()
        if self._crcs:  # the digest samples so far as a record: a kill loses no more of them
            self._write_digest()
        self._order.release(self._watermark_ns())
        self._writer.flush()
        self._last_flush = time.monotonic()

    def _watermark_ns(self) -> int:
        """The earliest log time (ns) of any record still to come: nothing that is added to
        the log after now is earlier (see `_flush`, which has just written out what every
        source holds).

        Sim time now bounds them all: inputs, MAVLink in and out, bad packets and events are
        stamped with the vehicle's time when they come (the events waiting in the vehicle were
        taken by `_take_events`), state samples are read up to now, a bad-packet count is
        logged at the end of its second. The exception is the next /digest record with the log
        tap: it is logged at its last sample's tick, and samples wait for the control digest
        of their tick (taken at on_tick, every `full_digest_ticks`), so the next sample's tick
        bounds it (a flush writes the samples taken so far as a record first)."""
        plant_tick = self._vehicle.plant.tick
        tick = plant_tick
        if self._tap is not None:
            tick = min(tick, self._digest_first + len(self._crcs) * self._digest_stride)
            if self._order.held_bytes > _HOLD_MAX_BYTES:  # on_tick never comes (a misuse)
                tick = plant_tick
        return tick * self._dt_us * 1000

    def _take_events(self) -> None:
        """The vehicle's events not yet drained, recorded now (at their own times) and kept for
        its caller's next `drain_events` (see `_tee_events`)."""
        take = self._take_vehicle_events
        if take is not None and self._live:
            events = take()
            if events:
                self._events_held.extend(events)
                for e in events:
                    self.on_event(e)

    def _stop_writer(self) -> None:
        writer = getattr(self, "_writer", None)
        if writer is not None:
            writer.stop_thread()

    def flush(self) -> None:
        """Write out the batches held (state samples, MAVLink messages) and every record up to
        the watermark, in log-time order, to the writer thread, without waiting for it."""
        if not self._live:
            return
        try:
            self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def sync(self) -> None:
        """`flush`, then wait until the writer thread has handed everything to the operating
        system (what a SIGKILL after this would leave: every record up to the watermark, ~0.1 s
        of sim time behind the vehicle at most); a failed write stops the recording as in
        flight."""
        if not self._live:
            return
        try:
            self._flush()
            self._writer.sync()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)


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


class _StateBatch:
    """The state samples (/vehicle/state, /vehicle/pose, /tf, /autopilot) of up to ROWS ticks,
    kept as one float row each and written as four blocks of fixed-size records.

    A sample costs a compiled plant sample and a few array assignments (~5 us) instead of ~35
    us of encoding; `emit` (when the batch is full, and before every flush, sync and close)
    makes the records of the whole batch with numpy. The bytes are those `DataclassProto.encode`
    gives (a test decodes them with the protobuf runtime), except that pose and transform
    timestamps use 5-byte varints so that every record of a channel has one size."""

    ROWS = 500  # 10 s at the default 50 Hz; a flush (every flush_interval_s of wall time) is sooner
    # after the plant's 77 floats: log time, publish time, time, target, attitude target, motor
    # commands, mode, landed, armed (the timestamp varints are added at `emit`)
    _PACK = struct.Struct("<qqq3d3d12di??").pack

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
        self._parts: list[bytes] = []
        self._times: list[int] = []
        # The compiled plant and autopilot: one compiled call copies the plant's sample and the
        # autopilot's setpoints and commands into a row here; the targets come at `emit`.
        cascade = vehicle.cascade
        self._rows_of = getattr(cascade, "telemetry_rows", None)
        self._ap_state = getattr(cascade, "s", None)
        self._ap_n = int(getattr(cascade, "TELEMETRY_FLOATS", 0))
        # a row: the plant's 77 floats, the autopilot's first _ap_n, time, mode, armed, landed
        # and (written by a log tap only, see `use_tap`) the plant's running digest
        self._rows = np.zeros((self.ROWS, 77 + self._ap_n + 5))
        self._pubs: list[int] = []  # each row's publish time (wall ns)
        self.tap: Any = None  # with a log tap: the array whose rows the compiled plant writes
        self._tap_pub = 0  # ... and the wall time (ns) at which its rows were last read
        self._compiled = (
            self._rows_of is not None
            and self._ap_state is not None
            and getattr(vehicle, "autopilot", "") == "compiled"
            and plant.sample_into(self._rows, 0, self._ap_state, self._ap_n)
        )
        self._channels = channels
        self._targets = vehicle.cascade.telemetry_targets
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

    def use_tap(self, mode_at: int, mode: float, period: int, dt_us: int) -> Any:
        """Keep the rows in a log tap (kernel_numba's T_* layout) from now on, for the compiled
        plant to write (Plant.attach_tap), reading the mode and arming at src[mode_at] and
        src[mode_at + 1] (the mode's number is `mode` now); `emit` reads the tap's rows.
        Returns the tap. Rows kept so far are written out first."""
        from . import kernel_numba as kn

        self.emit()
        width = self._rows.shape[1]
        tap = self._np.zeros(kn.T_ROWS + self.ROWS * width)
        tap[kn.T_CAP], tap[kn.T_PERIOD], tap[kn.T_WIDTH] = self.ROWS, period, width
        tap[kn.T_NSRC], tap[kn.T_MODE], tap[kn.T_DT_US] = self._ap_n, mode_at, dt_us
        tap[kn.T_LAST_MODE], tap[kn.T_MODE_ROW] = mode, -1.0
        self._rows = tap[kn.T_ROWS :].reshape(self.ROWS, width)
        self.tap = tap
        self._tap_pub = time.time_ns()
        return tap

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
        """Keep this tick's sample: one compiled call and a tuple (~3 us) with the compiled
        plant and autopilot, else the plant's snapshot and one pack; records at `emit`."""
        plant = self._plant
        if self._compiled:
            pubs = self._pubs
            plant.sample_into(
                self._rows,
                len(pubs),
                self._ap_state,
                self._ap_n,
                plant.time_us,
                vehicle.mode,
                1.0 if vehicle.armed else 0.0,
            )
            pubs.append(time.time_ns())
            if len(pubs) >= self.ROWS:
                self.emit()
            return
        st = plant.state()
        flat: list[float] = []
        for name in self._float_fields:
            v = getattr(st, name)
            flat.extend(v) if isinstance(v, tuple) else flat.append(v)
        floats = struct.pack("<77d", *flat)
        target, att = self._targets()
        armed = vehicle.armed
        if target is None or not armed:
            target = _NAN3
        t = plant.time_us
        parts = self._parts
        parts.append(floats)
        parts.append(
            self._PACK(
                t * 1000,
                time.time_ns(),
                t,
                *target,
                *att,
                *vehicle.motor_cmd_rad_s,
                vehicle.mode,
                plant.landed,
                armed,
            )
        )
        self._times.append(t)
        if len(self._times) >= self.ROWS:
            self.emit()

    def emit(self) -> None:
        """Write the samples kept so far as four blocks of records (one per channel): each
        sample's values as one row of bytes, then each record's bytes gathered from it at once."""
        np = self._np
        if self._compiled:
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
            times: Any = time_us
            armed = rows[:, j + 2] != 0.0
            target, att, cmd = self._rows_of(rows[:, 77:j], armed)  # type: ignore[misc]
            ints = np.stack(
                (time_us * 1000, np.array(pubs, dtype=np.int64), time_us), axis=1
            ).astype("<i8")
            floats = np.concatenate((target, att, cmd), axis=1).astype("<f8")
            parts: tuple[Any, ...] = (
                np.ascontiguousarray(rows[:, :77], dtype="<f8").view(np.uint8),
                ints.view(np.uint8),
                floats.view(np.uint8),
                rows[:, j + 1 : j + 2].astype("<i4").view(np.uint8),
                np.stack((rows[:, j + 3] != 0.0, armed), axis=1).astype(np.uint8),
            )
        else:
            times = self._times
            n = len(times)
            if not n:
                return
            parts = (np.frombuffer(b"".join(self._parts), dtype=np.uint8).reshape(n, -1),)
            self._parts, self._times = [], []
        times_us = np.asarray(times, dtype=np.int64)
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


class _MavFrames:
    """The datagrams a batch of `McapRecorder._mav_catch_up` kept, split into their frames.

    Per datagram (tuples, in order): `times` (us), `dirs`, `peers`, `keeps` (its frames when
    kept, else None), `pubs` (publish time, ns). Per frame (numpy, in order): `dgram` (its
    datagram), `peer_of` (an index into `peer_keys`, (direction, peer) pairs, and their
    `peer_fields`), `seq`, `log_ns`, `pub_ns`; `batch` (`FrameBatch`) has their bytes and
    headers. `raw(k)`, `msg(k)`: frame k's bytes, and its message (the one kept, else decoded
    by `decode`, else None).
    """

    def __init__(self, later: list[tuple[Any, ...]], decode: Any) -> None:
        import numpy as np

        from .logcodec_numba import split_datagrams

        self.times, self.dirs, self.peers, datas, ns, self.keeps, self.pubs, firsts = zip(
            *later, strict=True
        )
        self.decode = decode
        nd = len(later)
        counts = np.array(ns, dtype=np.int64)
        blobs = list(datas)
        if None in blobs:  # kept without their bytes: their frames end to end
            for d in [d for d, b in enumerate(blobs) if b is None]:
                blobs[d] = b"".join([raw for raw, _ in self.keeps[d]])
        size = np.fromiter(map(len, blobs), dtype=np.int64, count=nd)
        buf = np.frombuffer(b"".join([*blobs, bytes(10)]), dtype=np.uint8)
        self.dgram_at = np.cumsum(counts) - counts  # each datagram's first frame
        n = self.n = int(self.dgram_at[-1] + counts[-1])
        starts, lengths = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        byte_at = np.cumsum(size) - size  # each datagram's first byte
        split = split_datagrams(buf, byte_at, size, counts, self.dgram_at, starts, lengths)
        for d in np.flatnonzero(split == 0).tolist():  # few: not whole frames end to end
            k, frames = int(self.dgram_at[d]), self.keeps[d]
            each = [len(raw) for raw, _ in frames] if frames is not None else [int(size[d])]
            starts[k : k + len(each)] = int(byte_at[d]) + np.cumsum(each) - each
            lengths[k : k + len(each)] = each
            lengths[k + len(each) : k + ns[d]] = 0  # (bytes the bridge did not send)
        self.batch = FrameBatch(buf, starts, lengths)
        self.dgram = np.repeat(np.arange(nd), counts)
        # the (direction, peer) of each datagram: mostly the same one after another
        ids: dict[tuple[str, tuple[str, int]], int] = {}
        of_dgram = []
        last_dir = last_peer = None
        last = -1
        for d, p in zip(self.dirs, self.peers, strict=True):
            if d is not last_dir or p != last_peer:
                last = ids.setdefault((d, p), len(ids))
                last_dir, last_peer = d, p
            of_dgram.append(last)
        self.peer_keys = list(ids)
        self.peer_fields = [peer_fields(d, p) for d, p in self.peer_keys]
        self.peer_of = np.array(of_dgram)[self.dgram]
        directions: dict[str, int] = {}
        self.dir_of_peer = np.array([directions.setdefault(d, len(directions)) for d, _ in ids])
        self.directions = list(directions)
        self.seq = np.arange(1, n + 1) + np.repeat(np.array(firsts) - self.dgram_at, counts)
        self.log_ns = np.repeat(np.array(self.times, dtype=np.int64) * 1000, counts)
        self.pub_ns = np.repeat(np.array(self.pubs, dtype=np.int64), counts)

    def raw(self, k: int) -> bytes:
        d = int(self.dgram[k])
        frames = self.keeps[d]
        if frames is not None:
            return bytes(frames[k - int(self.dgram_at[d])][0])
        b = self.batch
        return b.buf[b.starts[k] : b.starts[k] + b.lengths[k]].tobytes()

    def kept_msg(self, k: int) -> Any:
        """Frame k's message as the bridge handed it over, or None (none kept, or none made)."""
        d = int(self.dgram[k])
        frames = self.keeps[d]
        return frames[k - int(self.dgram_at[d])][1] if frames is not None else None

    def msg(self, k: int) -> Any:
        msg = self.kept_msg(k)
        if msg is not None:  # else a frame kept as bytes, or sent without one
            return msg
        return self.decode(self.raw(k)) if self.decode is not None else None


class _Bad:
    """Stands for a frame pymavlink could not decode: only its raw bytes are recorded."""

    fieldnames: list[str] = []

    def get_type(self) -> str:
        return "BAD_DATA"


def build_id() -> str:
    """SHA-256 (16 hex digits) of the simulator's source files (sitl/ and mavlink_bridge/).

    `rerun` compares it with its own: identical re-simulation is promised on the same build only.
    """
    import hashlib

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in ("sitl", "mavlink_bridge"):
        for f in sorted((root / pkg).rglob("*.py")):
            try:
                data = f.read_bytes()
            except OSError:
                continue
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + data + b"\0")
    return h.hexdigest()[:16]


def _version() -> str:
    from . import __version__

    return str(__version__)
