"""How records cross the log: typed inputs as JSON, states as protobuf, MAVLink as both.

Three codecs, each with its encoder and decoder side by side:

- `input_to_dict` / `input_from_dict`: any typed input (a frozen dataclass of `sitl.inputs`,
  `sitl.plant` or another `sitl` module, or None for "no pilot") to plain JSON data and back,
  exactly (floats keep every bit: JSON writes the shortest repr that reads back the same double;
  non-finite floats are written as the strings "inf", "-inf", "nan").
- `DataclassProto`: a protobuf message type built at run time from a dataclass's type hints
  (floats as double, ints as int64, enums by number or name, tuples as repeated fields, nested
  dataclasses as nested messages, `X | None` as proto2 presence), so a vehicle state record costs
  ~20 µs to encode instead of ~100 µs as JSON and takes ~20 % less space after compression
  (measured: see docs/logs.md). `decode_proto(schema_data, name, data)` reads any such record
  back from the schema stored in the log, as a dict.
- `MavlinkProto`: one protobuf type per MAVLink message (its fields with their wire types) inside
  a record with the raw frame, the direction and the peer.

Schemas are stored as a serialized `FileDescriptorSet` (MCAP schema encoding "protobuf"), which
is what Foxglove reads without configuration.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import math
import struct
import types
import typing
from functools import cache, lru_cache
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import Descriptor, FieldDescriptor, FileDescriptor

from .errors import SitlError

PACKAGE = "dodeca"


class LogFormatError(SitlError):
    """A record in a log cannot be read back (unknown type, malformed fields)."""


# --- typed inputs <-> JSON -------------------------------------------------------------------


def _enc(value: Any) -> Any:
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        return "nan" if value != value else ("inf" if value > 0 else "-inf")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return input_to_dict(value)
    if isinstance(value, (tuple, list)):
        return [_enc(v) for v in value]
    return float(value)  # numpy scalars


def input_to_dict(item: Any) -> dict[str, Any]:
    """A typed input (a dataclass instance, or None) as JSON-ready data:
    {"type": ..., "fields": ...}."""
    if item is None:
        return {"type": "None", "fields": {}}
    if not dataclasses.is_dataclass(item) or isinstance(item, type):
        raise LogFormatError(f"input {item!r}: expected a dataclass record or None")
    cls = type(item)
    return {
        "type": f"{cls.__module__}.{cls.__qualname__}",
        "fields": {f.name: _enc(getattr(item, f.name)) for f in dataclasses.fields(item)},
    }


@cache
def _resolve_type(qualified: str) -> type:
    module_name, _, name = qualified.rpartition(".")
    if not (
        module_name == "sitl"
        or module_name.startswith("sitl.")
        or module_name.startswith("mavlink_bridge")
    ):
        raise LogFormatError(f"input type {qualified!r}: expected a record of the sitl package")
    try:
        cls = getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError) as exc:
        raise LogFormatError(f"input type {qualified!r}: not found in this build ({exc})") from None
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise LogFormatError(f"input type {qualified!r}: not a dataclass record")
    return cls


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _dec(hint: Any, value: Any, where: str) -> Any:
    if value is None:
        return None
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        last: Exception | None = None
        for a in args:
            try:
                return _dec(a, value, where)
            except (LogFormatError, TypeError, ValueError, KeyError) as exc:
                last = exc
        raise LogFormatError(f"{where} = {value!r}: matches none of {hint} ({last})")
    if origin is tuple:
        targs = typing.get_args(hint)
        if not isinstance(value, list):
            raise LogFormatError(f"{where} = {value!r}: expected a list")
        if len(targs) == 2 and targs[1] is Ellipsis:
            return tuple(_dec(targs[0], v, where) for v in value)
        if len(targs) != len(value):
            raise LogFormatError(f"{where} = {value!r}: expected {len(targs)} items")
        return tuple(_dec(a, v, where) for a, v in zip(targs, value, strict=True))
    if isinstance(hint, type):
        if issubclass(hint, enum.Enum):
            try:
                return hint[value]
            except KeyError:
                raise LogFormatError(f"{where} = {value!r}: not a {hint.__name__}") from None
        if dataclasses.is_dataclass(hint):
            return input_from_dict(value)
        if hint is bool:
            if not isinstance(value, bool):
                raise LogFormatError(f"{where} = {value!r}: expected true or false")
            return value
        if hint is float:
            if isinstance(value, str) and value in ("inf", "-inf", "nan"):
                return float(value)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise LogFormatError(f"{where} = {value!r}: expected a number")
            return float(value)
        if hint is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise LogFormatError(f"{where} = {value!r}: expected an integer")
            return value
        if hint is str:
            if not isinstance(value, str):
                raise LogFormatError(f"{where} = {value!r}: expected a string")
            return value
    return value


def input_from_dict(data: Any) -> Any:
    """The typed input that `input_to_dict` wrote (None for {"type": "None"})."""
    if not isinstance(data, dict) or "type" not in data:
        raise LogFormatError(f"input record {data!r}: expected {{'type': ..., 'fields': ...}}")
    if data["type"] == "None":
        return None
    cls = _resolve_type(str(data["type"]))
    hints = _hints(cls)
    fields = data.get("fields", {})
    if not isinstance(fields, dict):
        raise LogFormatError(f"input record {data!r}: fields must be an object")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(fields) - names
    if unknown:
        raise LogFormatError(f"{data['type']}: unknown fields {sorted(unknown)}")
    kwargs = {k: _dec(hints[k], v, f"{data['type']}.{k}") for k, v in fields.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError, SitlError) as exc:
        raise LogFormatError(f"{data['type']}{kwargs!r}: {exc}") from None


# --- protobuf schemas -------------------------------------------------------------------------


def file_descriptor_set(descriptor: Descriptor) -> bytes:
    """The serialized FileDescriptorSet of a message type and everything it imports."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        fds.file.append(proto)

    add(descriptor.file)
    return fds.SerializeToString()


