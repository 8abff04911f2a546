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
`/scene` and `/tf/rotors` (the 3D scene once a simulated second, `sitl.log.scene_records`),
`/digest` (the vehicle's state digest, see `TickDigest`, one record per
`digest_interval_ticks`), `/mavlink/in/NAME`, `/mavlink/out/NAME` (raw frame, peer and
decoded fields), and `/mavlink/bad_count`, `/mavlink/bad` (packets the bridge rejected: every
one counted, once a second; the raw bytes of at most BAD_RAW_PER_S a second).

The runner calls `on_tick` only at multiples of `tick_stride` (set by `on_start`): with the
plant's running digest nothing is due in between. The plant writes the state samples itself (a
log tap, `sitl.log.tap.LogTap`), and `tick_stride` is the full digest's interval (100 ticks);
where a tap does not apply (a log period that does not divide the full digest's interval, a
start off a multiple of it) on_tick samples the state itself. Chunks are compressed and written on a writer thread
(`McapFileWriter(background=True)`), off the loop.

Time order: every record waits in a merge stage (`sitl.log.mcapfile.TimeOrder`) and a flush writes
out those up to the watermark (`sitl.log.flush.watermark_ns`: the earliest time a source may still produce)
merged in log-time order, so that the file read front to back never goes back in time, across
channels and within each. Interruption: a flush comes at least every `flush_interval_s` of wall
time (and once _RELEASE_BYTES wait), so a killed run loses at most that much, plus the ~0.1 s
of sim time behind the watermark, and the file reads back up to its last complete chunk. A
write that fails in flight stops the recording (logged once, kept in `error`) and never the
vehicle; a file that cannot be written at all is a `RecorderError` at construction.

