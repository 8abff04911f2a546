"""An MCAP writer whose message path costs ~1 us instead of ~15-25 us.

The mcap library's `Writer` builds a record object and a dozen small writes per message, which
at the recorder's ~300 messages per simulated second was the largest part of its cost. This
writer appends each message record to the chunk in progress with one `struct.pack`, keeps the
message index as plain lists, and uses the mcap library's own record classes for everything
that is rare (header, schemas, channels, chunks, indexes, metadata, attachments, statistics,
summary, footer), so the file is what `mcap.writer.Writer` writes: chunked and compressed, with
message indexes after each chunk and a summary with schemas, channels, statistics, chunk,
attachment and metadata indexes and summary offsets. Schemas and channels are written outside
chunks when registered, so a file cut short by a kill still names every channel its chunks use.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from itertools import chain
from typing import IO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish
_OP_MESSAGE = int(Opcode.MESSAGE)
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, records length
_OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)


class McapFileWriter:
    """Writes one MCAP file to a binary stream (zstd chunks; see the module docstring)."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 1 << 20, zstd_level: int = 3) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk = bytearray()
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._chunk_start = 0
        self._chunk_end = 0
        self._chunk_count = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._start_time: int | None = None
        self._end_time = 0
        self._offset = 0
        self._finished = False

    # --- the data section ----------------------------------------------------------------------

    def _write(self, data: bytes | bytearray) -> None:
        self._stream.write(data)
        self._offset += len(data)

    def _record(self, rec: object) -> int:
        """Write one record outside chunks; returns its offset."""
        b = RecordBuilder()
        rec.write(b)  # type: ignore[attr-defined]
        data = b.end()
        at = self._offset
        self._write(data)
        return at

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC)
        self._record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._schemas[sid] = schema
        self._record(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        cid = len(self._channels)
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=schema_id, metadata={})
        self._channels[cid] = channel
        self._record(channel)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        """The hot path: one struct.pack and two list appends."""
        chunk = self._chunk
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        entries.append((log_time, len(chunk)))
        if not chunk:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        chunk += _MESSAGE_HEAD.pack(_OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time)
        chunk += data
        if len(chunk) >= self._chunk_size:
            self._finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        b = RecordBuilder()
        Metadata(name=name, metadata=data).write(b)
        raw = b.end()
        self._metadata_indexes.append(MetadataIndex(offset=self._offset, length=len(raw), name=name))
        self._write(raw)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str, data: bytes) -> None:
        b = RecordBuilder()
        Attachment(create_time=create_time, log_time=log_time, name=name, media_type=media_type, data=data).write(b)
        raw = b.end()
        self._attachment_indexes.append(AttachmentIndex(
            offset=self._offset, length=len(raw), create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))
        self._write(raw)

    def _finish_chunk(self) -> None:
        if not self._chunk:
            return
        raw = bytes(self._chunk)
        for cid, entries in self._index.items():
            self._counts[cid] += len(entries)
        if self._start_time is None or self._chunk_start < self._start_time:
            self._start_time = self._chunk_start
        self._end_time = max(self._end_time, self._chunk_end)
        compressed = self._zstd.compress(raw)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=self._chunk_start,
                      message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw))
        chunk_at = self._record(chunk)
        chunk_len = self._offset - chunk_at
        offsets: dict[int, int] = {}
        parts: list[bytes] = []
        at = self._offset
        for cid, entries in self._index.items():
            offsets[cid] = at
            n = len(entries)
            # MessageIndex: channel id, records length, then (log time, offset) pairs, packed at once
            rec = _INDEX_HEAD.pack(_OP_MESSAGE_INDEX, 6 + 16 * n, cid, 16 * n) + struct.pack(
                f"<{2 * n}Q", *chain.from_iterable(entries))
            parts.append(rec)
            at += len(rec)
        index_data = b"".join(parts)
        self._write(index_data)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end, chunk_start_offset=chunk_at,
            chunk_length=chunk_len, message_index_offsets=offsets, message_index_length=len(index_data),
            compression="zstd", compressed_size=len(compressed), uncompressed_size=len(raw)))
        self._chunk_count += 1
        self._chunk = bytearray()
        self._index = {}

    def flush(self) -> None:
        """End the chunk in progress (if any) and push everything to the operating system."""
        self._finish_chunk()
        self._stream.flush()

    # --- the summary ---------------------------------------------------------------------------

    def finish(self) -> None:
        """End the data section and write the summary and footer (the stream stays open)."""
        if self._finished:
            return
        self._finished = True
        self._finish_chunk()
        self._record(DataEnd(data_section_crc=0))
        summary_start = self._offset
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[object]) -> None:
            if not records:
                return
            start = b.count
            for r in records:
                r.write(b)  # type: ignore[attr-defined]
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=b.count - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        stats = Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=self._chunk_count,
            message_start_time=self._start_time or 0, message_end_time=self._end_time,
            channel_message_counts=dict(self._counts))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        offset_start = summary_start + b.count
        for o in offsets:
            o.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._write(summary)
        self._record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
        self._write(MAGIC)
        self._stream.flush()

    @property
    def message_counts(self) -> dict[int, int]:
        """Messages per channel id in finished chunks."""
        return dict(self._counts)
