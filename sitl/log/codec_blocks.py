"""The records of many MAVLink frames at once: `FrameBatch`, `BlockProgram`, `write_blocks`.

A block program says how `MavlinkProto.encode` writes the record of a whole frame of one shape;
`write_blocks` runs such programs over a batch of frames in one compiled pass
(`sitl.log.codec_numba`). Part of `sitl.log.codec`, which re-exports it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from sitl.log.codec_proto import _varint


@dataclasses.dataclass(frozen=True)
class BlockProgram:
    """How `MavlinkProto.encode` writes the record of a whole frame of one shape (type, magic,
    length, payload length, peer fields' length), for `logcodec_numba.write_records`: the
    record with its constants in place (`template`), where the frame's `n_raw` bytes and the
    peer's fields go (`raw_at`, `peer_at`), and each other byte's place and source (`var_pos`,
    `var_src`: a frame byte's index, or `logcodec_numba.FLAG` / `SIGN`)."""

    template: bytes
    raw_at: int
    n_raw: int
    peer_at: int
    var_pos: Any  # numpy int64
    var_src: Any  # numpy int64

    @property
    def layout(self) -> tuple[int, int, int]:
        return (self.raw_at, self.n_raw, self.peer_at)


# A tail program's codes (`_tail_program`): a constant byte is its value; these mark the others
_PAY = 1 << 16  # | payload offset: that payload byte (zero past the frame's payload length)
_SIGN = 2 << 16  # | payload offset: 0xFF if that payload byte is negative (top bit set), else 0
_HEADER_KEYS = (0x25, 0x2D, 0x35, 0x3D)  # the keys of fields msgid, sysid, compid, seq


def _tail_program(plan: Any) -> list[int] | None:
    """The last part of `MavlinkProto.encode`'s record (b"\xa2\x01", the fields' length, the
    decoded fields as the generated encoder writes them: scalars then arrays, each value
    widened to its fixed-width type, signed 8/16-bit ones with their sign) as one code per
    byte: a constant, `_PAY` | payload offset, `_SIGN` | payload offset; None where the fields
    cannot be read from the payload."""
    if plan is None:
        return None
    fields: list[int] = []
    for key, _, elems in plan:
        fields += key
        for at, n, width, signed in elems:
            fields += [_PAY | (at + i) for i in range(n)]
            fields += [(_SIGN | (at + n - 1)) if signed else 0] * (width - n)
    return [*b"\xa2\x01", *_varint(len(fields)), *fields]


class FrameBatch:
    """Frames laid end to end, what their headers say read at once (`read_headers`).

    Frame k is `lengths[k]` bytes of `buf` (uint8) from `starts[k]`; `buf` goes on at least 10
    bytes past its last frame. `magic[k]` and `plen[k]` are its first two bytes; `ok[k]`: it is
    one whole MAVLink 2 frame (magic 0xFD; 12 bytes, or 25 signed, around the payload length of
    byte 1) or MAVLink 1 frame (magic 0xFE; 8 bytes around it); there `msgid[k]` is its message
    id (bytes 7..9 little-endian, or byte 5).
    """

    def __init__(self, buf: Any, starts: Any, lengths: Any) -> None:
        import numpy as np

        from sitl.log.codec_numba import read_headers

        n = self.n = len(starts)
        self.buf, self.starts, self.lengths = buf, starts, lengths
        self.magic, self.plen = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        self.msgid = np.empty(n, dtype=np.int64)
        self.ok = read_headers(buf, starts, lengths, self.magic, self.plen, self.msgid).view(bool)

    @classmethod
    def of(cls, raws: list[bytes]) -> FrameBatch:
        """The batch of these frames."""
        import numpy as np

        buf = np.frombuffer(b"".join([*raws, bytes(10)]), dtype=np.uint8)
        lengths = np.fromiter(map(len, raws), dtype=np.int64, count=len(raws))
        return cls(buf, np.cumsum(lengths) - lengths, lengths)


def write_blocks(
    batch: FrameBatch,
    frames: Any,
    blocks: list[tuple[BlockProgram, int, int, bytes]],
    peers: list[bytes],
    record_head: Any = None,
    head_widths: tuple[int, ...] = (),
) -> Any:
    """The records of frames `frames` of `batch` (whole frames), block after block, end to end in
    one uint8 array. A block is (program, number of frames, index of its peer's fields in
    `peers`, head): its frames are the next ones of `frames`, its records its program's
    (`MavlinkProto.block_program`), each after a head, the caller's own framing (MCAP's message
    header): the block's head bytes (of one length in all blocks), then the record's integers
    (a row of `record_head`, records x len(head_widths)), little-endian, of `head_widths`
    bytes. One compiled pass (`logcodec_numba.write_records`)."""
    import numpy as np

    from sitl.log.codec_numba import write_records

    programs: dict[int, int] = {}  # id of a program -> its index in `made`
    made: list[BlockProgram] = []
    of_block = []
    for prog, _, _, _ in blocks:
        p = programs.get(id(prog))
        if p is None:
            p = programs[id(prog)] = len(made)
            made.append(prog)
        of_block.append(p)
    rows = np.array([n for _, n, _, _ in blocks], dtype=np.int64)
    n_records = int(rows.sum())
    if record_head is None:
        record_head = np.empty((n_records, 0), dtype=np.int64)
    heads = b"".join([h for _, _, _, h in blocks])
    block_head = np.frombuffer(heads, dtype=np.uint8).reshape(
        len(blocks), len(heads) // len(blocks)
    )
    size = np.array([len(prog.template) for prog in made], dtype=np.int64)
    head_size = block_head.shape[1] + sum(head_widths)
    out = np.empty(int(((size[of_block] + head_size) * rows).sum()), dtype=np.uint8)
    var_len = [len(prog.var_pos) for prog in made]
    peer_len = [len(b) for b in peers]
    write_records(
        batch.buf,
        batch.starts,
        frames,
        rows,
        np.array(of_block, dtype=np.int64),
        np.array([peer for _, _, peer, _ in blocks], dtype=np.int64),
        block_head,
        record_head,
        np.array(head_widths, dtype=np.int64),
        np.frombuffer(b"".join([prog.template for prog in made]), dtype=np.uint8),
        np.cumsum([0, *size.tolist()]),
        np.array([prog.layout for prog in made], dtype=np.int64),
        np.cumsum([0, *var_len]),
        np.concatenate([prog.var_pos for prog in made]),
        np.concatenate([prog.var_src for prog in made]),
        np.frombuffer(b"".join(peers), dtype=np.uint8),
        np.cumsum([0, *peer_len]),
        out,
    )
    return out
