"""sitl/physics/sensors: the sensor models (IMU, GNSS, barometer, magnetometer, downward
rangefinder), each at its own rate on the physics clock and on its own random stream.

`sitl.physics.sensors.tick.sensors_tick` is the compiled per-physics-tick function; `SensorBank`
(`sitl.physics.sensors.bank`) owns its arrays and random blocks and gives typed samples.
docs/sensors.md describes the models, their parameters and the faults.

The names below are imported on first use, so that importing the package does not compile.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from sitl import jitcache

_HERE = Path(__file__).resolve().parent
# sensors_tick calls the functions of every module here and sitl/rotations.py's: one source stamp
# for all of them (numba alone keys a function's cache on its own file).
jitcache.share_source_stamp(
    sorted(_HERE.glob("*.py")),
    also=(_HERE.parent.parent / "rotations.py", _HERE.parent / "airframe.py"),
)

_HOMES = {
    "SensorBank": "sitl.physics.sensors.bank",
    "Sensor": "sitl.physics.sensors.layout",
    "FixType": "sitl.physics.sensors.layout",
    "MagFail": "sitl.physics.sensors.layout",
    "RangefinderStatus": "sitl.physics.sensors.layout",
    "Fault": "sitl.physics.sensors.bank",
}


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'sitl.physics.sensors' has no attribute {name!r}")


__all__ = ["Fault", "FixType", "MagFail", "RangefinderStatus", "Sensor", "SensorBank"]