Here: `McapRecorder`, its hooks and the start and end of a run, and the parts it owns and
calls, one object a concern: the channels and records (`sitl.log.sink.RecordSink`, over the
log's format and schemas in `sitl.log.schema`), the state samples (`sitl.log.state_samples.
StateBatch`, read out of the plant's log tap by `sitl.log.tap.LogTap`), the MAVLink records
(`sitl.log.mavlink_records.MavlinkRecords`), the digests (`sitl.log.digest.DigestRecords`),
the bad packets (`sitl.log.bad_packets.BadPackets`) and the flushes and the vehicle's events
(`sitl.log.flush.Interruption`). Its public names stay importable from here.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame

from sitl.inputs import Severity
from sitl.log.bad_packets import BAD_RAW_MAX_BYTES, BAD_RAW_PER_S, BadPackets
from sitl.log.codec import DataclassProto, MavlinkProto, file_descriptor_set, input_to_dict
from sitl.log.digest import (
    FULL_DIGEST_TICKS,
    DigestRecord,
    DigestRecords,
    TickDigest,
    default_full_digest_ticks,
)
from sitl.log.flush import (
    _HOLD_MAX_BYTES,
    _MERGE_BUFFER_BYTES,
    Interruption,
    watermark_ns,
    write_failure,
)
from sitl.log.mavlink_records import FlushDue, MavlinkRecords
from sitl.log.mcapfile import McapFileWriter
from sitl.log.nav_samples import NavSamples
from sitl.log.scene_records import SceneRecords
from sitl.log.schema import (
    FORMAT,
    METADATA_NAME,
    RecorderError,
    _num,
    _version,
    build_id,
    default_log_path,
)
from sitl.log.sink import ModeTrack, RecordSink
from sitl.log.state_samples import AutopilotSample, StateBatch, autopilot_sample
from sitl.log.tap import LogTap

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


class McapRecorder:
    """Records a run to an MCAP file (see the module docstring for the channels): the run's
    hooks, which hand each record to the part that owns it (schemas and channels, state
    samples, MAVLink records, digests, bad packets, flushes)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        log_rate_hz: float = 50.0,
        *,
        digest_interval_ticks: int = 1000,
        full_digest_ticks: int | None = None,
        flush_interval_s: float = 0.5,
        chunk_size: int = 1 << 20,
        log_imu: bool = False,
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
        self.log_imu = log_imu  # every IMU sample in /sensors/imu (no log tap: on_tick each tick)
        self.error: str | None = None  # the write failure that stopped the recording, if any
        self.dropped = 0  # records that could not be encoded (logged, not fatal)
        self._closed = False
        self._started = False
        self._live = False  # started, not closed, no write failure
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in on_close
            self._writer = McapFileWriter(self._file, chunk_size=chunk_size, background=True)
            # every message waits in the sink's merge stage and reaches the file in log-time
            # order (see _flush)
            self._sink = RecordSink(self._writer)
            self._writer.start(profile="", library=f"dodeca-sitl {_version()}")
            self._writer.flush()
            self._writer.sync()
        except OSError as exc:
            self._stop_writer()
            raise RecorderError(
                f"log {self.path}: cannot be written ({exc.strerror or exc})"
            ) from None
        self._mav = MavlinkRecords(self._sink)
        self._bad = BadPackets(self._sink)
        self._modes = ModeTrack(self._sink)
        self._interrupt = Interruption(flush_interval_s, self.on_event)
        self._input_seq = 0
        self._vehicle: Any = None
        self._pending: list[tuple[int, Any, Any]] = []  # inputs before on_start
        self._before_start = False
        self.tick_stride = 1  # set by on_start: the runner calls on_tick at multiples of it
        #: more metadata for this run, set before on_start (the ArduPilot backend's)
        self.extra_metadata: dict[str, str] = {}
        self._period = 1  # ticks between two state samples
        self._dt_us = 1
        # made by on_start: the digests, the state batch and (the usual case) the log tap
        self._digests: DigestRecords
        self._digest_fn: Any = None
        self._batch: StateBatch
        self._tap: LogTap | None = None
        self._nav: NavSamples | None = None  # /estimator and /sensors
        self._nav_every = 1  # ticks between two of their samples (full_digest_ticks)
        self._scene: SceneRecords | None = None  # /scene and /tf/rotors

    # --- what the recorder tells ---------------------------------------------------------------

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, by topic."""
        if self._live:
            self._mav.catch_up()
            self._emit_state()
        return self._sink.counts()

    @property
    def active(self) -> bool:
        return self._live

    @property
    def flush_interval_s(self) -> float:
        """Wall time (s) between two flushes at most (what a killed run can lose)."""
        return self._interrupt.interval_s

    @flush_interval_s.setter
    def flush_interval_s(self, seconds: float) -> None:
        self._interrupt.interval_s = seconds

    @property
    def late_records(self) -> int:
        """Records that came after the log had been written past their time (written out of
        log-time order; 0 unless a caller stamps a record with an earlier time than the sim
        time it was told before)."""
        return self._sink.order.late

    @property
    def bad_packets(self) -> int:
        """Bad packets told to on_bad_packet while recording."""
        return self._bad.total

    @property
    def _mavlink(self) -> dict[tuple[str, str], tuple[int, MavlinkProto]]:
        """The MAVLink channels made so far: (direction, name) -> (channel id, codec)."""
        return self._mav.channels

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
        self._digest = TickDigest(vehicle, self.full_digest_ticks)
        self._digest_fn = self._digest.fn
        # With the plant's running digest, nothing is due between multiples of the stride: the
        # runner calls on_tick only there (it reads tick_stride once on_start has returned).
        stride = 1 if self.log_imu else math.gcd(self._period, self.full_digest_ticks)
        self.tick_stride = stride if vehicle.tick % stride == 0 else 1
        self._dt_us = self._sink.dt_us = rates.dt_us
        try:
            self._setup_channels()
            self._digests.stride = self.tick_stride  # ticks between digest samples
            self._write_metadata(vehicle, argv, seed)
            self._attach_params(params)
            self._write_param_table(vehicle)
            self._interrupt.tee(vehicle)
            self._sink.order.reserve(_MERGE_BUFFER_BYTES)
            self._started = True
            self._live = True
            self._before_start = True  # inputs the runner applied before calling on_start
            for pending in self._pending:
                self.on_input(*pending)
            self._before_start = False
            self._pending = []
            self._digests.first = vehicle.tick
            self._digests.samples = [self._digest_fn()]
            self._modes.seen(vehicle.tick, vehicle.mode)
            self._start_state(vehicle)
            self._emit_state()
            self._sink.order.release(self._watermark_ns())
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
        if not self._live:
            return
        try:
            self._input_seq += 1
            seq = self._input_seq
            time_us = tick * self._dt_us
            write_json = self._sink.write_json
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
                write_json("/pilot", "dodeca.Pilot", time_us, rec, seq)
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
            write_json("/inputs", "dodeca.Input", time_us, rec, seq)
            if type(item).__name__ == "SetParam" and (
                result is None or getattr(result, "ok", False)
            ):
                value = self._vehicle.get_param(item.name)
                value = item.value if value is None else value
                write_json(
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
        tick costs one test here). With a log tap (the usual case) `_tapped_tick` stands in."""
        tick = vehicle.tick
        if tick % self.tick_stride or not self._live:
            return
        try:
            digests = self._digests
            samples = digests.samples
            samples.append(self._digest_fn())
            if len(samples) * self.tick_stride >= self.digest_interval_ticks:
                digests.write(tick)
            if tick % self._period == 0:
                self._batch.sample(vehicle)
            nav = self._nav
            if nav is not None:
                if self.log_imu:
                    nav.sample_imu(vehicle)
                if tick % self._nav_every == 0:
                    nav.sample(vehicle)
            if self._scene is not None:
                self._scene.tick(vehicle, tick)
            self._modes.seen(tick, vehicle.mode)
            self._bad_second(tick)
            if (self.tick_stride > 1 or tick & 15 == 0) and self._flush_due():
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def _tapped_tick(self, vehicle: Any) -> None:
        """`on_tick` with a log tap: called every `full_digest_ticks`, for the control digest,
        the rows' mode changes and the flush (the plant writes the state samples)."""
        tap = self._tap
        assert tap is not None
        tick = vehicle.plant.tick
        if tick % tap.full or not self._live:
            return
        try:
            tap.tick(tick, vehicle.control_digest())
            if tick % self._nav_every == 0 and self._nav is not None:
                self._nav.sample(vehicle)
            if self._scene is not None:
                self._scene.tick(vehicle, tick)
            self._bad_second(tick)
            if self._flush_due():
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def on_event(self, event: Any) -> None:
        """A VehicleEvent (arming, failsafe, fault, hard landing, mission progress)."""
        if not self._live:
            return
        try:
            time_us = int(event.time_us)
            sev = int(event.severity)
            modes = self._modes
            if event.kind == "mode" and modes.mode is not None:  # the mode at its own tick
                mode = type(modes.mode)(int(event.value))
                if mode != modes.mode:
                    modes.seen(time_us // self._dt_us, mode)
            self._sink.write_json(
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
            self._sink.write_log(time_us, sev, event.text, f"event {event.kind}")
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def on_mavlink(
        self, time_us: int, direction: str, peer: tuple[str, int], raw: bytes, msg: Any
    ) -> None:
        """One MAVLink message in or out (see `on_mavlink_frames`, which the bridge calls with
        a datagram's frames at once)."""
        raw = raw if type(raw) is bytes else bytes(raw)
        self.on_mavlink_frames(time_us, direction, peer, ((raw, msg),), raw)

    def use_mavlink_decoder(self, decode: Any) -> None:
        """`decode(raw)`: the message of a whole frame, or None (the bridge's pymavlink): with
        it a datagram of several frames is kept as its bytes only. The bridge calls this before
        the run (the batches' compiled functions are loaded now, not inside the loop)."""
        self._mav.use_decoder(decode)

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
        append here, nothing per frame: they become records, and a STATUSTEXT a /log record, in
        batches (`MavlinkRecords.catch_up`, at every flush; once _MAV_LATER_MAX frames wait, a
        flush comes)."""
        if not self._live:
            return
        try:
            due = self._mav.keep(time_us, direction, peer, frames, data)
            if due is FlushDue.NOW or (
                due is FlushDue.IF_INTERVAL and self._interrupt.interval_over()
            ):
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def on_datagram(self, time_us: int, topic: str, data: bytes, encoding: str) -> None:
        """A datagram of an outside peer as it was on the wire, on its own schema-less channel
        (`encoding` its message encoding): the ArduPilot JSON backend's servo frames and
        replies, which its re-simulation reads back."""
        if not self._live:
            return
        try:
            self._sink.write(self._sink.raw_channel(topic, encoding), time_us, bytes(data))
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def on_bad_packet(self, time_us: int, peer: tuple[str, int], raw: bytes, reason: str) -> None:
        """A datagram or frame the bridge rejected (bad CRC, truncated, unknown id, refused by
        signing...): counted; its bytes recorded if fewer than BAD_RAW_PER_S came this second."""
        if not self._live:
            return
        try:
            self._bad.add(time_us, peer, raw, reason)
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def on_close(self) -> None:
        if self._closed:
            return
        if self._live:  # the events the vehicle's caller has not drained yet are logged too
            self._interrupt.take()
        self._closed = True
        self._live = False
        try:
            if self._started and self._vehicle is not None and self.error is None:
                self._close_records(self._vehicle.tick)
            self._emit_state()
            self._sink.order.release()  # all of it: nothing comes after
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

    def _close_records(self, tick: int) -> None:
        """The records that end the run at `tick`: MAVLink, the bad-packet count, the tap's
        rows, the digest samples and one of the last ticks, short of a stride."""
        self._mav.catch_up()
        self._bad.write_count(tick * self._dt_us)
        if self._tap is not None:
            self._tap.close(tick)
        digests = self._digests
        if digests.samples:
            digests.write(tick)
        if tick > digests.first - digests.stride:
            digests.write_last(tick, self._digest_fn())

    # --- flushes and failures ------------------------------------------------------------------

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

    def _flush_due(self) -> bool:
        return self._interrupt.due(self._mav.waiting, self._sink.order.held_bytes)

    def _bad_second(self, tick: int) -> None:
        """The bad-packet count of a second of sim time that is over at `tick`."""
        now_us = tick * self._dt_us
        if self._bad.second_over(now_us):
            self._bad.write_count(now_us)

    def _flush(self) -> None:
        """Everything held up to the watermark to the writer in log-time order, the chunk to
        the writer thread."""
        if self._live:
            self._interrupt.take()
        self._mav.catch_up()
        self._emit_state()
        if self._digests.samples:  # the samples so far as a record: a kill loses no more of them
            self._digests.write()
        self._sink.order.release(self._watermark_ns())
        self._writer.flush()
        self._interrupt.flushed()

    def _watermark_ns(self) -> int:
        """See `sitl.log.flush.watermark_ns`."""
        tap_next = self._digests.next_tick if self._tap is not None else None
        return watermark_ns(
            self._vehicle.plant.tick, self._dt_us, tap_next, self._sink.order.held_bytes
        )

    def _fail(self, exc: BaseException) -> None:
        """A failed write stops the recording (logged once, kept in `error`, told to the
        vehicle as an event) and never the vehicle; a record that could not be encoded is
        dropped (counted in `dropped`, the first logged)."""
        if write_failure(exc):
            self._live = False
            if self.error is None:
                why = getattr(exc, "strerror", None) or exc
                self.error = f"log {self.path}: write failed ({why}); recording stopped"
                log.error("dodeca-sitl: %s", self.error)
                notify = getattr(self._vehicle, "notify", None)
                if notify is not None:  # an event: the bridge sends it as STATUSTEXT
                    notify("log_failed", "Log write failed: recording stopped", Severity.ERROR)
            self._stop_writer()
            self._sink.order.discard()
            try:
                self._file.close()
            except OSError:
                pass
            self._closed = True
        else:
            self.dropped += 1
            if self.dropped == 1:
                log.warning("dodeca-sitl: log record dropped: %s: %s", type(exc).__name__, exc)

    def _stop_writer(self) -> None:
        writer = getattr(self, "_writer", None)
        if writer is not None:
            writer.stop_thread()

    # --- the state samples and the log tap -----------------------------------------------------

    def _start_state(self, vehicle: Any) -> None:
        """The state batch and its first sample, then the log tap where it applies (the plant
        writes the samples from now on, and `_tapped_tick` stands in for on_tick)."""
        sink = self._sink
        ap = DataclassProto(AutopilotSample)
        ap_cid = sink.proto_channel("/autopilot", ap.schema_name, ap.schema_data)
        self._batch = StateBatch(
            vehicle,
            sink.order,
            self._state_codec,
            ap,
            (self._state_cid, self._pose_cid, self._tf_cid, ap_cid),
        )
        self._batch.sample(vehicle)
        full = int(self.full_digest_ticks or 1)
        self._nav = NavSamples(self._sink, vehicle, self.log_imu)  # then every `full` ticks
        self._nav_every = full
        self._scene = SceneRecords(self._sink, vehicle)  # then once a simulated second
        if self.log_imu:  # every tick through on_tick: no tap
            return
        self._tap = LogTap.attach(
            vehicle,
            self._batch,
            self._digests,
            self._modes,
            full,
            self.digest_interval_ticks,
            self._period,
            self._dt_us,
            self._tap_full,
        )
        if self._tap is not None:
            self.tick_stride = full
            self.on_tick = self._tapped_tick  # type: ignore[method-assign]

    def _tap_full(self) -> None:
        """The plant filled the tap (on_tick was not called for a while): read it out."""
        if not self._live:
            self._detach_tap()
            return
        try:
            if self._tap is not None:
                self._tap.drain()
            if self._sink.order.held_bytes > _HOLD_MAX_BYTES:  # on_tick has not come for minutes
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
            self._detach_tap()

    def _detach_tap(self) -> None:
        if self._tap is None:
            return
        tap, self._tap = self._tap, None
        tap.detach()

    def _emit_state(self) -> None:
        """Write out the state samples kept (the tap's rows, or the batch's), the estimate's and
        the sensors'."""
        if self._tap is not None:
            self._tap.drain()
        elif getattr(self, "_batch", None) is not None:
            self._batch.emit()
        if self._nav is not None:
            self._nav.emit()

    # --- what is written at the start ----------------------------------------------------------

    def _setup_channels(self) -> None:
        """The channels of every log, in the order of their ids (the log's bytes depend on it)."""
        from sitl.physics.plant import PlantState

        sink = self._sink
        self._state_codec = DataclassProto(PlantState, "VehicleState")
        self._state_cid = sink.proto_channel(
            "/vehicle/state", self._state_codec.schema_name, self._state_codec.schema_data
        )
        self._pose_cid = sink.proto_channel(
            "/vehicle/pose", "foxglove.PoseInFrame", file_descriptor_set(PoseInFrame.DESCRIPTOR)
        )
        self._tf_cid = sink.proto_channel(
            "/tf", "foxglove.FrameTransforms", file_descriptor_set(FrameTransforms.DESCRIPTOR)
        )
        sink.open_log()
        self._digests = DigestRecords(sink)

    def _write_metadata(self, vehicle: Any, argv: list[str], seed: int) -> None:
        import numpy

        from sitl.machine import cpu_name
        from sitl.params import params_to_dict

        params = vehicle.params
        kernel = vehicle.plant.kernel
        meta = {
            "format": FORMAT,
            "version": _version(),
            "build": build_id(),
            "python": sys.version.split()[0],
            "numpy": numpy.__version__,
            "kernel": str(getattr(kernel, "name", type(kernel).__name__)),
            "autopilot": str(vehicle.autopilot),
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
            "tick_stride": str(self._digests.stride),  # ticks between digest samples
            "start_tick": str(int(vehicle.tick)),
            "started_utc": _dt.datetime.now(_dt.UTC).isoformat(),
            **self.extra_metadata,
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
        rows = [
            {
                "name": p.name,
                "value": _num(float(p.value)),
                "is_int": bool(p.is_int),
                "min": _num(float(p.min_value)),
                "max": _num(float(p.max_value)),
            }
            for p in vehicle.param_table()
        ]
        self._sink.write_json(
            "/parameters",
            "dodeca.Parameters",
            vehicle.time_us,
            {"kind": "all", "tick": vehicle.tick, "params": rows},
        )