_T = FieldDescriptor
_SCALARS = {
    bool: _T.TYPE_BOOL,
    int: _T.TYPE_INT64,
    float: _T.TYPE_DOUBLE,
    str: _T.TYPE_STRING,
    bytes: _T.TYPE_BYTES,
}


def _strip_optional(hint: Any) -> Any:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0]
        return None
    return hint


@dataclasses.dataclass(frozen=True, slots=True)
class _Field:
    name: str
    kind: str  # "scalar", "float", "enum_int", "enum_name", "repeated", "message"
    number: int
    ftype: int  # FieldDescriptor.TYPE_*
    sub: Any = None  # _MessagePlan for "message"
    optional: bool = False  # `X | None` in the dataclass


@dataclasses.dataclass(frozen=True, slots=True)
class _MessagePlan:
    fields: tuple[_Field, ...]


def _plan(
    cls: type,
    msg: descriptor_pb2.DescriptorProto,
    fdp: descriptor_pb2.FileDescriptorProto,
    exclude: frozenset[str],
    done: dict[type, _MessagePlan],
) -> _MessagePlan:
    hints = _hints(cls)
    fields: list[_Field] = []
    number = 0
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        optional = _strip_optional(hints[f.name]) is not hints[f.name]
        hint = _strip_optional(hints[f.name])
        if hint is None:
            continue
        number += 1
        label = _T.LABEL_OPTIONAL
        kind = "scalar"
        sub = None
        type_name = ""
        origin = typing.get_origin(hint)
        if origin is tuple:
            args = [a for a in typing.get_args(hint) if a is not Ellipsis]
            elem = args[0] if args and all(a is args[0] for a in args) else None
            if elem not in (float, int, bool):
                continue  # tuples of records (mission items) are in the inputs channel, not here
            ftype = _SCALARS[elem]
            label = _T.LABEL_REPEATED
            kind = "repeated"
        elif isinstance(hint, type) and issubclass(hint, enum.IntEnum):
            ftype, kind = _T.TYPE_SFIXED32, "enum_int"  # fixed width: see _fast_encoder
        elif isinstance(hint, type) and issubclass(hint, enum.Enum):
            ftype, kind = _T.TYPE_STRING, "enum_name"
        elif isinstance(hint, type) and dataclasses.is_dataclass(hint):
            ftype, kind = _T.TYPE_MESSAGE, "message"
            type_name = f".{PACKAGE}.{hint.__name__}"
            if hint not in done:
                nested = fdp.message_type.add(name=hint.__name__)
                done[hint] = _plan(hint, nested, fdp, frozenset(), done)
            sub = done[hint]
        elif hint in _SCALARS:
            ftype = _T.TYPE_SFIXED64 if hint is int else _SCALARS[hint]
            kind = "float" if hint is float else "scalar"
        else:
            continue
        fp = msg.field.add(name=f.name, number=number, type=ftype, label=label)
        if label == _T.LABEL_REPEATED:
            fp.options.packed = True
        if type_name:
            fp.type_name = type_name
        fields.append(_Field(f.name, kind, number, ftype, sub, optional))
    return _MessagePlan(tuple(fields))


