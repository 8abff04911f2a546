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

With `background=True` the compression and every write to the stream happen on a writer
thread, in the order they were asked for (zstd and the file write release the GIL): the loop
thread only appends message records and, once a chunk is full or flushed, hands its bytes and
its packed message indexes over. A failed write on that thread is kept and raised by the next
`flush`, `sync` or `finish` on the caller's thread; `sync()` waits until everything handed over
is in the operating system's hands (a SIGKILL loses only what is still queued).

`TimeOrder` stands in front of a writer for callers whose sources produce records in batches
(the recorder's state rows, MAVLink blocks, events): it holds what they add and writes it out
merged, in log-time order across channels, up to a time the caller knows is safe (`release`),
so that the file read front to back never goes back in time (what a streaming reader, `mcap
cat` or a killed run's file shows).
"""

from __future__ import annotations

import queue
import struct
import sys
import threading
import zlib
from array import array
from collections import defaultdict
from itertools import chain
from typing import IO, Any

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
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
_INDEX_HEAD_DTYPE = [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("records", "<u4")]
_OP_MESSAGE_INDEX = int(Opcode.MESSAGE_INDEX)
# Chunk: opcode, record length, start and end time, uncompressed size and CRC, "zstd", records
# length
_CHUNK_HEAD = struct.Struct("<BQQQQII4sQ")
_OP_CHUNK = int(Opcode.CHUNK)


class McapFileWriter:
    """Writes one MCAP file to a binary stream (zstd chunks; see the module docstring)."""

    def __init__(
        self,
        stream: IO[bytes],
        chunk_size: int = 1 << 20,
        zstd_level: int = 1,  # measured on a state-heavy chunk: 1.6x faster than 3, 11 % larger
        background: bool = False,
    ) -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk = bytearray()
        self._index: dict[int, list[Any]] = {}  # (log time, offset) tuples and _IndexRun blocks
        self._chunk_start = 0
        self._chunk_end = 0
        self._chunk_count = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._start_time: int | None = None
        self._end_time = 0
        self._offset = 0  # where the next record goes (the writer thread's, while it runs)
        self._finished = False
        self.error: BaseException | None = None  # a failed write of the writer thread
        self._queue: queue.Queue[tuple[Any, ...] | None] | None = None
        self._thread: threading.Thread | None = None
        if background:
            self._queue = queue.Queue(maxsize=16)  # a slow disk holds the loop back, not memory
            self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
            self._thread.start()

    # --- the writer thread ---------------------------------------------------------------------

    def _run(self) -> None:
        q = self._queue
        assert q is not None
        while True:
            op = q.get()
            if op is None:
                return
            if self.error is not None:
                if op[0] == "sync":
                    op[1].set()
                continue  # after a failure nothing more reaches the file
            try:
                self._do(op)
            except BaseException as exc:  # noqa: BLE001 - raised on the caller's thread instead
                self.error = exc
                if op[0] == "sync":
                    op[1].set()

    def _do(self, op: tuple[Any, ...]) -> None:
        kind = op[0]
        if kind == "chunk":
            self._write_chunk(*op[1:])
        elif kind == "chunks":
            for chunk in op[1]:
                self._write_chunk(*chunk)
        elif kind == "record":
            self._write_record(op[1], op[2])
        elif kind == "flush":
            self._stream.flush()
        elif kind == "call":
            op[1]()
        elif kind == "sync":
            self._stream.flush()
            op[1].set()

    def _submit(self, *op: Any) -> None:
        if self._queue is None:
            self._do(op)
        else:
            self._raise_error()
            self._queue.put(op)

    def _raise_error(self) -> None:
        if self.error is not None:
            raise self.error

    def when_written(self, fn: Any) -> None:
        """Call `fn()` once everything asked for so far is written (on the writer thread, or
        now without one); never after a failed write."""
        self._submit("call", fn)

    def sync(self) -> None:
        """Wait until everything asked for so far is written and flushed to the operating system;
        raises the writer thread's failure, if any."""
        if self._queue is not None and self._thread is not None and self._thread.is_alive():
            done = threading.Event()
            self._queue.put(("sync", done))
            done.wait()
        elif self._queue is None:
            self._stream.flush()
        self._raise_error()

    # --- the data section ----------------------------------------------------------------------

    def _write_record(self, data: bytes, index: Any) -> None:
        """One record outside chunks; `index(offset, length)` makes its summary index entry."""
        at = self._offset
        self._stream.write(data)
        self._offset += len(data)
        if index is not None:
            index(at, len(data))

    def _record(self, rec: object, index: Any = None) -> None:
        b = RecordBuilder()
        rec.write(b)  # type: ignore[attr-defined]
        self._submit("record", b.end(), index)

    def start(self, profile: str = "", library: str = "") -> None:
        self._submit("record", MAGIC, None)
        self._record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._schemas[sid] = schema
        self._record(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        cid = len(self._channels)
        channel = Channel(
            id=cid, topic=topic, message_encoding=message_encoding, schema_id=schema_id, metadata={}
        )
        self._channels[cid] = channel
        self._record(channel)
        return cid

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """One message: one struct.pack and two list appends."""
        chunk = self._chunk
        self._entries(channel_id).append((log_time, len(chunk)))
        self._span(log_time, log_time)
        chunk += _MESSAGE_HEAD.pack(
            _OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time
        )
        chunk += data
        if len(chunk) >= self._chunk_size:
            self._finish_chunk()

    def add_messages(
        self, log_time: int, publish_time: int, messages: tuple[tuple[int, bytes], ...]
    ) -> None:
        """Several (channel id, data) messages of one log time (a state sample's records),
        sequence 0."""
        chunk = self._chunk
        self._span(log_time, log_time)
        pack = _MESSAGE_HEAD.pack
        for channel_id, data in messages:
            self._entries(channel_id).append((log_time, len(chunk)))
            chunk += pack(_OP_MESSAGE, 22 + len(data), channel_id, 0, log_time, publish_time)
            chunk += data
        if len(chunk) >= self._chunk_size:
            self._finish_chunk()

    def add_record_block(self, channel_id: int, log_times: Any, block: Any) -> None:
        """Message records of one channel, already framed (opcode, length, channel id, sequence,
        log and publish times, data), all of one size, in log-time order: `block` is their
        bytes end to end and `log_times` their log times (a list of ints or a numpy integer
        array; `block` bytes or a 1-D uint8 array). MCAP does not ask the messages of a chunk
        to be in log-time order across channels (the message indexes order each one)."""
        n, size = _block_shape(log_times, block)
        if not n:
            return
        chunk = self._chunk
        # the block's index entries as one packed run (log time, offset), not n tuples
        self._entries(channel_id).append(_IndexRun(n, _pairs(log_times, len(chunk), size)))
        self._span(int(log_times[0]), int(log_times[-1]))
        chunk += block if type(block) is bytes else memoryview(block)
        if len(chunk) >= self._chunk_size:
            self._finish_chunk()

    def add_sorted_chunks(self, log_times: Any, channel_ids: Any, sizes: Any, data: Any) -> None:
        """Message records of any channels, already framed, in log-time order, as whole chunks:
        `data` (a 1-D uint8 numpy array, which must not change afterwards: the chunks are its
        slices, handed to the writer thread as they are) their bytes end to end, `log_times`,
        `channel_ids` and `sizes` (numpy integer arrays) theirs. The chunk in progress is ended
        first; the records are cut into chunks of about `chunk_size` (between 2/3 and 3/2 of
        it, or fewer bytes in all) at record boundaries, and all their index entries are packed
        at once."""
        import numpy as np

        n = len(log_times)
        if not n:
            return
        from sitl.log.codec_numba import scatter_rows

        self._finish_chunk()
        ends = np.cumsum(sizes)
        starts = ends - sizes
        # k chunks of about equal size, k the whole number of chunk sizes nearest the total (so
        # a little more than one chunk's worth is one chunk, not a full one and a crumb)
        total = int(ends[-1])
        k = max(1, round(total / max(self._chunk_size, 1)))
        piece = starts * k // total  # a record belongs to the chunk its first byte falls in
        cuts = [0, *(np.flatnonzero(piece[1:] != piece[:-1]) + 1).tolist(), n]
        # The message indexes of all the chunks at once: records grouped by chunk, then
        # channel, in order within each (two stable radix sorts of 16-bit keys); group g is one
        # MessageIndex record, its 15-byte head then its (log time, offset in the chunk) pairs,
        # all end to end: group g's head at 15 g + 16 (its first record), record i's pair at
        # 15 (g + 1) + 16 i. Chunk p's records are at positions cuts[p] to cuts[p + 1] in that
        # order, as they are in the file.
        base = np.repeat(starts[cuts[:-1]], np.diff(cuts))
        by = np.argsort(channel_ids.astype(np.uint16), kind="stable")
        by = by[np.argsort(piece[by].astype(np.uint16), kind="stable")]
        key = piece[by] << 16 | channel_ids[by]
        first = np.flatnonzero(np.concatenate(([True], key[1:] != key[:-1])))  # of each group
        count = np.diff(np.append(first, n))
        group = np.repeat(np.arange(len(first)), count)
        pairs = np.empty((n, 2), dtype="<u8")
        pairs[:, 0] = log_times[by]
        pairs[:, 1] = (starts - base)[by]
        heads = np.zeros(len(first), dtype=_INDEX_HEAD_DTYPE)
        heads["op"] = _OP_MESSAGE_INDEX
        heads["length"] = 6 + 16 * count
        heads["channel"] = key[first] & 0xFFFF
        heads["records"] = 16 * count
        head_at = 15 * np.arange(len(first)) + 16 * first
        index = np.empty(15 * len(first) + 16 * n, dtype=np.uint8)
        scatter_rows(heads.view(np.uint8), 15, head_at, index)
        scatter_rows(
            pairs.reshape(-1).view(np.uint8), 16, 15 * (group + 1) + 16 * np.arange(n), index
        )
        g_cuts = np.searchsorted(first, cuts).tolist()  # each chunk's first group
        g_cids, g_at = heads["channel"].tolist(), head_at.tolist()
        for cid, c in zip(g_cids, count.tolist(), strict=True):
            self._counts[cid] += c
        ops = []
        for p in range(len(cuts) - 1):
            a, b, g0, g1 = cuts[p], cuts[p + 1], g_cuts[p], g_cuts[p + 1]
            at = g_at[g0]
            end = g_at[g1] if g1 < len(g_at) else len(index)
            rel = {g_cids[g]: g_at[g] - at for g in range(g0, g1)}
            raw = data[int(starts[a]) : int(ends[b - 1])]
            ops.append((raw, int(log_times[a]), int(log_times[b - 1]), index[at:end], rel))
        self._submit_ops(ops)

    def _entries(self, channel_id: int) -> list[Any]:
        """The chunk in progress's index entries of a channel."""
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        return entries

    def _span(self, first: int, last: int) -> None:
        """Widen the chunk in progress's log-time span to [first, last] (called before the
        records are appended: an empty chunk takes the span as it is)."""
        if not self._chunk:
            self._chunk_start, self._chunk_end = first, last
            return
        if first < self._chunk_start:
            self._chunk_start = first
        if last > self._chunk_end:
            self._chunk_end = last

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        indexes = self._metadata_indexes

        def index(at: int, length: int) -> None:
            indexes.append(MetadataIndex(offset=at, length=length, name=name))

        self._record(Metadata(name=name, metadata=data), index)

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        indexes = self._attachment_indexes

        def index(at: int, length: int) -> None:
            indexes.append(
                AttachmentIndex(
                    offset=at,
                    length=length,
                    create_time=create_time,
                    log_time=log_time,
                    data_size=len(data),
                    name=name,
                    media_type=media_type,
                )
            )

        self._record(
            Attachment(
                create_time=create_time,
                log_time=log_time,
                name=name,
                media_type=media_type,
                data=data,
            ),
            index,
        )

    def _finish_chunk(self) -> None:
        """Hand the chunk in progress over (its bytes and packed message indexes); start another."""
        if not self._chunk:
            return
        raw = self._chunk
        self._chunk = bytearray()
        index, self._index = self._index, {}
        self._submit_chunks([(raw, self._chunk_start, self._chunk_end, index)])

    def _submit_chunks(self, chunks: list[tuple[Any, int, int, dict[int, list[Any]]]]) -> None:
        """Hand chunks over, in one go: each its bytes (a bytes-like object that must not change
        afterwards), log-time span and message index entries by channel."""
        ops = []
        for raw, start, end, index in chunks:
            rel: dict[int, int] = {}
            parts: list[bytes] = []
            at = 0
            for cid, entries in index.items():
                rel[cid] = at
                # MessageIndex: channel id, records length, (log time, offset) pairs at once
                pairs = _pack_pairs(entries)
                self._counts[cid] += len(pairs) // 16
                rec = _INDEX_HEAD.pack(_OP_MESSAGE_INDEX, 6 + len(pairs), cid, len(pairs)) + pairs
                parts.append(rec)
                at += len(rec)
            ops.append((raw, start, end, b"".join(parts), rel))
        self._submit_ops(ops)

    def _submit_ops(self, ops: list[tuple[Any, int, int, Any, dict[int, int]]]) -> None:
        """Hand chunks over in one go: (bytes, log-time span, message index records, where each
        channel's is in them)."""
        for _, start, end, _, _ in ops:
            if self._start_time is None or start < self._start_time:
                self._start_time = start
            self._end_time = max(self._end_time, end)
        self._chunk_count += len(ops)
        if len(ops) == 1:
            self._submit("chunk", *ops[0])
        elif ops:
            self._submit("chunks", ops)  # the writer thread woken once

    def _write_chunk(
        self, raw: Any, start: int, end: int, index_data: bytes, rel: dict[int, int]
    ) -> None:
        """Compress and write one chunk and its message indexes (the writer thread's part)."""
        compressed = self._zstd.compress(raw)
        head = _CHUNK_HEAD.pack(
            _OP_CHUNK,
            44 + len(compressed),
            start,
            end,
            len(raw),
            zlib.crc32(raw),
            4,
            b"zstd",
            len(compressed),
        )
        chunk_at = self._offset
        self._stream.write(head)
        self._stream.write(compressed)
        chunk_len = len(head) + len(compressed)
        at = chunk_at + chunk_len
        self._stream.write(index_data)
        self._offset = at + len(index_data)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_at,
                chunk_length=chunk_len,
                message_index_offsets={cid: at + r for cid, r in rel.items()},
                message_index_length=len(index_data),
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(raw),
            )
        )

    def flush(self) -> None:
        """End the chunk in progress (if any) and push everything to the operating system (on the
        writer thread: asked for, not waited for; raises an earlier failure of that thread)."""
        self._finish_chunk()
        self._submit("flush")

    # --- the summary ---------------------------------------------------------------------------

    def finish(self) -> None:
        """End the data section and write the summary and footer (the stream stays open)."""
        if self._finished:
            return
        self._finished = True
        try:
            self._finish_chunk()
            self._record(DataEnd(data_section_crc=0))
        finally:
            self.stop_thread()
        self._raise_error()
        summary_start = self._offset
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[object]) -> None:
            if not records:
                return
            start = b.count
            for r in records:
                r.write(b)  # type: ignore[attr-defined]
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=b.count - start,
                )
            )

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        stats = Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count,
            message_start_time=self._start_time or 0,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._counts),
        )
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
        self._write_record(summary, None)
        self._record(
            Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc)
        )
        self._write_record(MAGIC, None)
        self._stream.flush()

    def stop_thread(self) -> None:
        """Let the writer thread write what it was handed, then end it (later writes are made on the
        caller's thread). Safe to call twice, or without a thread."""
        if self._queue is not None and self._thread is not None:
            if self._thread.is_alive():
                self._queue.put(None)
                self._thread.join()
        self._queue = None
        self._thread = None

    @property
    def message_counts(self) -> dict[int, int]:
        """Messages per channel id in finished chunks."""
        return dict(self._counts)

    def counts_so_far(self) -> dict[int, int]:
        """Messages per channel id, the chunk in progress included."""
        out = dict(self._counts)
        for cid, entries in self._index.items():
            out[cid] = out.get(cid, 0) + _count(entries)
        return out


