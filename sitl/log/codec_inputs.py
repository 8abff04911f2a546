"""Typed inputs as JSON data: `input_to_dict` / `input_from_dict` (and `LogFormatError`).

Any typed input (a frozen dataclass of `sitl.inputs`, `sitl.physics.plant` or another `sitl` module, or
None for "no pilot") to plain JSON data and back, exactly (floats keep every bit: JSON writes the
shortest repr that reads back the same double; non-finite floats are written as the strings
"inf", "-inf", "nan"). Part of `sitl.log.codec`, which re-exports it.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import math
import types
import typing
from functools import cache
from typing import Any

from sitl.errors import SitlError


class LogFormatError(SitlError):
    """A record in a log cannot be read back (unknown type, malformed fields)."""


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