def _values(plan: _MessagePlan, obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in plan.fields:
        v = getattr(obj, f.name)
        if v is None:
            continue
        if f.kind == "float":
            out[f.name] = float(v)
        elif f.kind == "repeated":
            out[f.name] = v
        elif f.kind == "enum_int":
            out[f.name] = int(v)
        elif f.kind == "enum_name":
            out[f.name] = v.name
        elif f.kind == "message":
            out[f.name] = _values(f.sub, v)
        else:
            out[f.name] = v
    return out


def _varint_slow(n: int) -> bytes:
    if n < 0:
        n += 1 << 64
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


_SMALL_VARINTS = tuple(_varint_slow(n) for n in range(4096))


def _varint(n: int) -> bytes:
    """A protobuf varint (negative numbers as 64-bit two's complement): a lookup below 4096."""
    return _SMALL_VARINTS[n] if 0 <= n < 4096 else _varint_slow(n)


def _key(number: int, wire: int) -> bytes:
    return _varint(number << 3 | wire)


@lru_cache(maxsize=64)
def _doubles(n: int) -> Any:
    return struct.Struct(f"<{n}d").pack


def _fast_encoder(plan: _MessagePlan, sample: Any) -> Any:
    """A generated encoder for one record type: runs of fixed-width fields (floats, required
    tuples of floats of the lengths in `sample`, bools, ints as sfixed64, IntEnums as sfixed32)
    packed by one `struct.pack` with the field keys packed in as bytes; optional tuples, strings,
    int tuples and nested records appended one by one (`sample` None: every tuple is appended
    with its own length). ~5 us for a vehicle state instead of ~30 us through the protobuf
    runtime, and the same bytes (a test checks). It returns None for an instance whose tuple
    lengths differ from `sample`'s (the runtime encodes that one)."""
    ns: dict[str, Any] = {"_varint": _varint, "_doubles": _doubles}
    lines = ["def encode(o):", "    parts = []"]
    fmt: list[str] = []
    run_args: list[str] = []
    checks: list[str] = []
    n_run = 0

    def close_run() -> None:
        nonlocal n_run, fmt, run_args, checks
        if not fmt:
            return
        ns[f"P{n_run}"] = struct.Struct("<" + "".join(fmt)).pack
        if checks:
            lines.append(f"    if {' or '.join(checks)}:")
            lines.append("        return None")
        lines.append(f"    parts.append(P{n_run}({', '.join(run_args)}))")
        n_run += 1
        fmt, run_args, checks = [], [], []

    for i, f in enumerate(plan.fields):
        attr = f"o.{f.name}"
        fixed: tuple[bytes, str] | None = None
        if not f.optional:
            if f.kind == "float":
                fixed = (_key(f.number, 1), "d")
            elif f.kind == "scalar" and f.ftype == _T.TYPE_SFIXED64:
                fixed = (_key(f.number, 1), "q")
            elif f.kind == "scalar" and f.ftype == _T.TYPE_BOOL:
                fixed = (_key(f.number, 0), "?")
            elif f.kind == "enum_int":
                fixed = (_key(f.number, 5), "i")
            elif (
                f.kind == "repeated"
                and f.ftype == _T.TYPE_DOUBLE
                and sample is not None
                and len(getattr(sample, f.name)) > 0
            ):
                n = len(getattr(sample, f.name))
                fixed = (_key(f.number, 2) + _varint(8 * n), f"{n}d")
                checks.append(f"len({attr}) != {n}")
        if fixed is not None:
            ns[f"K{i}"] = fixed[0]
            fmt.append(f"{len(fixed[0])}s{fixed[1]}")
            run_args += [
                f"K{i}",
                f"*{attr}" if fixed[1].endswith("d") and len(fixed[1]) > 1 else attr,
            ]
            continue
        close_run()
        lines.append(f"    v = {attr}")
        lines.append("    if v is not None:")
        if f.kind == "repeated" and f.ftype == _T.TYPE_DOUBLE:
            ns[f"K{i}"] = _key(f.number, 2)
            lines.append(
                f"        if v: parts.append(K{i} + _varint(8 * len(v)) + _doubles(len(v))(*v))"
            )
        elif f.kind == "repeated":
            ns[f"K{i}"] = _key(f.number, 2)
            lines.append("        if v:")
            lines.append("            b = b''.join([_varint(int(x)) for x in v])")
            lines.append(f"            parts.append(K{i} + _varint(len(b)) + b)")
        elif f.kind in ("scalar", "enum_name") and f.ftype in (_T.TYPE_STRING, _T.TYPE_BYTES):
            ns[f"K{i}"] = _key(f.number, 2)
            conv = (
                "v.name.encode()"
                if f.kind == "enum_name"
                else ("v.encode('utf-8')" if f.ftype == _T.TYPE_STRING else "bytes(v)")
            )
            lines.append(f"        b = {conv}")
            lines.append(f"        parts.append(K{i} + _varint(len(b)) + b)")
        elif f.kind == "message":
            sub = _fast_encoder(f.sub, None if sample is None else getattr(sample, f.name))
            if sub is None:
                return None
            ns[f"K{i}"], ns[f"S{i}"] = _key(f.number, 2), sub
            lines.append(f"        b = S{i}(v)")
            lines.append("        if b is None: return None")
            lines.append(f"        parts.append(K{i} + _varint(len(b)) + b)")
        elif f.kind == "float":
            ns[f"K{i}"], ns["_d"] = _key(f.number, 1), struct.Struct("<d").pack
            lines.append(f"        parts.append(K{i} + _d(v))")
        elif f.kind == "scalar" and f.ftype == _T.TYPE_SFIXED64:
            ns[f"K{i}"], ns["_q"] = _key(f.number, 1), struct.Struct("<q").pack
            lines.append(f"        parts.append(K{i} + _q(v))")
        elif f.kind == "scalar" and f.ftype == _T.TYPE_BOOL:
            ns[f"K{i}"] = _key(f.number, 0)
            lines.append(f"        parts.append(K{i} + (b'\\x01' if v else b'\\x00'))")
        elif f.kind == "enum_int":
            ns[f"K{i}"], ns["_i"] = _key(f.number, 5), struct.Struct("<i").pack
            lines.append(f"        parts.append(K{i} + _i(v))")
        else:
            return None
    close_run()
    lines.append("    return b''.join(parts)")
    exec(compile("\n".join(lines) + "\n", "<logcodec fast encoder>", "exec"), ns)  # noqa: S102 - code made here
    return ns["encode"]


class DataclassProto:
    """A protobuf message type made from a dataclass's fields (`exclude`: fields left out).

    `encode(obj)` serializes one instance; `schema_name` and `schema_data` go into the MCAP
    schema record.
    """

    def __init__(
        self, cls: type, name: str | None = None, exclude: frozenset[str] = frozenset()
    ) -> None:
        name = name or cls.__name__
        fdp = descriptor_pb2.FileDescriptorProto(
            name=f"{PACKAGE}/{name}.proto", package=PACKAGE, syntax="proto2"
        )
        top = fdp.message_type.add(name=name)
        self._plan = _plan(cls, top, fdp, exclude, {})
        pool = descriptor_pool.DescriptorPool()
        pool.Add(fdp)
        self.schema_name = f"{PACKAGE}.{name}"
        descriptor = pool.FindMessageTypeByName(self.schema_name)
        self._cls = message_factory.GetMessageClass(descriptor)
        self.schema_data = file_descriptor_set(descriptor)
        self.field_names = tuple(f.name for f in self._plan.fields)
        self._fast: Any = None
        self._fast_tried = False

    def encode(self, obj: Any) -> bytes:
        fast = self._fast
        if fast is not None:
            data = fast(obj)
            if data is not None:
                return data  # type: ignore[no-any-return]
        elif not self._fast_tried:
            self._fast_tried = True
            self._fast = _fast_encoder(self._plan, obj)
            if self._fast is not None:
                return self.encode(obj)
        return self.encode_reference(obj)

    def encode_reference(self, obj: Any) -> bytes:
        """Through the protobuf runtime: any record; the fast path's reference."""
        return self._cls(**_values(self._plan, obj)).SerializeToString()

    def packed_layout(self, obj: Any) -> tuple[bytes, dict[str, int]] | None:
        """Where each field's value sits in `obj`'s record when every field is fixed-width (a
        double, an int as sfixed64, a bool, an IntEnum, a non-empty tuple of doubles): (the
        record, {field: byte offset of its value}), the value's bytes being its little-endian
        encoding; None for a record with any other field."""
        offsets: dict[str, int] = {}
        at = 0
        for f in self._plan.fields:
            v = getattr(obj, f.name)
            if f.optional or v is None:
                return None
            if f.kind == "float" or (f.kind == "scalar" and f.ftype == _T.TYPE_SFIXED64):
                key, size = _key(f.number, 1), 8
            elif f.kind == "scalar" and f.ftype == _T.TYPE_BOOL:
                key, size = _key(f.number, 0), 1
            elif f.kind == "enum_int":
                key, size = _key(f.number, 5), 4
            elif f.kind == "repeated" and f.ftype == _T.TYPE_DOUBLE and len(v) > 0:
                key, size = _key(f.number, 2) + _varint(8 * len(v)), 8 * len(v)
            else:
                return None
            offsets[f.name] = at + len(key)
            at += len(key) + size
        data = self.encode(obj)
        return (data, offsets) if len(data) == at else None


# --- MAVLink records --------------------------------------------------------------------------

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

        from .logcodec_numba import FLAG, SIGN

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


# --- the records of many frames at once ------------------------------------------------------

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

        from .logcodec_numba import read_headers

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

    from .logcodec_numba import write_records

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


# --- reading protobuf records back ------------------------------------------------------------


@lru_cache(maxsize=256)
def _message_class(schema_data: bytes, name: str) -> Any:
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    try:
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    except KeyError:
        raise LogFormatError(f"schema {name!r}: not in its own descriptor set") from None


def _is_repeated(f: FieldDescriptor) -> bool:
    rep = getattr(f, "is_repeated", None)  # protobuf >= 5.28; `label` is gone in 7
    if rep is not None:
        return bool(rep)
    return bool(f.label == _T.LABEL_REPEATED)


def message_to_dict(msg: Any) -> dict[str, Any]:
    """Every field of a protobuf message as plain data (unset proto2 fields as None)."""
    out: dict[str, Any] = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        if _is_repeated(f):
            out[f.name] = [message_to_dict(x) for x in v] if f.type == _T.TYPE_MESSAGE else list(v)
        elif f.has_presence and not msg.HasField(f.name):
            out[f.name] = None
        elif f.type == _T.TYPE_MESSAGE:
            out[f.name] = message_to_dict(v)
        else:
            out[f.name] = v
    return out


def decode_proto(schema_data: bytes, name: str, data: bytes) -> dict[str, Any]:
    """A protobuf record of the log as a dict, read with the schema stored next to it."""
    cls = _message_class(schema_data, name)
    try:
        return message_to_dict(cls.FromString(data))
    except Exception as exc:  # the protobuf runtime raises its own DecodeError
        raise LogFormatError(f"{name} record of {len(data)} bytes: {exc}") from None
