"""The MAVLink record codec: `MavlinkProto`, `mavlink_codec`, `peer_fields`.

One protobuf type per MAVLink message (its fields with their wire types) inside a record with
the raw frame, the direction and the peer, encoded by generated code (from the frame's payload
where it can be). Whole batches of frames go through `sitl.log.codec_blocks`. Part of
`sitl.log.codec`, which re-exports it.
"""

from __future__ import annotations

import struct
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from sitl.log.codec_blocks import (
    _HEADER_KEYS,
    _PAY,
    _SIGN,
    BlockProgram,
    FrameBatch,
    _tail_program,
    write_blocks,
)
from sitl.log.codec_proto import _SMALL_VARINTS, _T, PACKAGE, _key, _varint

# Fixed-width protobuf types, so that a message's numeric fields pack in one struct.pack:
# MAVLink type -> (protobuf type, wire type, struct code, bytes).
_MAV_TYPES = {
    "int8_t": (_T.TYPE_SFIXED32, 5, "i", 4),
    "int16_t": (_T.TYPE_SFIXED32, 5, "i", 4),
    "int32_t": (_T.TYPE_SFIXED32, 5, "i", 4),
    "int64_t": (_T.TYPE_SFIXED64, 1, "q", 8),
    "uint8_t": (_T.TYPE_FIXED32, 5, "I", 4),
    "uint16_t": (_T.TYPE_FIXED32, 5, "I", 4),
    "uint32_t": (_T.TYPE_FIXED32, 5, "I", 4),
    "uint64_t": (_T.TYPE_FIXED64, 1, "Q", 8),
    "float": (_T.TYPE_FLOAT, 5, "f", 4),
    "double": (_T.TYPE_DOUBLE, 1, "d", 8),
    "char": (_T.TYPE_STRING, 2, "", 0),
}
# keys and values of msgid, sysid, compid, seq (fixed32), signed
_HEADER = struct.Struct("<BIBIBIBIB?")
# a MAVLink 2 frame's header: magic, length, incompat and compat flags, seq, sysid, compid, msgid
_MAV2_HEAD = struct.Struct("<BBBBBBBHB")


