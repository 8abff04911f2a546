"""The autopilot's tunables as MAVLink parameters: `AutopilotParams` field `x` is parameter `X`.

Ranges come from the dataclass metadata (the same ones the TOML loader checks); the simulator's
own SIM_* parameters (failures, wind) are listed by the vehicle.
"""

from __future__ import annotations

import dataclasses
import math
import typing

from sitl.inputs import ParamInfo
from sitl.params import AutopilotParams

UNITS: dict[str, str] = {
    "atc_input_tc": "s",
    "angle_max": "deg",
    "pilot_y_rate": "deg/s",
    "atc_rate_rp_max": "deg/s",
    "atc_accel_r_max": "deg/s^2",
    "atc_accel_p_max": "deg/s^2",
    "atc_accel_y_max": "deg/s^2",
    "rc_override_time": "s",
    "fs_gcs_timeout": "s",
    "disarm_delay": "s",
    "disarm_idle": "s",
    "guid_timeout": "s",
    "mot_fail_time": "s",
    "batt_low_mah": "mAh",
    "batt_crt_mah": "mAh",
    "fence_alt_max": "m",
    "fence_radius": "m",
    "rtl_alt": "m",
    "land_alt_low": "m",
    "wpnav_radius": "m",
    "compass_ofs_x": "mGauss",
    "compass_ofs_y": "mGauss",
    "compass_ofs_z": "mGauss",
    "compass_mot_x": "mGauss/A",
    "compass_mot_y": "mGauss/A",
    "compass_mot_z": "mGauss/A",
    "ek3_drag_mcoef": "1/s",
}


def _unit(name: str) -> str:
    if name in UNITS:
        return UNITS[name]
    if "speed" in name:
        return "m/s"
    if "accel" in name or name.endswith("imax"):
        return "m/s^2" if name.startswith(("psc", "pilot", "wpnav")) else "rad/s^2"
    return ""


def numeric_fields(ap: AutopilotParams) -> list[tuple[str, bool, float, float]]:
    """(field name, is_int, min, max) of every numeric field."""
    hints = typing.get_type_hints(AutopilotParams)
    out = []
    for f in dataclasses.fields(ap):
        typ = hints[f.name]
        if typ not in (int, float):
            continue
        out.append(
            (f.name, typ is int, f.metadata.get("lo", -math.inf), f.metadata.get("hi", math.inf))
        )
    return out


def autopilot_param_infos(ap: AutopilotParams) -> list[ParamInfo]:
    infos = []
    for name, is_int, lo, hi in numeric_fields(ap):
        unit = _unit(name)
        infos.append(
            ParamInfo(
                name.upper(),
                float(getattr(ap, name)),
                is_int,
                float(lo),
                float(hi),
                f"{name.upper()} ({unit})" if unit else name.upper(),
            )
        )
    return infos
