"""The recorder's MAVLink channels: the datagrams kept by `MavlinkRecords.keep` and written
in batches (`MavlinkRecords.catch_up`): split into frames at once
(`_MavFrames`), grouped by channel, peer and shape, and written as compiled blocks of
records or one by one."""

from __future__ import annotations

import enum
import struct
import time
from collections.abc import Sequence
from typing import Any

from sitl.log.codec import (
    FrameBatch,
    MavlinkProto,
    mavlink_codec,
    mavlink_codec_of_id,
    peer_fields,
    write_blocks,
)
from sitl.log.sink import RecordSink

# MAVLink messages kept for the next batch (`MavlinkRecords.catch_up`); with more, a flush
_MAV_LATER_MAX = 4096
_MAV_BLOCK_MIN = 4  # fewer frames of one channel, peer and shape are encoded one by one
# an MCAP message record's header: opcode 5, record length, channel id (then its sequence, log
# time and publish time, little-endian: 4, 8 and 8 bytes)
_MCAP_HEAD = struct.Struct("<BQH")


class FlushDue(enum.Enum):
    """What `MavlinkRecords.keep` says of a flush."""

    NO = 0
    IF_INTERVAL = 1  # if flush_interval_s has passed since the last
    NOW = 2  # _MAV_LATER_MAX frames wait


class MavlinkRecords:
    """The MAVLink messages kept (`keep`) and written in batches (`catch_up`) on their
    channels, /mavlink/in/NAME and /mavlink/out/NAME (each made on first use), and each
    STATUSTEXT's /log record."""

    def __init__(self, sink: RecordSink) -> None:
        self._sink = sink
        # (direction, message name) -> (channel id, codec)
        self.channels: dict[tuple[str, str], tuple[int, MavlinkProto]] = {}
        self._later: list[tuple[Any, ...]] = []  # datagrams kept for the next batch
        self._seq = 0  # the last frame's sequence number
        # A frame decoder (bytes -> message or None) given by the bridge (`use_decoder`): with
        # it a datagram of several frames is kept as its bytes only (see `keep`).
        self._decode: Any = None

    @property
    def waiting(self) -> bool:
        """Whether frames wait for the next batch."""
        return bool(self._later)

    def use_decoder(self, decode: Any) -> None:
        """`decode(raw)`: the message of a whole frame, or None (the bridge's pymavlink). The
        batches' compiled functions are loaded now (compiled, the first time on a machine:
        ~2 s), not at the first batch, inside the loop."""
        self._decode = decode
        from sitl.log.codec_numba import warm_up

        warm_up()

    def keep(
        self,
        time_us: int,
        direction: str,
        peer: tuple[str, int],
        frames: Sequence[tuple[bytes, Any]],
        data: bytes | None,
    ) -> FlushDue:
        """Keep the frames of one datagram ((raw bytes, msg) pairs, in order; `data` their bytes
        end to end, if the caller has them), each with its own sequence number: one append,
        nothing per frame (its bytes only where there are several frames and a decoder, else
        its frames too: they must not change afterwards). Says whether a flush is due:
        NOW once _MAV_LATER_MAX frames wait, IF_INTERVAL every 64 frames (for a run whose
        ticks are far apart; on_tick flushes too)."""
        first = self._seq
        n = len(frames)
        seq = self._seq = first + n
        keep = frames if n == 1 or data is None or self._decode is None else None
        later = self._later
        later.append((time_us, direction, peer, data, n, keep, time.time_ns(), first))
        if seq - later[0][7] >= _MAV_LATER_MAX:
            return FlushDue.NOW
        if seq >> 6 != first >> 6:
            return FlushDue.IF_INTERVAL
        return FlushDue.NO

    def _text(self, time_us: int, publish_ns: int, direction: str, msg: Any) -> None:
        """A STATUSTEXT's /log record, with its datagram's publish time."""
        self._sink.write_log(
            time_us,
            int(getattr(msg, "severity", 6)),
            str(getattr(msg, "text", "")),
            f"STATUSTEXT {direction}",
            publish_ns,
        )

    def _entry(
        self, key: tuple[str, str], msg: Any, codec: MavlinkProto | None = None
    ) -> tuple[int, MavlinkProto]:
        """The (channel id, codec) of a direction and message type, made on first use (from
        `codec`, else from `msg`)."""
        entry = self.channels.get(key)
        if entry is None:
            direction, name = key
            if codec is None:
                codec = mavlink_codec(msg if name != "BAD_DATA" else _Bad())
            topic = f"/mavlink/{direction}/{name}"
            entry = (self._sink.proto_channel(topic, codec.schema_name, codec.schema_data), codec)
            self.channels[key] = entry
        return entry

    def catch_up(self) -> None:
        """Write the MAVLink frames kept (see `keep`), each with its own log time,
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
        later = self._later
        if not later:
            return
        self._later = []
        f = _MavFrames(later, self._decode)
        if not f.n:
            return
        chans, slot, groups = self._channels(f)
        texts = [c for c, (cid, codec) in enumerate(chans) if codec.msg_name == "STATUSTEXT"]
        if texts:
            import numpy as np

            for k in np.flatnonzero(np.isin(slot, texts)).tolist():
                d = int(f.dgram[k])
                self._text(f.times[d], f.pubs[d], f.dirs[d], f.msg(k))
        self._write(f, chans, slot, *self._blocks(f, chans, groups))

    def _channels(self, f: _MavFrames) -> tuple[list[tuple[int, MavlinkProto]], Any, Any]:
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
                chans.append(self._entry(key, msg, codec))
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

    def _blocks(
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

    def _write(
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
        add, add_block = self._sink.add, self._sink.order.add_record_block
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


class _MavFrames:
    """The datagrams a batch of `MavlinkRecords.catch_up` kept, split into their frames.

    Per datagram (tuples, in order): `times` (us), `dirs`, `peers`, `keeps` (its frames when
    kept, else None), `pubs` (publish time, ns). Per frame (numpy, in order): `dgram` (its
    datagram), `peer_of` (an index into `peer_keys`, (direction, peer) pairs, and their
    `peer_fields`), `seq`, `log_ns`, `pub_ns`; `batch` (`FrameBatch`) has their bytes and
    headers. `raw(k)`, `msg(k)`: frame k's bytes, and its message (the one kept, else decoded
    by `decode`, else None).
    """

    def __init__(self, later: list[tuple[Any, ...]], decode: Any) -> None:
        import numpy as np

        from sitl.log.codec_numba import split_datagrams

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