class MavlinkProto:
    """The record of one MAVLink message type: raw frame, direction, peer, header, decoded fields.

    Built from the pymavlink message's own field list (`fieldnames`, `fieldtypes`,
    `ordered_fieldnames`, `array_lengths`), duck-typed so that `sitl` does not import pymavlink.
    """

    def __init__(self, msg: Any) -> None:
        self.msg_name = str(msg.get_type())
        name = "".join(p.capitalize() for p in self.msg_name.split("_")) or "Unknown"
        fdp = descriptor_pb2.FileDescriptorProto(
            name=f"{PACKAGE}/mavlink/{name}.proto", package=f"{PACKAGE}.mavlink", syntax="proto3"
        )
        rec = fdp.message_type.add(name=name)
        fields_msg = fdp.message_type.add(name=f"{name}Fields")
        for number, (fname, ftype) in enumerate(
            (
                ("raw", _T.TYPE_BYTES),
                ("direction", _T.TYPE_STRING),
                ("peer", _T.TYPE_STRING),
                ("msgid", _T.TYPE_FIXED32),
                ("sysid", _T.TYPE_FIXED32),
                ("compid", _T.TYPE_FIXED32),
                ("seq", _T.TYPE_FIXED32),
                ("signed", _T.TYPE_BOOL),
            ),
            start=1,
        ):
            rec.field.add(name=fname, number=number, type=ftype, label=_T.LABEL_OPTIONAL)
        rec.field.add(
            name="fields",
            number=20,
            type=_T.TYPE_MESSAGE,
            label=_T.LABEL_OPTIONAL,
            type_name=f".{PACKAGE}.mavlink.{name}Fields",
        )
        names = list(getattr(msg, "fieldnames", []) or [])
        ftypes = list(getattr(msg, "fieldtypes", []) or [])
        lengths = dict(
            zip(
                getattr(msg, "ordered_fieldnames", []) or [],
                getattr(msg, "array_lengths", []) or [],
                strict=False,
            )
        )
        self._plan: list[tuple[str, str]] = []  # (name, "string" | "array" | "scalar")
        src = ["def fields(m):", "    parts = []"]
        ns: dict[str, Any] = {"_varint": _varint, "struct": struct}
        fixed_fmt, fixed_args = ["<"], []
        for number, fname, ftype, (ptype, wire, code, size) in _record_fields(names, ftypes):
            is_array = ftype != "char" and lengths.get(fname, 0) > 0
            label = _T.LABEL_REPEATED if is_array else _T.LABEL_OPTIONAL
            fields_msg.field.add(name=fname, number=number, type=ptype, label=label)
            self._plan.append(
                (fname, "string" if ftype == "char" else ("array" if is_array else "scalar"))
            )
            if ftype == "char":
                ns[f"K{number}"] = _key(number, 2)
                src += [
                    f"    v = m.{fname}",
                    "    b = v.encode('utf-8') if isinstance(v, str) else bytes(v)",
                    f"    parts.append(K{number} + _varint(len(b)) + b)",
                ]
            elif is_array:
                ns[f"K{number}"] = _key(number, 2)
                src += [
                    f"    v = m.{fname}",
                    f"    parts.append(K{number} + _varint({size} * len(v))"
                    f" + struct.pack('<%d{code}' % len(v), *v))",
                ]
            else:
                k = _key(number, wire)
                ns[f"K{number}"] = k
                fixed_fmt.append(f"{len(k)}s{code}")
                fixed_args += [f"K{number}", f"m.{fname}"]
        if fixed_args:
            ns["FIXED"] = struct.Struct("".join(fixed_fmt)).pack
            src.insert(2, f"    parts.append(FIXED({', '.join(fixed_args)}))")
        src.append("    return b''.join(parts)")
        exec(compile("\n".join(src) + "\n", "<logcodec mavlink encoder>", "exec"), ns)  # noqa: S102
        self._fast_fields = ns["fields"]
        self._payload_fields = _payload_fields(msg, names, ftypes, lengths, ns)
        plan = None
        if self._payload_fields is not None:
            plan = _fields_plan(msg, names, ftypes, lengths)
        # `encode`'s decoded fields as a program over the payload; the block plans made from it
        self._tail = _tail_program(plan) if self._plan else None
        self.blockable = self._tail is not None  # `block_program` can make this type's records
        self._blocks: dict[tuple[int, ...], BlockProgram] = {}
        self._peers: dict[tuple[str, tuple[str, int]], bytes] = {}
        self.schema_name = f"{PACKAGE}.mavlink.{name}"
        # The schema as stored in the log: this one file (it imports nothing). The protobuf
        # classes are made only if a message needs the runtime path (`encode_reference`).
        self._fdp = fdp
        self.schema_data = descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()
        self._classes: tuple[Any, Any] | None = None

    def _runtime_classes(self) -> tuple[Any, Any]:
        if self._classes is None:
            pool = descriptor_pool.DescriptorPool()
            pool.Add(self._fdp)
            self._classes = (
                message_factory.GetMessageClass(pool.FindMessageTypeByName(self.schema_name)),
                message_factory.GetMessageClass(
                    pool.FindMessageTypeByName(f"{self.schema_name}Fields")
                ),
            )
        return self._classes

    def encode(self, direction: str, peer: tuple[str, int], raw: bytes, msg: Any) -> bytes:
        """The record, through generated code (~2-3 us); the runtime path if a field won't pack.
        The decoded fields come from the frame's own payload where the message has no character
        fields (`msg`'s attributes are not read: it may decode lazily), else from `msg`."""
        try:
            fields: Any = b""
            if self._plan:
                from_payload = self._payload_fields
                fields = from_payload(raw) if from_payload is not None else None
                if fields is None:
                    fields = self._fast_fields(msg) if msg is not None else b""
        except (struct.error, TypeError, ValueError, AttributeError, OverflowError):
            return self.encode_reference(direction, peer, raw, msg)
        dp = self._peers.get((direction, peer))
        if dp is None:
            dp = peer_fields(direction, peer)
            if len(self._peers) < 256:  # bounded: a flood from many ports must not grow it
                self._peers[(direction, peer)] = dp
        n = len(raw)
        if n >= 10 and raw[0] == 0xFD:
            _, _, incompat, _, seq, sysid, compid, lo, hi = _MAV2_HEAD.unpack_from(raw)
            hdr = _HEADER.pack(
                0x25, lo | hi << 16, 0x2D, sysid, 0x35, compid, 0x3D, seq, 0x40, incompat & 1
            )
        elif n >= 6 and raw[0] == 0xFE:
            hdr = _HEADER.pack(0x25, raw[5], 0x2D, raw[3], 0x35, raw[4], 0x3D, raw[2], 0x40, False)
        else:
            hdr = b""
        nf = len(fields)
        small = _SMALL_VARINTS
        return b"".join(
            (
                b"\x0a",
                small[n] if n < 4096 else _varint(n),
                raw,
                dp,
                hdr,
                b"\xa2\x01",
                small[nf] if nf < 4096 else _varint(nf),
                fields,
            )
        )

    def encode_many(self, direction: str, peer: tuple[str, int], raws: list[bytes]) -> Any:
        """The records of several frames of this type that share their length, magic and payload
        length, as one (frames x record size) numpy uint8 array: row k is `encode` of
        `raws[k]`, byte for byte (a test checks), made by `block_program`'s program. None where
        it cannot be done so (character fields, no payload table, frames that are not whole
        MAVLink 1 or 2 frames, or that differ in shape)."""
        if not self.blockable or not raws:
            return None
        import numpy as np

        batch = FrameBatch.of(raws)
        n, n_raw = batch.n, len(raws[0])
        magic, plen = int(batch.magic[0]), int(batch.plen[0])
        if not (
            batch.ok.all()
            and (batch.lengths == n_raw).all()
            and (batch.magic == magic).all()
            and (batch.plen == plen).all()
        ):
            return None
        fields = peer_fields(direction, peer)
        prog = self.block_program(n_raw, magic, plen, len(fields))
        out = write_blocks(batch, np.arange(n), [(prog, n, 0, b"")], [fields])
        size = len(prog.template)
        return out.reshape(n, size)

    def block_program(self, n_raw: int, magic: int, plen: int, peer_len: int) -> BlockProgram:
        """How `encode` writes the record of a whole frame of this (`blockable`) type of
        `n_raw` bytes, magic and payload length `plen`, whose direction and peer fields are
        `peer_len` long (see `BlockProgram`). Made once a shape (cached)."""
        key = (n_raw, magic, plen, peer_len)
        made = self._blocks.get(key)
        if made is None:
            if len(self._blocks) >= 64:  # bounded: shapes are few (lengths, peers' lengths)
                self._blocks.clear()
            made = self._blocks[key] = self._block_program(*key)
        return made

    def _block_program(self, n_raw: int, magic: int, plen: int, peer_len: int) -> BlockProgram:
        import numpy as np

        from sitl.log.codec_numba import FLAG, SIGN

        template = bytearray()
        var_pos: list[int] = []
        var_src: list[int] = []

        def var(src: int) -> None:
            var_pos.append(len(template))
            var_src.append(src)
            template.append(0)

        v2 = magic == 0xFD
        start = 10 if v2 else 6  # the payload's first byte in the frame
        template += b"\x0a" + _varint(n_raw)
        raw_at = len(template)
        template += bytes(n_raw)
        peer_at = len(template)
        template += bytes(peer_len)
        # msgid (3 bytes of MAVLink 2's header), sysid, compid, seq, each widened to fixed32
        ids = ([7, 8, 9], [5], [6], [4]) if v2 else ([5], [3], [4], [2])
        for id_key, src in zip(_HEADER_KEYS, ids, strict=True):
            template.append(id_key)
            for at in src:
                var(at)
            template += bytes(4 - len(src))
        template.append(0x40)
        if v2:
            var(FLAG)
        else:
            template.append(0)
        for code in self._tail or ():
            at = code & 0xFFFF
            if code & (_PAY | _SIGN) and at < plen:
                var(start + at if code & _PAY else SIGN - (start + at))
            else:
                template.append(0 if code & (_PAY | _SIGN) else code)
        return BlockProgram(
            bytes(template),
            raw_at,
            n_raw,
            peer_at,
            np.array(var_pos, dtype=np.int64),
            np.array(var_src, dtype=np.int64),
        )

    def encode_reference(
        self, direction: str, peer: tuple[str, int], raw: bytes, msg: Any
    ) -> bytes:
        """Through the protobuf runtime (slower; what a field that will not pack goes through)."""
        rec_cls, fields_cls = self._runtime_classes()
        fields = fields_cls()
        for fname, kind in self._plan:
            v = getattr(msg, fname, None)
            if v is None:
                continue
            try:
                if kind == "string":
                    setattr(
                        fields,
                        fname,
                        v if isinstance(v, str) else bytes(v).decode("utf-8", "replace"),
                    )
                elif kind == "array":
                    getattr(fields, fname).extend(list(v))
                else:
                    setattr(fields, fname, v)
            except (TypeError, ValueError):
                pass  # a field pymavlink decoded oddly stays in the raw bytes
        header = _header(raw)
        rec = rec_cls(
            raw=raw, direction=direction, peer=f"{peer[0]}:{peer[1]}", fields=fields, **header
        )
        return rec.SerializeToString()