class _IndexRun:
    """The message index entries of a block of records: `n` pairs, packed (`data`)."""

    __slots__ = ("n", "data")

    def __init__(self, n: int, data: bytes) -> None:
        self.n = n
        self.data = data


def _block_shape(log_times: Any, block: Any) -> tuple[int, int]:
    """(records, record size) of an `add_record_block` block: (0, 0) for none."""
    n = len(log_times)
    size, rest = divmod(len(block), n) if n else (0, 0)
    if rest:
        raise ValueError(f"a block of {len(block)} bytes is not {n} records of one size")
    return n, size


def _pairs(log_times: Any, at: int, size: int) -> bytes:
    """(log time, offset) pairs of records of `size` bytes from offset `at`, as uint64s;
    `log_times` a list of ints or a numpy integer array."""
    if not isinstance(log_times, list):  # numpy
        import numpy as np

        n = len(log_times)
        pairs = np.empty((n, 2), dtype="<u8")
        pairs[:, 0] = log_times
        pairs[:, 1] = np.arange(at, at + size * n, size, dtype=np.uint64)
        return pairs.tobytes()
    out = array("Q", bytes(16 * len(log_times)))
    out[0::2] = array("Q", log_times)
    out[1::2] = array("Q", range(at, at + size * len(log_times), size))
    if sys.byteorder != "little":
        out.byteswap()
    return out.tobytes()


