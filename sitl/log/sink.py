"""Where every part of the recorder writes: the log's schemas and channels (each registered
once, on first use) and its records, handed to the log-time merge stage
(`sitl.log.mcapfile.TimeOrder`), which puts them in the file in log-time order at a flush."""

from __future__ import annotations

import json
import time
from typing import Any

from foxglove_schemas_protobuf.Log_pb2 import Log

from sitl.log.codec import file_descriptor_set
from sitl.log.mcapfile import McapFileWriter, TimeOrder
from sitl.log.schema import _JSON_SCHEMAS, _LOG_LEVEL


class RecordSink:
    """The channels of a log and the writing of records to them, through the merge stage.

    `add(channel_id, log_time_ns, data, publish_time_ns, sequence)` is the merge stage's own
    `add_message` (the hot path calls it directly); the other writers stamp records with sim
    time in us (log time = sim time since tick 0, publish time = wall time now)."""

    def __init__(self, writer: McapFileWriter, dt_us: int = 1) -> None:
        self.writer = writer
        self.order = TimeOrder(writer)
        self.add = self.order.add_message
        self.dt_us = dt_us  # us a physics tick (set by the recorder's on_start)
        self.channels: dict[str, int] = {}  # channel id by topic
        self._schemas: dict[str, int] = {}
        self._log_msg = Log()
        self.log_cid = -1  # /log, registered by `open_log`

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self.writer.register_schema(name=name, encoding=encoding, data=data)
            self._schemas[name] = sid
        return sid

    def channel(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
    ) -> int:
        """The id of `topic`'s channel, registered (with its schema) on first use."""
        cid = self.channels.get(topic)
        if cid is None:
            sid = self._schema(schema_name, schema_encoding, schema_data)
            cid = self.writer.register_channel(
                topic=topic, message_encoding=message_encoding, schema_id=sid
            )
            self.channels[topic] = cid
        return cid

    def raw_channel(self, topic: str, message_encoding: str) -> int:
        """A channel without a schema (MCAP's schema id 0): bytes as they were on the wire."""
        cid = self.channels.get(topic)
        if cid is None:
            cid = self.writer.register_channel(
                topic=topic, message_encoding=message_encoding, schema_id=0
            )
            self.channels[topic] = cid
        return cid

    def proto_channel(self, topic: str, schema_name: str, schema_data: bytes) -> int:
        """A protobuf channel (`schema_data`: the schema's FileDescriptorSet)."""
        return self.channel(topic, schema_name, "protobuf", schema_data, "protobuf")

    def json_channel(self, topic: str, schema: str) -> int:
        """A JSON channel of one of the log's own JSON schemas (`sitl.log.schema`)."""
        return self.channel(
            topic, schema, "jsonschema", json.dumps(_JSON_SCHEMAS[schema]).encode(), "json"
        )

    def open_log(self) -> None:
        """Register /log (`foxglove.Log`: events and STATUSTEXT)."""
        self.log_cid = self.proto_channel(
            "/log", "foxglove.Log", file_descriptor_set(Log.DESCRIPTOR)
        )

    def write(self, cid: int, time_us: int, data: bytes, sequence: int = 0) -> None:
        """A record at sim time `time_us`, published now."""
        self.add(cid, time_us * 1000, data, time.time_ns(), sequence)

    def write_json(
        self, topic: str, schema: str, time_us: int, obj: dict[str, Any], sequence: int = 0
    ) -> None:
        """`obj` as a compact JSON record on `topic` (its channel made on first use)."""
        cid = self.channels.get(topic) or self.json_channel(topic, schema)
        self.write(cid, time_us, json.dumps(obj, separators=(",", ":")).encode(), sequence)

    def write_log(
        self,
        time_us: int,
        severity: int,
        text: str,
        name: str,
        publish_ns: int | None = None,
    ) -> None:
        """A /log record (MAVLink severity `severity`; published now unless `publish_ns`)."""
        m = self._log_msg
        m.timestamp.seconds, m.timestamp.nanos = divmod(time_us * 1000, 1_000_000_000)
        m.level = _LOG_LEVEL.get(severity, Log.INFO)
        m.message = text
        m.name = name
        pub = time.time_ns() if publish_ns is None else publish_ns
        self.add(self.log_cid, time_us * 1000, m.SerializeToString(), pub, 0)

    def write_mode(self, tick: int, mode: Any) -> None:
        """A /mode record of flight mode `mode` (a FlightMode) at `tick`."""
        self.write_json(
            "/mode",
            "dodeca.Mode",
            tick * self.dt_us,
            {"tick": tick, "mode": int(mode), "name": getattr(mode, "name", str(mode))},
        )

    def counts(self) -> dict[str, int]:
        """Messages written so far (to the file and waiting in the merge stage), by topic."""
        by_id = self.writer.counts_so_far()
        for cid, n in self.order.counts().items():
            by_id[cid] = by_id.get(cid, 0) + n
        return {topic: by_id.get(cid, 0) for topic, cid in self.channels.items()}


class ModeTrack:
    """The flight mode the log has last recorded (/mode): a record at each change, once
    (on_tick, on_event and the log tap's rows may each see the same change)."""

    def __init__(self, sink: RecordSink) -> None:
        self._sink = sink
        self.mode: Any = None  # a FlightMode once started

    def seen(self, tick: int, mode: Any) -> None:
        """The vehicle is in `mode` at `tick`: a /mode record there if that is a change."""
        if mode is not self.mode and mode != self.mode:
            self.mode = mode
            self._sink.write_mode(tick, mode)
