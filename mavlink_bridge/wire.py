"""The MAVLink wire: dialect, protocol version, encoders and parsers, and field guards.

The dialect is chosen here, in code, never through pymavlink's environment variables: MAVLink 2
with pymavlink's `all` dialect, which is ArduPilot's `ardupilotmega` dialect (it includes
`common`) plus the `development` messages that pymavlink 2.4.50 keeps out of `ardupilotmega`
(the standard modes protocol: AVAILABLE_MODES, CURRENT_MODE, AVAILABLE_MODES_MONITOR). Every
ardupilotmega message has the same id and CRC in both, so clients on either dialect understand us.

Guards: every float that becomes an integer field goes through `to_int` / `clamp_int`, because
`int(float("nan"))` raises and a struct overflow would stop the loop.
"""

from __future__ import annotations

import math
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
