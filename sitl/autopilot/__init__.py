"""The autopilot: a cascade on the true state (position 50 Hz -> velocity -> attitude -> body rate
250 Hz -> allocator -> 12 ESC speed commands), flight modes, failsafes and missions.

The cascade, the allocator and the motor monitor are one compiled model (`sitl.autopilot.kernel`)
with a typed interface over its state (`Cascade`, `Allocator`, `Truth`, `MotorMonitor`). It is
stepped by `sitl.vehicle.facade.Vehicle` on the physics clock and knows nothing of sockets. See
docs/autopilot.md for the loops, the gains and their sources.

The names below are imported on first use: importing the package (as `importlib.util.find_spec`
does to locate the kernel's source for sitl.jitcache) must not compile the kernel.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from sitl import jitcache

_HERE = Path(__file__).resolve().parent
# The compiled kernel calls sitl/rotations.py's functions and bakes in sitl/physics/layout.py's
# plant-state indices: one source stamp for the three, so that an edit of either recompiles the
# kernel (numba alone keys its cache on kernel.py's source).
# It also runs the estimator's tick (navigation.py: the estimator's functions and the sensors'
# IMU read and output indices), so their sources are in its stamp too.
jitcache.share_source_stamp(
    [_HERE / "kernel.py", _HERE / "navigation.py"],
    also=(
        _HERE.parent / "rotations.py",
        _HERE.parent / "physics" / "layout.py",
        _HERE.parent / "physics" / "jit.py",
        _HERE / "estimator.py",
        _HERE / "estimator_fuse.py",
        _HERE / "estimator_layout.py",
        *sorted((_HERE.parent / "physics" / "sensors").glob("*.py")),
    ),
)

# The estimator's compiled modules call each other and rotations.py's functions and bake in
# estimator_layout.py's indices: one stamp for the group.
jitcache.share_source_stamp(
    [_HERE / "estimator.py", _HERE / "estimator_fuse.py"],
    also=(
        _HERE / "estimator_layout.py",
        _HERE.parent / "rotations.py",
        _HERE.parent / "physics" / "jit.py",
    ),
)

_HOMES = {
    "Allocator": "sitl.autopilot.allocator",
    "Cascade": "sitl.autopilot.control",
    "MotorMonitor": "sitl.autopilot.motors",
    "Truth": "sitl.autopilot.truth",
}


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'sitl.autopilot' has no attribute {name!r}")


__all__ = ["Allocator", "Cascade", "MotorMonitor", "Truth"]
