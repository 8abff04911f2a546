"""The autopilot: a cascade on the true state (position 50 Hz -> velocity -> attitude -> body rate
250 Hz -> allocator -> 12 ESC speed commands), flight modes, failsafes and missions.

It is stepped by `sitl.vehicle.facade.Vehicle` on the physics clock and knows nothing of sockets. See
docs/autopilot.md for the loops, the gains and their sources.
"""

from sitl.autopilot.allocator import Allocator
from sitl.autopilot.control import Cascade
from sitl.autopilot.truth import Truth, read_truth

__all__ = ["Allocator", "Cascade", "Truth", "read_truth"]