# MAVLink type -> (bytes in the payload, signed)
_MAV_SIZES = {
    "int8_t": (1, True),
    "uint8_t": (1, False),
    "int16_t": (2, True),
    "uint16_t": (2, False),
    "int32_t": (4, True),
    "uint32_t": (4, False),
    "int64_t": (8, True),
    "uint64_t": (8, False),
    "float": (4, False),
    "double": (8, False),
}


def _fields_plan(
    msg: Any, names: list[str], ftypes: list[str], lengths: dict[str, int]
) -> list[tuple[bytes, str, list[tuple[int, int, int, bool]]]] | None:
    """`MavlinkProto`'s decoded fields as the generated encoder writes them (the scalars first,
    then the arrays, each in field order): (key bytes with the length of an array, name,
    [(payload offset, size, width in the record, signed)] per element); None if unknown."""
    ordered = list(getattr(msg, "ordered_fieldnames", []) or [])
    types_of = dict(zip(names, ftypes, strict=False))
    at_of: dict[str, int] = {}
    at = 0
    for fname in ordered:
        sized = _MAV_SIZES.get(types_of.get(fname, ""))
        if sized is None:
            return None
        at_of[fname] = at
        at += sized[0] * max(lengths.get(fname, 0), 1)
    scalars, arrays = [], []
    for number, fname, ftype, (_, wire, _, width) in _record_fields(names, ftypes):
        size, signed = _MAV_SIZES[ftype]
        n = lengths.get(fname, 0)
        if n > 0:
            elems = [(at_of[fname] + size * i, size, width, signed) for i in range(n)]
            arrays.append((_key(number, 2) + _varint(width * n), fname, elems))
        else:
            scalars.append((_key(number, wire), fname, [(at_of[fname], size, width, signed)]))
    return scalars + arrays


