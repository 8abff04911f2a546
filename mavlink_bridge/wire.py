"""The MAVLink wire: dialect, protocol version, encoders and parsers, and field guards.

The dialect is chosen here, in code, never through pymavlink's environment variables: MAVLink 2
with pymavlink's `all` dialect, which is ArduPilot's `ardupilotmega` dialect (it includes
`common`) plus the `development` messages that pymavlink 2.4.50 keeps out of `ardupilotmega`
(the standard modes protocol: AVAILABLE_MODES, CURRENT_MODE, AVAILABLE_MODES_MONITOR). Every
ardupilotmega message has the same id and CRC in both, so clients on either dialect understand us.

Guards: every float that becomes an integer field goes through `to_int` / `clamp_int`, because
`int(float("nan"))` raises and a struct overflow would stop the loop.

Framing: `frame_v2` builds a MAVLink 2 frame from a payload (trailing zeros cut, the encoder's
sequence number, its signature when the encoder signs), and `pack` frames a pymavlink message
through it: byte for byte what `msg.pack(encoder)` gives (a test compares them for every stream
and reply), in about a fifth of the time (pymavlink builds a header object, a bytearray and a
CRC object for each frame: ~8 us; this is ~1.5 us). Messages with character fields, and any
message not from the dialect, keep pymavlink's own `pack`.
"""

from __future__ import annotations

import binascii
import hashlib
import inspect
import math
import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import all as dialect  # explicit: never MAVLINK_DIALECT / MAVLINK20

mavlink = dialect

UINT16_MAX = 65535
INT16_MAX = 32767
INT32_MAX = 2**31 - 1


def make_encoder(sysid: int, compid: int) -> Any:
    """A MAVLink 2 encoder: `enc.<name>_encode(...)`; `msg.pack(enc)` gives the frame bytes."""
    enc = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid, use_native=False)
    enc.robust_parsing = True
    return enc


def make_parser() -> Any:
    """A parser for one peer's datagrams; bad frames come back as MAVLink_bad_data, never raise."""
    p = dialect.MAVLink(None, srcSystem=0, srcComponent=0, use_native=False)
    p.robust_parsing = True
    return p


def is_finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def to_int(value: float, lo: int, hi: int) -> int | None:
    """An integer parameter sent as a float: None unless finite, whole and within lo..hi."""
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    if value != math.floor(value) or not lo <= value <= hi:
        return None
    return int(value)


def clamp_int(value: float, lo: int, hi: int, bad: int) -> int:
    """A float for an integer field: rounded and clamped; `bad` when not finite."""
    if not math.isfinite(value):
        return bad
    v = round(value)
    return lo if v < lo else hi if v > hi else v


def fits_or(value: float, lo: int, hi: int, missing: int) -> int:
    """A float for an integer field that has a 'not sent' value: `missing` when it does not fit."""
    if not math.isfinite(value):
        return missing
    v = round(value)
    return v if lo <= v <= hi else missing


# --- frames -------------------------------------------------------------------------------

# CRC-16/MCRF4XX (MAVLink's X.25 CRC) is CRC-16/CCITT with reflected bits: binascii's C
# crc_hqx on bit-reversed bytes, its result bit-reversed (pymavlink's fastcrc when installed).
_REV = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def _crc_hqx_reflected(data: bytes, crc: int = 0xFFFF) -> int:
    r = binascii.crc_hqx(data.translate(_REV), _REV[crc & 0xFF] << 8 | _REV[crc >> 8])
    return _REV[r & 0xFF] << 8 | _REV[r >> 8]


x25crc: Callable[..., int] = _crc_hqx_reflected
try:
    from fastcrc.crc16 import mcrf4xx  # what pymavlink itself uses, when installed

    x25crc = mcrf4xx
except ImportError:  # pragma: no cover - depends on the installation
    pass
"""MAVLink's CRC-16/MCRF4XX: x25crc(data, crc=0xFFFF) -> int."""

_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
_SIGN_HEAD = struct.Struct("<BQ")  # link id, then the 48-bit timestamp (the first 7 bytes)
_BYTE = [bytes((i,)) for i in range(256)]
_CRC = struct.Struct("<H")


def frame_v2(enc: Any, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """A MAVLink 2 frame from `enc` (a `make_encoder` encoder): its system and component ids, its
    sequence number (then advanced, as pymavlink's `MAVLink.send` does) and its signature if it
    signs; the payload's trailing zeros cut (at least one byte stays), as the spec says."""
    body = payload.rstrip(b"\x00") or payload[:1]
    seq = enc.seq
    enc.seq = (seq + 1) & 0xFF
    signing = enc.signing
    signed = signing.sign_outgoing
    body = (
        _HEADER_V2.pack(
            0xFD,
            len(body),
            _SIGNED if signed else 0,
            0,
            seq,
            enc.srcSystem,
            enc.srcComponent,
            msg_id & 0xFFFF,
            msg_id >> 16,
        )
        + body
    )
    frame = body + _CRC.pack(x25crc(body[1:] + _BYTE[crc_extra]))
    if not signed:
        return frame
    stamp = signing.timestamp
    frame += _SIGN_HEAD.pack(signing.link_id, stamp)[:7]
    signing.timestamp = stamp + 1
    return frame + hashlib.sha256(signing.secret_key + frame).digest()[:6]


_PAYLOADS: dict[type, Callable[[Any], bytes] | None] = {}


def _payload_function(cls: type) -> Callable[[Any], bytes] | None:
    """The payload packer of a dialect message class, from its own field tables (None: use its pack)."""
    names = getattr(cls, "ordered_fieldnames", None)
    lengths = getattr(cls, "array_lengths", None)
    unpacker = getattr(cls, "unpacker", None)
    if names is None or lengths is None or unpacker is None or not hasattr(cls, "crc_extra"):
        return None
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))  # type: ignore[attr-defined]
    if "char" in types.values():
        return None  # pymavlink packs character fields from private attributes: keep its pack
    args = ", ".join(f"*m.{n}" if k else f"m.{n}" for n, k in zip(names, lengths, strict=True))
    ns: dict[str, Any] = {"P": unpacker.pack}
    exec(f"def payload(m):\n    return P({args})\n", ns)  # noqa: S102 - generated from the dialect
    fn: Callable[[Any], bytes] = ns["payload"]
    return fn


