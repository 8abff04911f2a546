"""The MAVLink records of the log made in compiled loops (numba, cached on disk).

`split_datagrams`: the recorder keeps a datagram's bytes (the bridge sends whole frames end to
end) and finds its frames at the next batch: each frame's length is in its header (MAVLink 2:
magic 0xFD, 12 bytes around the payload length of byte 1, 13 more when incompat flag 0x01 says
signed; MAVLink 1: magic 0xFE, 8 bytes around it).

`write_records`: the records of frames of one shape (type, magic, length, payload length,
peer), each made by its shape's program (`MavlinkProto.block_program`: a template holding the
constants, where the frame's bytes and the peer's fields are copied, then the variable bytes:
header fields and decoded fields from the frame's bytes, sign bytes, the signing flag) after a
head of the caller's (the MCAP message header).

`read_headers`: what each frame's header says (magic, payload length, message id, whole or not).

`scatter_records`, `scatter_rows`: records of any sizes, or of one size, each copied to its
place in the output (the log's merge of its sources into log-time order,
`sitl.log.mcapfile.TimeOrder`: a memcpy a record).

They run once per batch, over all its frames (~10 ns a frame to split or read, ~0.07 us a
record). They compile at the first batch on a machine (about a second in all), then load from
numba's cache in milliseconds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

# a program's variable bytes (`MavlinkProto.block_program`): their source, a frame byte's index
# (>= 0), or one of these
FLAG = -1  # the signing flag (incompat flags & 0x01)
SIGN = -2  # SIGN - i: 0xFF if frame byte i has its top bit set, else 0


@njit(cache=True, nogil=True)
def split_datagrams(
    buf: Any, at: Any, size: Any, count: Any, first: Any, start: Any, length: Any
) -> Any:
    """Datagram d is `size[d]` bytes of `buf` from `at[d]`, holding `count[d]` frames: writes
    frame k = first[d] + j's offset in `buf` and length into `start[k]`, `length[k]`. A datagram
    of one frame is that frame whatever its bytes. Returns, per datagram, 1 where its bytes are
    exactly `count[d]` frames of MAVLink 1 or 2 by their headers, else 0 (its entries are then
    left as far as they got: the caller splits that one otherwise)."""
    n = at.shape[0]
    ok = np.zeros(n, dtype=np.uint8)
    for d in range(n):
        p, end, k = at[d], at[d] + size[d], first[d]
        if count[d] == 1:
            start[k], length[k] = p, size[d]
            ok[d] = 1
            continue
        good = True
        for j in range(count[d]):
            if p + 3 > end:
                good = False
                break
            magic = buf[p]
            if magic == 0xFD:
                frame = 12 + np.int64(buf[p + 1]) + (13 if buf[p + 2] & 1 else 0)
            elif magic == 0xFE:
                frame = 8 + np.int64(buf[p + 1])
            else:
                good = False
                break
            start[k + j], length[k + j] = p, frame
            p += frame
        if good and p == end:
            ok[d] = 1
    return ok


@njit(cache=True, nogil=True)
def read_headers(buf: Any, start: Any, length: Any, magic: Any, plen: Any, msgid: Any) -> Any:
    """Frame k is `length[k]` bytes of `buf` from `start[k]` (`buf` goes on 10 bytes past the
    last): writes its first byte, its second (the payload length of a MAVLink frame) and its
    message id into `magic[k]`, `plen[k]`, `msgid[k]`; returns, per frame, 1 where it is one
    whole MAVLink 2 or 1 frame (its length is what its header says), else 0."""
    n = start.shape[0]
    ok = np.zeros(n, dtype=np.uint8)
    for k in range(n):
        p = start[k]
        m, pl = buf[p], np.int64(buf[p + 1])
        magic[k], plen[k] = m, pl
        if m == 0xFD:
            msgid[k] = buf[p + 7] | np.int64(buf[p + 8]) << 8 | np.int64(buf[p + 9]) << 16
            ok[k] = length[k] == 12 + pl + (13 if buf[p + 2] & 1 else 0)
        elif m == 0xFE:
            msgid[k] = buf[p + 5]
            ok[k] = length[k] == 8 + pl
        else:
            msgid[k] = -1
    return ok


@njit(cache=True, nogil=True)
def write_records(
    buf: Any,
    start: Any,
    frames: Any,
    block_rows: Any,
    block_program: Any,
    block_peer: Any,
    block_head: Any,
    record_head: Any,
    head_widths: Any,
    template: Any,
    template_at: Any,
    layout: Any,
    var_at: Any,
    var_pos: Any,
    var_src: Any,
    peers: Any,
    peer_at: Any,
    out: Any,
) -> None:
    """Block b is the next `block_rows[b]` frames of `frames` (indexes into `start`: each a
    frame's offset in `buf`), all of program p = block_program[b]. Its record is the template
    `template[template_at[p]:template_at[p + 1]]` (the constants in place); the frame's bytes
    copied in, `layout[p, 1]` of them at `layout[p, 0]`; peer q = block_peer[b]'s fields
    `peers[peer_at[q]:peer_at[q + 1]]` at `layout[p, 2]`; the variable bytes `var_at[p]` to
    `var_at[p + 1]`, each at `var_pos` from `var_src` (a frame byte, FLAG or a SIGN). Record i
    (of all blocks, in order) is written after its head, the caller's framing (MCAP's message
    header): its block's `block_head[b]` bytes, then its integers `record_head[i]`, each
    little-endian in `head_widths` bytes; the records one after the other into `out`."""
    # unsigned offsets throughout: numba checks a signed index for wraparound, byte by byte
    u = np.uint64
    hb, n_ints = u(block_head.shape[1]), record_head.shape[1]
    i = 0
    o = u(0)
    for b in range(block_rows.shape[0]):
        p, q = block_program[b], block_peer[b]
        t0, size = u(template_at[p]), u(template_at[p + 1] - template_at[p])
        raw, n_raw, at_peer = u(layout[p, 0]), u(layout[p, 1]), u(layout[p, 2])
        v0, v1 = u(var_at[p]), u(var_at[p + 1])
        a0, n_peer = u(peer_at[q]), u(peer_at[q + 1] - peer_at[q])
        for _ in range(block_rows[b]):
            f = u(start[frames[i]])
            for j in range(hb):
                out[o + j] = block_head[b, j]
            o += hb
            for c in range(n_ints):
                v = u(record_head[i, c])
                for j in range(u(head_widths[c])):
                    out[o + j] = (v >> (u(8) * j)) & u(0xFF)
                o += u(head_widths[c])
            for j in range(size):
                out[o + j] = template[t0 + j]
            for j in range(n_raw):
                out[o + raw + j] = buf[f + j]
            for j in range(n_peer):
                out[o + at_peer + j] = peers[a0 + j]
            for j in range(v0, v1):
                src = var_src[j]
                at = o + u(var_pos[j])
                if src >= 0:
                    out[at] = buf[f + u(src)]
                elif src == FLAG:
                    out[at] = buf[f + u(2)] & 1
                else:
                    out[at] = 0xFF if buf[f + u(SIGN - src)] & 0x80 else 0
            o += size
            i += 1


@njit(cache=True, nogil=True)
def scatter_records(src: Any, sizes: Any, dst: Any, out: Any) -> None:
    """`src` holds records end to end, record i `sizes[i]` bytes: copies record i to
    `out[dst[i]:]`."""
    # unsigned offsets and a plain loop: LLVM makes it a vector copy (slices would cost ~10x)
    u = np.uint64
    s = u(0)
    for i in range(sizes.shape[0]):
        n, d = u(sizes[i]), u(dst[i])
        for j in range(n):
            out[d + j] = src[s + j]
        s += n


@njit(cache=True, nogil=True)
def scatter_rows(src: Any, width: int, dst: Any, out: Any) -> None:
    """`src` holds records of `width` bytes end to end: copies record i to `out[dst[i]:]`."""
    u = np.uint64
    w = u(width)
    for i in range(dst.shape[0]):
        d, s = u(dst[i]), u(i) * w
        for j in range(w):
            out[d + j] = src[s + j]


def warm_up() -> None:
    """Load (or compile) the functions above, on tiny arguments of the types their callers
    pass (a frame batch's bytes read-only, as `np.frombuffer` makes them, the records that
    the scatters copy writable, as numpy computes them: another type, another
    compilation)."""
    buf = np.frombuffer(bytes(16), dtype=np.uint8)
    zero, one = np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64)
    split_datagrams(buf, zero, one, one, zero, zero.copy(), zero.copy())
    read_headers(buf, zero, one, zero.copy(), zero.copy(), zero.copy())
    two = np.zeros(2, dtype=np.int64)
    scatter_records(np.zeros(1, dtype=np.uint8), one, zero, np.zeros(1, dtype=np.uint8))
    scatter_rows(np.zeros(1, dtype=np.uint8), 1, zero, np.zeros(1, dtype=np.uint8))
    write_records(
        buf,
        zero,
        zero,
        zero,
        zero,
        zero,
        buf[:0].reshape(1, 0),
        np.zeros((1, 0), dtype=np.int64),
        zero[:0],
        buf,
        two,
        np.zeros((1, 3), dtype=np.int64),
        two,
        zero,
        zero,
        buf,
        two,
        np.zeros(1, dtype=np.uint8),
    )