def _record_fields(names: list[str], ftypes: list[str]) -> Any:
    """(field number, name, type, _MAV_TYPES spec) of each field a MAVLink record keeps: the
    numbers every encoder of the record (message, payload, block program) must agree on."""
    for number, (fname, ftype) in enumerate(zip(names, ftypes, strict=False), start=1):
        spec = _MAV_TYPES.get(ftype)
        if spec is not None:
            yield number, fname, ftype, spec


def _payload_fields(
    msg: Any, names: list[str], ftypes: list[str], lengths: dict[str, int], ns: dict[str, Any]
) -> Any:
    """The decoded-fields encoder of `MavlinkProto` reading a frame's payload instead of a
    message object: the same bytes as its `fields(m)` (a test checks), or None where the
    message has character fields or no payload table. The function returns None for a frame it
    cannot read (too short, not MAVLink 1 or 2)."""
    unpacker = getattr(msg, "unpacker", None)
    ordered = list(getattr(msg, "ordered_fieldnames", []) or [])
    if unpacker is None or not ordered or "char" in ftypes:
        return None
    where: dict[str, tuple[int, int]] = {}  # field -> (index in the unpacked tuple, array length)
    i = 0
    for fname in ordered:
        n = lengths.get(fname, 0)
        where[fname] = (i, n)
        i += max(n, 1)
    if set(where) != set(names):
        return None
    size = unpacker.size
    fixed_fmt, fixed_args, tail = ["<"], [], []
    for number, fname, _, (_, wire, code, width) in _record_fields(names, ftypes):
        at, n = where[fname]
        if n > 0:
            tail.append(
                f"    parts.append(K{number} + _varint({width * n}) + "
                f"struct.pack('<{n}{code}', *o[{at}:{at + n}]))"
            )
        else:
            k = _key(number, wire)
            fixed_fmt.append(f"{len(k)}s{code}")
            fixed_args += [f"K{number}", f"o[{at}]"]
    src = [
        "def fields_p(raw):",
        "    if raw[:1] == b'\\xfd' and len(raw) >= 12:",
        "        body = raw[10 : 10 + raw[1]]",
        "    elif raw[:1] == b'\\xfe' and len(raw) >= 8:",
        "        body = raw[6 : 6 + raw[1]]",
        "    else:",
        "        return None",
        f"    if len(body) < {size}:",
        f"        body = body + bytes({size} - len(body))",
        f"    o = U(body[:{size}])",
        "    parts = []",
    ]
    if fixed_args:
        ns["FIXED_P"] = struct.Struct("".join(fixed_fmt)).pack
        src.append(f"    parts.append(FIXED_P({', '.join(fixed_args)}))")
    src += tail
    src.append("    return b''.join(parts)")
    ns["U"] = unpacker.unpack
    exec(compile("\n".join(src) + "\n", "<logcodec mavlink payload encoder>", "exec"), ns)  # noqa: S102
    return ns["fields_p"]


