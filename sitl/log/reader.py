"""Reading a run's MCAP log back: metadata, channels, decoded messages, inputs, digests.

`read_log(path)` reads the whole file in one pass with the mcap library's streaming reader, so a
log whose run was killed (no summary, a torn last chunk) reads back up to its last complete
chunk; `RunLog.complete` says whether the summary was there. Messages are decoded with the
schemas stored in the file (protobuf from its FileDescriptorSet, JSON as is).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

from sitl.errors import SitlError
from sitl.log.codec import LogFormatError, decode_proto, input_from_dict
from sitl.log.recorder import METADATA_NAME


class LogReadError(SitlError):
    """A log cannot be opened or lacks what a command needs."""


@dataclass(frozen=True, slots=True)
class LogMessage:
    """One message of a channel: log time is sim time, publish time wall time (both ns)."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes

    @property
    def time_s(self) -> float:
        return self.log_time_ns * 1e-9


@dataclass(frozen=True, slots=True)
class RecordedInput:
    """A typed input as the runner applied it: at `tick`, in `seq` order, with its answer.

    `before_start`: applied before the recorder's on_start (parameters loaded at start-up), so
    before the tick-0 state digest was taken.
    """

    tick: int
    seq: int
    item: Any
    result: dict[str, Any] | None
    before_start: bool = False


@dataclass(slots=True)
class ChannelInfo:
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    messages: list[LogMessage] = field(default_factory=list)

    def decode(self, m: LogMessage) -> dict[str, Any]:
        if self.message_encoding == "json":
            try:
                out = json.loads(m.data)
            except ValueError as exc:
                raise LogFormatError(f"{self.topic}: malformed JSON record ({exc})") from None
            if not isinstance(out, dict):
                raise LogFormatError(
                    f"{self.topic}: expected a JSON object, got {type(out).__name__}"
                )
            return out
        if self.message_encoding == "protobuf":
            return decode_proto(self.schema_data, self.schema_name, m.data)
        raise LogFormatError(f"{self.topic}: unknown message encoding {self.message_encoding!r}")