_ARG_PACKERS: dict[type, Callable[..., bytes] | None] = {}


def args_packer(cls: type) -> Callable[..., bytes] | None:
    """The payload packer of a dialect message class called with the message's fields as its
    `*_encode` method takes them (the dialect's order, arrays as sequences): the payload bytes
    pymavlink's `pack` would put in the frame, with no message object (None: use pymavlink's)."""
    if cls in _ARG_PACKERS:
        return _ARG_PACKERS[cls]
    fn: Callable[..., bytes] | None = None
    names = getattr(cls, "ordered_fieldnames", None)
    lengths = getattr(cls, "array_lengths", None)
    unpacker = getattr(cls, "unpacker", None)
    fieldnames = getattr(cls, "fieldnames", None)
    fieldtypes = getattr(cls, "fieldtypes", None)
    if (
        names is not None
        and lengths is not None
        and unpacker is not None
        and fieldnames is not None
        and fieldtypes is not None
        and hasattr(cls, "crc_extra")
        and "char" not in fieldtypes
    ):
        # as pymavlink's generated pack: array items by index, so a longer sequence is cut
        arg = {n: f"a{i}" for i, n in enumerate(fieldnames)}
        items = []
        for n, k in zip(names, lengths, strict=True):
            items += [f"{arg[n]}[{j}]" for j in range(k)] if k else [arg[n]]
        # the defaults of the encoder's method (extension fields, HEARTBEAT's mavlink_version)
        encode: Any = getattr(dialect.MAVLink, f"{cls.msgname.lower()}_encode", cls.__init__)  # type: ignore[attr-defined,misc]
        sig = inspect.signature(encode)
        ns: dict[str, Any] = {"P": unpacker.pack}
        params = []
        for n in fieldnames:
            default = sig.parameters[n].default
            if default is inspect.Parameter.empty:
                params.append(arg[n])
            else:
                ns[f"D{arg[n]}"] = default
                params.append(f"{arg[n]}=D{arg[n]}")
        params = ", ".join(params)  # type: ignore[assignment]
        src = f"def payload({params}):\n    return P({', '.join(items)})\n"
        exec(src, ns)  # noqa: S102 - generated from the dialect
        fn = ns["payload"]
    _ARG_PACKERS[cls] = fn
    return fn


_DECODER: Any = None  # one parser for every frame decoded after the fact (`_decoder`)


def _decoder() -> Any:
    global _DECODER
    if _DECODER is None:
        _DECODER = make_parser()
    return _DECODER


def decode_frame(raw: bytes) -> Any:
    """The pymavlink message of one whole frame, or None if it does not decode (the decoder a
    hook's `use_mavlink_decoder` gets: the recorder decodes the few frames it needs a message
    of, of a datagram it kept as bytes)."""
    try:
        msg = _decoder().decode(bytearray(raw))
    except Exception:  # noqa: BLE001 - pymavlink raises its own errors for a bad frame
        return None
    return None if msg is None or msg.get_type() == "BAD_DATA" else msg


class FrameMessage:
    """A message sent as a frame we packed ourselves (no pymavlink object was made): its name at
    once (`get_type()`), every other attribute (fields, `get_seq()`, ...) from the frame decoded
    by pymavlink on first use, so an observer that reads only the name and the bytes pays nothing."""

    __slots__ = ("_name", "_raw", "_msg")

    def __init__(self, name: str, raw: bytes) -> None:
        self._name = name
        self._raw = raw
        self._msg: Any = None

    def get_type(self) -> str:
        return self._name

    def get_msgbuf(self) -> bytes:
        return self._raw

    def decoded(self) -> Any:
        """The pymavlink message of the frame (decoded once)."""
        if self._msg is None:
            self._msg = _decoder().decode(bytearray(self._raw))
        return self._msg

    def __getattr__(self, name: str) -> Any:
        return getattr(self.decoded(), name)

    def __repr__(self) -> str:
        return f"FrameMessage({self._name}, {len(self._raw)} bytes)"


def payload(msg: Any) -> tuple[int, int, bytes] | None:
    """(message id, CRC extra, payload) for `frame_v2`, or None where pymavlink's own pack must
    frame the message; raises as `msg.pack` would on a field that does not fit."""
    cls = type(msg)
    if cls in _PAYLOADS:
        fn = _PAYLOADS[cls]
    else:
        fn = _PAYLOADS[cls] = _payload_function(cls)
    if fn is None:
        return None
    return cls.id, cls.crc_extra, fn(msg)  # type: ignore[attr-defined]


def pack(msg: Any, enc: Any) -> bytes:
    """`msg.pack(enc)`, byte for byte, through `frame_v2` when the message's class allows it;
    then the encoder's sequence number advances (pymavlink's `MAVLink.send` does that, not `pack`)."""
    p = payload(msg)
    if p is None:
        raw = bytes(msg.pack(enc))  # pymavlink's pack does not advance the sequence number
        enc.seq = (enc.seq + 1) & 0xFF
        return raw
    return frame_v2(enc, *p)
