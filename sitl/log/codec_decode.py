"""Reading protobuf records of a log back: `decode_proto`, `message_to_dict`.

A record is read with the schema stored next to it in the log (a serialized FileDescriptorSet),
as plain data. Part of `sitl.log.codec`, which re-exports it.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor

from sitl.log.codec_inputs import LogFormatError

_T = FieldDescriptor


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
