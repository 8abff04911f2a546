"""What an MCAP log of the recorder is: its format and metadata names, the JSON schemas of
its JSON channels, the foxglove.Log levels of the severities, the log path, the build id and
the recorder's error (see `sitl.log.recorder`)."""

from __future__ import annotations

import datetime as _dt
import math
import os
from pathlib import Path
from typing import Any

from foxglove_schemas_protobuf.Log_pb2 import Log

from sitl.errors import SitlError
from sitl.machine import package_version

FORMAT = "dodeca-sitl-log/1"
METADATA_NAME = "dodeca-sitl"


class RecorderError(SitlError):
    """The log cannot be written (raised at start; failures in flight are reported instead)."""


def default_log_path(log_dir: str | os.PathLike[str], airframe_name: str) -> Path:
    """`<log_dir>/<UTC time>_<airframe>.mcap`, e.g. logs/20261213T145000.123Z_dodeca_pav.mcap."""
    now = _dt.datetime.now(_dt.UTC)
    stamp = now.strftime("%Y%m%dT%H%M%S") + f".{now.microsecond // 1000:03d}Z"
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in airframe_name) or "vehicle"
    return Path(log_dir) / f"{stamp}_{safe}.mcap"


_JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    "dodeca.Input": {
        "type": "object",
        "title": "dodeca.Input",
        "properties": {
            "seq": {"type": "integer"},
            "tick": {"type": "integer"},
            "time_us": {"type": "integer"},
            "input": {"type": "object"},
            "result": {"type": ["object", "null"]},
            "before_start": {"type": "boolean"},
        },
    },
    "dodeca.Pilot": {
        "type": "object",
        "title": "dodeca.Pilot",
        "properties": {
            "seq": {"type": "integer"},
            "tick": {"type": "integer"},
            "present": {"type": "boolean"},
            "roll": {"type": "number"},
            "pitch": {"type": "number"},
            "yaw": {"type": "number"},
            "throttle": {"type": "number"},
            "source": {"type": "string"},
            "before_start": {"type": "boolean"},
        },
    },
    "dodeca.Mode": {
        "type": "object",
        "title": "dodeca.Mode",
        "properties": {
            "tick": {"type": "integer"},
            "mode": {"type": "integer"},
            "name": {"type": "string"},
        },
    },
    "dodeca.Event": {
        "type": "object",
        "title": "dodeca.Event",
        "properties": {
            "time_us": {"type": "integer"},
            "kind": {"type": "string"},
            "text": {"type": "string"},
            "severity": {"type": "integer"},
            "value": {"type": "number"},
        },
    },
    "dodeca.BadPacket": {
        "type": "object",
        "title": "dodeca.BadPacket",
        "properties": {
            "time_us": {"type": "integer"},
            "peer": {"type": "string"},
            "reason": {"type": "string"},
            "length": {"type": "integer"},
            "raw_hex": {"type": "string"},
            "truncated": {"type": "boolean"},
        },
    },
    "dodeca.BadPacketCount": {
        "type": "object",
        "title": "dodeca.BadPacketCount",
        "properties": {
            "time_us": {"type": "integer"},
            "second": {"type": "integer"},
            "count": {"type": "integer"},
            "total": {"type": "integer"},
            "raw_recorded": {"type": "integer"},
            "raw_dropped": {"type": "integer"},
            "reasons": {"type": "object", "additionalProperties": {"type": "integer"}},
        },
    },
    "dodeca.Parameters": {
        "type": "object",
        "title": "dodeca.Parameters",
        "properties": {
            "kind": {"type": "string", "enum": ["all", "change"]},
            "tick": {"type": "integer"},
            "params": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "name": {"type": "string"},
                        "value": {"type": "number"},
                        "is_int": {"type": "boolean"},
                    },
                },
            },
        },
    },
}
_LOG_LEVEL = {
    0: Log.FATAL,
    1: Log.FATAL,
    2: Log.FATAL,
    3: Log.ERROR,
    4: Log.WARNING,
    5: Log.INFO,
    6: Log.INFO,
    7: Log.DEBUG,
}


def _num(v: float) -> float | str:
    return v if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))


def build_id() -> str:
    """SHA-256 (16 hex digits) of the simulator's source files (sitl/ and mavlink_bridge/).

    `rerun` compares it with its own: identical re-simulation is promised on the same build only.
    """
    import hashlib

    root = Path(__file__).resolve().parents[2]  # the tree holding sitl/ and mavlink_bridge/
    h = hashlib.sha256()
    for pkg in ("sitl", "mavlink_bridge"):
        for f in sorted((root / pkg).rglob("*.py")):
            try:
                data = f.read_bytes()
            except OSError:
                continue
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + data + b"\0")
    return h.hexdigest()[:16]


def _version() -> str:
    return package_version()
