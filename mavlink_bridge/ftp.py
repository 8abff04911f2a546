"""MAVLink FTP, answered just enough: no files, so clients fall back at once.

MAVProxy and QGroundControl first try to download `@PARAM/param.pck` over FTP. Every open,
read, list or write is answered with a NAK carrying FileNotFound (or UnknownCommand), session
resets and terminations with an ACK, so that they switch to PARAM_REQUEST_LIST immediately
instead of waiting seconds for time-outs. AUTOPILOT_VERSION does not claim the FTP capability.

Payload layout (MAVLink FTP spec): seq u16, session u8, opcode u8, size u8, req_opcode u8,
burst_complete u8, padding u8, offset u32, data[239].
"""

from __future__ import annotations

import struct
from typing import Any

from mavlink_bridge.handlers import Context, Peer, on_message

OP_TERMINATE_SESSION = 1
OP_RESET_SESSIONS = 2
OP_ACK = 128
OP_NAK = 129
ERR_FAIL = 1
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10
_FILE_OPS = {
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    10,
    11,
    12,
    13,
    14,
    15,
    16,
    17,
}  # list, open, read, create, ..., burst read
_HEADER = struct.Struct("<HBBBBBBI")


def reply(payload: bytes) -> bytes | None:
    """The 251-byte reply payload to one request payload (None: not a request)."""
    if len(payload) < _HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _pad, offset = _HEADER.unpack_from(payload)
    if opcode in (OP_ACK, OP_NAK):
        return None
    if opcode in (OP_TERMINATE_SESSION, OP_RESET_SESSIONS):
        op, data = OP_ACK, b""
    elif opcode in _FILE_OPS:
        op, data = OP_NAK, bytes([ERR_FILE_NOT_FOUND])
    else:
        op, data = OP_NAK, bytes([ERR_UNKNOWN_COMMAND])
    head = _HEADER.pack((seq + 1) & 0xFFFF, session, op, len(data), opcode, 0, 0, offset)
    return (head + data).ljust(251, b"\x00")


@on_message("FILE_TRANSFER_PROTOCOL")
def _ftp(ctx: Context, msg: Any, peer: Peer) -> None:
    if msg.target_component not in (0, ctx.compid):
        return
    out = reply(bytes(msg.payload))
    if out is None:
        ctx.refuse("FTP: malformed request", peer)
        return
    ctx.send(ctx.mav.file_transfer_protocol_encode(0, peer.sysid, peer.compid, list(out)), peer)
