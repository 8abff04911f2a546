"""The autopilot: a cascade on the true state (position 50 Hz -> velocity -> attitude -> body rate
250 Hz -> allocator -> 12 ESC speed commands), flight modes, failsafes and missions.

The cascade, the allocator and the motor monitor are one compiled model (`sitl.autopilot.kernel`)
with a typed interface over its state (`Cascade`, `Allocator`, `Truth`, `MotorMonitor`). It is
stepped by `sitl.vehicle.facade.Vehicle` on the physics clock and knows nothing of sockets. See
docs/autopilot.md for the loops, the gains and their sources.
"""

from sitl.autopilot.allocator import Allocator
from sitl.autopilot.control import Cascade
from sitl.autopilot.motors import MotorMonitor
from sitl.autopilot.truth import Truth

__all__ = ["Allocator", "Cascade", "MotorMonitor", "Truth"]
