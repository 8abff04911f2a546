"""The log's merge stage (`sitl.log.mcapfile.TimeOrder`): batches from several sources, each in
order, come out of the file in log-time order, equal times in the order they were added, up to
the watermark of each release; the mcap library reads every record back with its index."""

from __future__ import annotations

import io
import random

import numpy as np
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from sitl.log.mcapfile import _MESSAGE_HEAD, McapFileWriter, TimeOrder


def _block(cid: int, times: list[int], size: int, tag: int) -> np.ndarray:
    """Records of one channel and size, already framed: the data is (tag, index) repeated."""
    out = bytearray()
    for i, t in enumerate(times):
        data = (bytes((tag, i % 256)) * size)[:size]
        out += _MESSAGE_HEAD.pack(5, 22 + size, cid, i, t, 0) + data
    return np.frombuffer(bytes(out), dtype=np.uint8).copy()


def test_batches_from_several_sources_come_out_merged_in_time_order():
    rng = random.Random(4)
    buf = io.BytesIO()
    w = McapFileWriter(buf, chunk_size=20_000, background=True)
    w.start(library="test")
    sid = w.register_schema("s", "jsonschema", b"{}")
    chans = [w.register_channel(f"/c{k}", "json", sid) for k in range(5)]
    order = TimeOrder(w)
    added = []  # (time, channel, payload), in the order added
    now = 0
    for step in range(40):  # sources lag behind "now" by up to 300 time units, in batches
        now += 100
        for cid in chans[:3]:  # blocks of records of one size
            times = sorted(rng.randrange(max(0, now - 300), now + 1) for _ in range(6))
            order.add_record_block(cid, times, _block(cid, times, 10 + cid, step))
            added += [
                (t, cid, (bytes((step, i)) * (10 + cid))[: 10 + cid]) for i, t in enumerate(times)
            ]
        for _ in range(3):  # single records, some at equal times
            t = rng.choice((now, now - 50, now - 50))
            data = b"single %d" % len(added)
            order.add_message(chans[4], t, data, 7, 0)
            added.append((t, chans[4], data))
        if step % 7 == 6:
            order.release(now - 300)  # the watermark: nothing added later is earlier
    order.release()
    w.finish()
    assert order.late == 0 and order.held == 0

    got = []
    for r in StreamReader(io.BytesIO(buf.getvalue())).records:  # front to back, no seeking
        if isinstance(r, Message):
            got.append((r.log_time, r.channel_id, r.data))
    # time order; equal times in the order added (a stable sort of what was added)
    assert got == sorted(added, key=lambda rec: rec[0])
    # the summary and message indexes agree: the indexed reader finds every record too
    reader = make_reader(io.BytesIO(buf.getvalue()))
    summary = reader.get_summary()
    assert summary.statistics.message_count == len(added)
    sizes = [c.uncompressed_size for c in summary.chunk_indexes]
    assert len(sizes) > 5 and max(sizes) < 1.5 * 20_000 + 100  # about chunk_size each
    indexed = [(m.log_time, m.channel_id, m.data) for _, _, m in reader.iter_messages()]
    assert sorted(indexed, key=lambda rec: rec[0]) == sorted(added, key=lambda rec: rec[0])


def test_a_record_added_behind_the_watermark_is_counted_late():
    w = McapFileWriter(io.BytesIO())
    w.start()
    cid = w.register_channel("/c", "json", w.register_schema("s", "jsonschema", b"{}"))
    order = TimeOrder(w)
    order.add_message(cid, 100, b"{}", 0)
    order.add_message(cid, 300, b"{}", 0)
    assert order.release(200) == 1 and order.held == 1
    order.add_message(cid, 250, b"{}", 0)  # fine: not before 200
    order.add_message(cid, 150, b"{}", 0)  # a broken promise: written out of order, counted
    assert order.late == 1
    assert order.release() == 3 and order.held == 0