_CODECS: dict[tuple[type, str], MavlinkProto] = {}
_CODECS_BY_ID: dict[int, MavlinkProto] = {}


def mavlink_codec(msg: Any) -> MavlinkProto:
    """The `MavlinkProto` of a message's type, made once a process (pymavlink's field lists are
    attributes of the message class); then also `mavlink_codec_of_id` of its message id."""
    key = (type(msg), str(msg.get_type()))
    codec = _CODECS.get(key)
    if codec is None:
        codec = _CODECS[key] = MavlinkProto(msg)
        get_id = getattr(msg, "get_msgId", None)  # (not `msg.id`: a field of some types)
        msgid = get_id() if callable(get_id) else None
        if type(msgid) is int and msgid >= 0:
            _CODECS_BY_ID.setdefault(msgid, codec)
    return codec


def mavlink_codec_of_id(msgid: int) -> MavlinkProto | None:
    """The codec `mavlink_codec` made in this process for a message of id `msgid`, if any (a
    MAVLink message id names one type in every dialect)."""
    return _CODECS_BY_ID.get(msgid)


def peer_fields(direction: str, peer: tuple[str, int]) -> bytes:
    """A `MavlinkProto` record's direction and peer fields (protobuf fields 2 and 3)."""
    d, p = direction.encode(), f"{peer[0]}:{peer[1]}".encode()
    return b"\x12" + _varint(len(d)) + d + b"\x1a" + _varint(len(p)) + p


def _header(raw: bytes) -> dict[str, Any]:
    """msgid, sysid, compid, seq and signing of a MAVLink 1 or 2 frame (empty if too short)."""
    if len(raw) >= 10 and raw[0] == 0xFD:
        return {
            "seq": raw[4],
            "sysid": raw[5],
            "compid": raw[6],
            "msgid": raw[7] | raw[8] << 8 | raw[9] << 16,
            "signed": bool(raw[2] & 0x01),
        }
    if len(raw) >= 6 and raw[0] == 0xFE:
        return {"seq": raw[2], "sysid": raw[3], "compid": raw[4], "msgid": raw[5], "signed": False}
    return {}
