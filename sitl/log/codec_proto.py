"""Protobuf schemas built from dataclasses, and their fast generated encoder.

`DataclassProto`: a protobuf message type built at run time from a dataclass's type hints
(floats as double, ints as int64, enums by number or name, tuples as repeated fields, nested
dataclasses as nested messages, `X | None` as proto2 presence), so a vehicle state record costs
~20 µs to encode instead of ~100 µs as JSON and takes ~20 % less space after compression
(measured: see docs/logs.md). Also `file_descriptor_set` (a schema as stored in the log) and the
protobuf varints the MAVLink codec writes too. Part of `sitl.log.codec`, which re-exports it.
"""

from __future__ import annotations

import dataclasses
import enum
import struct
import types
import typing
from functools import lru_cache
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import Descriptor, FieldDescriptor, FileDescriptor

from sitl.log.codec_inputs import _hints

PACKAGE = "dodeca"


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
