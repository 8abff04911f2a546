"""The vehicle layer: the facade that steps physics and autopilot on one clock (`Vehicle`), its
typed inputs and events, the per-tick sample, and the scenario API.

`Vehicle` is imported on first use: importing the package (as `importlib.util.find_spec` does
to locate the fused loop's source for `sitl.jitcache.cache_is_cold`) must not compile the
kernels."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sitl.vehicle.facade import Vehicle


def __getattr__(name: str) -> Any:
    if name == "Vehicle":
        return importlib.import_module("sitl.vehicle.facade").Vehicle
    raise AttributeError(f"module 'sitl.vehicle' has no attribute {name!r}")


__all__ = ["Vehicle"]