def _count(entries: list[Any]) -> int:
    """Index entries in a channel's list: (log time, offset) tuples and packed runs."""
    return sum(e.n if type(e) is _IndexRun else 1 for e in entries)


def _pack_pairs(entries: list[Any]) -> bytes:
    """A channel's index entries, in order, as little-endian uint64 pairs."""
    parts: list[bytes] = []
    pending: list[tuple[int, int]] = []

    def pack_pending() -> None:
        if pending:
            parts.append(struct.pack(f"<{2 * len(pending)}Q", *chain.from_iterable(pending)))
            pending.clear()

    for e in entries:
        if type(e) is _IndexRun:
            pack_pending()
            parts.append(e.data)
        else:
            pending.append(e)
    pack_pending()
    return b"".join(parts)


class TimeOrder:
    """Message records held, then written to a `McapFileWriter` merged in log-time order.

    `add_message` and `add_record_block` take what the writer's methods of those names take;
    `release(upto)` writes every record held whose log time is at most `upto` (ns), in
    log-time order, records of equal times in the order they were added; the rest wait for the
    next release. The caller promises that nothing it adds after a release is earlier than the
    `upto` it gave (its watermark): the file then never goes back in time. A release costs a
    sort of the records held and one copy of their bytes to their places (`scatter_rows`,
    `scatter_records`, compiled), whose result the chunks are made of.
    """

    def __init__(self, writer: McapFileWriter) -> None:
        self._writer = writer
        # segments, in the order they were added: (log times, channel id(s), size(s), bytes);
        # a channel id and size are ints for a block of one channel's equal-sized records
        self._segments: list[tuple[Any, Any, Any, Any]] = []
        self._held_n = 0
        self._held_bytes = 0
        self._earliest: int | None = None  # the smallest log time held (None: none held)
        self._floor = -1  # the last release's watermark: nothing added may be earlier
        # buffers of released chunks the writer has written: reused, since touching fresh
        # memory (page faults) cost more than the merge itself (~1 ms a MB here)
        self._spares: list[Any] = []
        self.late = 0  # records added earlier than that (a caller's broken promise): out of order
        self._new_singles()

    def _new_singles(self) -> None:
        self._buf = bytearray()
        self._times: list[int] = []
        self._cids: list[int] = []
        self._ends: list[int] = []

    @property
    def held(self) -> int:
        """Records held."""
        return self._held_n + len(self._times)

    @property
    def held_bytes(self) -> int:
        return self._held_bytes + len(self._buf)

    @property
    def earliest(self) -> int | None:
        """The smallest log time (ns) held, or None."""
        e = self._earliest
        if self._times:
            t = min(self._times)
            e = t if e is None or t < e else e
        return e

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        buf = self._buf
        buf += _MESSAGE_HEAD.pack(
            _OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time
        )
        buf += data
        if log_time < self._floor:
            self.late += 1
        self._times.append(log_time)
        self._cids.append(channel_id)
        self._ends.append(len(buf))

    def add_record_block(self, channel_id: int, log_times: Any, block: Any) -> None:
        """`McapFileWriter.add_record_block`'s records (one channel, one size, in log-time
        order), held as they are (`block` must not change afterwards)."""
        import numpy as np

        n, size = _block_shape(log_times, block)
        if not n:
            return
        self._close_singles()
        times = np.asarray(log_times, dtype=np.int64)
        if times[0] < self._floor:
            self.late += int(np.count_nonzero(times < self._floor))
        # one array type for the compiled copies: contiguous, writable uint8
        data = np.frombuffer(block, dtype=np.uint8) if type(block) is bytes else block
        if not data.flags.writeable or not data.flags.c_contiguous:
            data = np.array(data, dtype=np.uint8)
        self._hold(times, channel_id, size, data, int(times[0]))

    def _hold(self, times: Any, cids: Any, sizes: Any, data: Any, earliest: int) -> None:
        self._segments.append((times, cids, sizes, data))
        self._held_n += len(times)
        self._held_bytes += len(data)
        if self._earliest is None or earliest < self._earliest:
            self._earliest = earliest

    def _close_singles(self) -> None:
        """The single records added since the last block, as one segment."""
        if not self._times:
            return
        import numpy as np

        times = np.array(self._times, dtype=np.int64)
        ends = np.array(self._ends, dtype=np.int64)
        sizes = np.diff(ends, prepend=0)
        data = np.frombuffer(self._buf, dtype=np.uint8)  # (a new bytearray takes its place)
        cids = np.array(self._cids, dtype=np.int64)
        self._new_singles()
        self._hold(times, cids, sizes, data, int(times.min()))

    def counts(self) -> dict[int, int]:
        """Records held, by channel id."""
        out: dict[int, int] = {}
        for cid in self._cids:
            out[cid] = out.get(cid, 0) + 1
        for times, cids, _, _ in self._segments:
            if isinstance(cids, int):
                out[cids] = out.get(cids, 0) + len(times)
            else:
                for c in cids.tolist():
                    out[c] = out.get(c, 0) + 1
        return out

    def release(self, upto: int | None = None) -> int:
        """Write every record held up to log time `upto` (ns; None: all) in log-time order, as
        whole chunks (`McapFileWriter.add_sorted_chunks`); returns how many."""
        self._close_singles()
        if upto is not None and upto > self._floor:
            self._floor = upto
        segs = self._segments
        if not segs or (upto is not None and self._earliest is not None and self._earliest > upto):
            return 0
        import numpy as np

        from sitl.log.codec_numba import scatter_records, scatter_rows

        times = np.concatenate([t for t, _, _, _ in segs])
        sizes = np.concatenate(
            [np.full(len(t), z, dtype=np.int64) if isinstance(z, int) else z for t, _, z, _ in segs]
        )
        order = np.argsort(times, kind="stable")  # equal times: in the order added
        times = times[order]
        sizes_out = sizes[order]
        n = len(times) if upto is None else int(np.searchsorted(times, upto, side="right"))
        at = np.cumsum(sizes_out)
        # each record's place in the output, the released ones first (they sort first)
        dst = np.empty(len(times), dtype=np.int64)
        dst[order] = at - sizes_out
        buf = self._buffer(int(at[-1]))
        out = buf[: int(at[-1])]
        cids = np.empty(len(times), dtype=np.int64)
        k = 0
        for seg_times, c, z, data in segs:  # each source's records to their places, one pass
            m = len(seg_times)
            if isinstance(z, int):
                scatter_rows(data, z, dst[k : k + m], out)
                cids[k : k + m] = c
            else:
                scatter_records(data, z, dst[k : k + m], out)
                cids[k : k + m] = c
            k += m
        cids = cids[order]
        self._segments = []
        self._held_n = self._held_bytes = 0
        self._earliest = None
        split = int(at[n - 1]) if n else 0
        self._writer.add_sorted_chunks(times[:n], cids[:n], sizes_out[:n], out[:split])
        self._writer.when_written(lambda: self._spare(buf))
        if n < len(times):  # the rest waits, as one segment in order (a copy: the few records
            # behind the watermark, without pinning the released chunks' buffer)
            self._hold(times[n:], cids[n:], sizes_out[n:], out[split:].copy(), int(times[n]))
        return n

    def reserve(self, size: int) -> None:
        """A buffer of `size` bytes for the releases, touched now (before the loop) rather
        than at the first release."""
        import numpy as np

        buf = np.empty(size, dtype=np.uint8)
        buf.fill(0)
        self._spare(buf)

    def _spare(self, buf: Any) -> None:
        """Keep `buf` for reuse (at most two; the writer thread calls this: list operations
        are atomic)."""
        if len(self._spares) < 2:
            self._spares.append(buf)

    def _buffer(self, size: int) -> Any:
        """A uint8 buffer of at least `size` bytes: a spare one if it is big enough."""
        import numpy as np

        spares = self._spares
        while spares:
            buf = spares.pop()
            if len(buf) >= size:
                return buf
        return np.empty(size + size // 4 + 4096, dtype=np.uint8)  # room to grow a little

    def discard(self) -> None:
        """Forget everything held (the recording stopped)."""
        self._segments = []
        self._held_n = self._held_bytes = 0
        self._earliest = None
        self._new_singles()