@dataclass(slots=True)
class RunLog:
    """Everything in a log. `complete` is False for a file without its summary (an interrupted
    run)."""

    path: Path
    channels: dict[str, ChannelInfo]
    metadata: dict[str, dict[str, str]]
    attachments: list[Attachment]
    complete: bool
    statistics: Statistics | None
    truncated: str  # why reading stopped early ("" when the file read to its end)

    @property
    def meta(self) -> dict[str, str]:
        """The simulator's metadata record (version, parameters, seed, command line, ...)."""
        m = self.metadata.get(METADATA_NAME)
        if m is None:
            raise LogReadError(
                f"{self.path}: no {METADATA_NAME!r} metadata record: not a dodeca-sitl log"
            )
        return m

    def topics(self, prefix: str = "") -> list[str]:
        return sorted(t for t in self.channels if t.startswith(prefix))

    def messages(self, topic: str) -> list[LogMessage]:
        ch = self.channels.get(topic)
        return [] if ch is None else ch.messages

    def decoded(self, topic: str) -> Iterator[tuple[LogMessage, dict[str, Any]]]:
        ch = self.channels.get(topic)
        if ch is None:
            return
        for m in ch.messages:
            yield m, ch.decode(m)

    def count(self, topic: str) -> int:
        return len(self.messages(topic))

    @property
    def start_ns(self) -> int:
        times = [ch.messages[0].log_time_ns for ch in self.channels.values() if ch.messages]
        return min(times) if times else 0

    @property
    def end_ns(self) -> int:
        times = [ch.messages[-1].log_time_ns for ch in self.channels.values() if ch.messages]
        return max(times) if times else 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    def inputs(self) -> list[RecordedInput]:
        """Every recorded input (commands and pilot), in the order the runner applied them."""
        from sitl.inputs import PilotInput

        out: list[RecordedInput] = []
        try:
            for _, rec in self.decoded("/inputs"):
                out.append(
                    RecordedInput(
                        int(rec["tick"]),
                        int(rec["seq"]),
                        input_from_dict(rec["input"]),
                        rec.get("result"),
                        bool(rec.get("before_start", False)),
                    )
                )
            for _, rec in self.decoded("/pilot"):
                item = (
                    PilotInput(
                        roll=rec["roll"],
                        pitch=rec["pitch"],
                        yaw=rec["yaw"],
                        throttle=rec["throttle"],
                    )
                    if rec["present"]
                    else None
                )
                out.append(
                    RecordedInput(
                        int(rec["tick"]),
                        int(rec["seq"]),
                        item,
                        None,
                        bool(rec.get("before_start", False)),
                    )
                )
        except (KeyError, TypeError, ValueError) as exc:
            raise LogFormatError(
                f"{self.path}: malformed input record ({type(exc).__name__}: {exc})"
            ) from None
        out.sort(key=lambda r: (not r.before_start, r.tick, r.seq))
        return out

    def digests(self) -> dict[int, int]:
        """The recorded state digests by tick: a CRC-32 every tick (tick digests "work", "x") or
        the plant's running 64-bit digest every `stride` ticks (tick digest "fold")."""
        out: dict[int, int] = {}
        for _, rec in self.decoded("/digest"):
            first = int(rec["first_tick"])
            fold = rec.get("fold") or b""
            if fold:
                stride = int(rec.get("stride") or 1)
                for i in range(len(fold) // 8):
                    out[first + i * stride] = int.from_bytes(fold[8 * i : 8 * i + 8], "little")
                continue
            crcs = rec["crc32"]
            if isinstance(crcs, (bytes, bytearray)):
                crcs = [int.from_bytes(crcs[i : i + 4], "little") for i in range(0, len(crcs), 4)]
            for i, c in enumerate(crcs):
                out[first + i] = int(c)
        return out


def read_log(path: str | Path) -> RunLog:
    """Read a log (complete or interrupted). Raises LogReadError for a file that is not one."""
    p = Path(path)
    try:
        fh = open(p, "rb")  # noqa: SIM115
    except OSError as exc:
        raise LogReadError(f"{p}: cannot be opened ({exc.strerror or exc})") from None
    with fh:
        complete, stats = _summary(fh)
        fh.seek(0)
        schemas: dict[int, Schema] = {}
        by_id: dict[int, ChannelInfo] = {}
        channels: dict[str, ChannelInfo] = {}
        metadata: dict[str, dict[str, str]] = {}
        attachments: list[Attachment] = []
        truncated = ""
        n_records = 0
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                n_records += 1
                if isinstance(rec, Message):
                    ch = by_id.get(rec.channel_id)
                    if ch is not None:
                        ch.messages.append(
                            LogMessage(
                                ch.topic,
                                rec.log_time,
                                rec.publish_time,
                                rec.sequence,
                                bytes(rec.data),
                            )
                        )
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    if rec.id in by_id:
                        continue  # repeated in the summary
                    s = schemas.get(rec.schema_id)
                    info = ChannelInfo(
                        rec.topic,
                        rec.message_encoding,
                        s.name if s else "",
                        s.encoding if s else "",
                        bytes(s.data) if s else b"",
                    )
                    by_id[rec.id] = info
                    channels[rec.topic] = info
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Attachment):
                    attachments.append(rec)
        except (McapError, ValueError, EOFError, OSError) as exc:
            if n_records == 0:
                raise LogReadError(f"{p}: not an MCAP file ({type(exc).__name__}: {exc})") from None
            truncated = f"{type(exc).__name__}: {exc}" or type(exc).__name__
        except Exception as exc:  # noqa: BLE001 - a torn chunk can fail inside a decompressor
            if n_records == 0:
                raise LogReadError(f"{p}: not an MCAP file ({type(exc).__name__}: {exc})") from None
            truncated = f"{type(exc).__name__}: {exc}"
    for ch in channels.values():
        ch.messages.sort(key=lambda m: (m.log_time_ns, m.sequence))
    return RunLog(p, channels, metadata, attachments, complete, stats, truncated)


def _summary(fh: Any) -> tuple[bool, Statistics | None]:
    try:
        summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - no footer, torn file: it is read as a stream instead
        return False, None
    if summary is None:
        return False, None
    return True, summary.statistics


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts and lists as one flat row: {"a.b": 1, "c[0]": 2.0}; bytes as hex."""
    out: dict[str, Any] = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, list):
        if obj and all(not isinstance(v, (dict, list)) for v in obj) or not obj:
            for i, v in enumerate(obj):
                out[f"{prefix}[{i}]"] = v.hex() if isinstance(v, (bytes, bytearray)) else v
            if not obj:
                out[prefix] = ""
        else:
            out[prefix] = json.dumps(obj)
    elif isinstance(obj, (bytes, bytearray)):
        out[prefix] = bytes(obj).hex()
    else:
        out[prefix] = obj
    return out
