"""The MCAP recorder: every run, every input, every MAVLink message, in one file.

`McapRecorder(path, log_rate_hz=50.0)` implements `sitl.vehicle.runhooks.RunHooks`. The runner calls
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

Time order: every record waits in a merge stage (`sitl.log.mcapfile.TimeOrder`) and a flush writes
out those up to the watermark (`_watermark_ns`: the earliest time a source may still produce)
merged in log-time order, so that the file read front to back never goes back in time, across
channels and within each. Interruption: a flush comes at least every `flush_interval_s` of wall
time (and once _RELEASE_BYTES wait), so a killed run loses at most that much, plus the ~0.1 s
of sim time behind the watermark, and the file reads back up to its last complete chunk. A
write that fails in flight stops the recording (logged once, kept in `error`) and never the
vehicle; a file that cannot be written at all is a `RecorderError` at construction.

Here: `McapRecorder` (its hooks, channels and records), built on its parts: the log's format
and schemas (`sitl.log.schema`), the digests (`sitl.log.digest`), the state batch
(`sitl.log.state_samples`), the log tap (`sitl.log.tap`), the MAVLink batches
(`sitl.log.mavlink_records`), the bad packets (`sitl.log.bad_packets`) and the flushes and write
failures (`sitl.log.flush`). Its public names stay importable from here.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import math
import os
import platform
import struct
import sys
import time
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from sitl.log.bad_packets import BAD_RAW_MAX_BYTES, BAD_RAW_PER_S, _BadPackets
from sitl.log.codec import DataclassProto, MavlinkProto, file_descriptor_set, input_to_dict
from sitl.log.digest import (
    FULL_DIGEST_TICKS,
    DigestRecord,
    TickDigest,
    _DigestRecords,
    default_full_digest_ticks,
)
from sitl.log.flush import _MERGE_BUFFER_BYTES, _RELEASE_BYTES, _Interruption
from sitl.log.mavlink_records import _MavlinkRecording
from sitl.log.mcapfile import McapFileWriter, TimeOrder
from sitl.log.schema import (
    _JSON_SCHEMAS,
    _LOG_LEVEL,
    FORMAT,
    METADATA_NAME,
    RecorderError,
    _num,
    _version,
    build_id,
    default_log_path,
)
from sitl.log.state_samples import AutopilotSample, _StateBatch, autopilot_sample
from sitl.log.tap import _LogTap

__all__ = [
    "BAD_RAW_MAX_BYTES",
    "BAD_RAW_PER_S",
    "FORMAT",
    "FULL_DIGEST_TICKS",
    "METADATA_NAME",
    "AutopilotSample",
    "DigestRecord",
    "McapRecorder",
    "RecorderError",
    "TickDigest",
    "autopilot_sample",
    "build_id",
    "default_full_digest_ticks",
    "default_log_path",
]

log = logging.getLogger(__name__)


class McapRecorder(_MavlinkRecording, _BadPackets, _LogTap, _DigestRecords, _Interruption):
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
        from sitl.physics.plant import PlantState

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

        from sitl.machine import cpu_name
        from sitl.params import params_to_dict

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
