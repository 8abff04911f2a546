"""The vehicle layer: the facade that steps physics and autopilot on one clock (`Vehicle`), its
typed inputs and events, the per-tick sample, and the scenario API."""

from sitl.vehicle.facade import Vehicle

__all__ = ["Vehicle"]
