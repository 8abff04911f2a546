"""The vehicle's events: what it tells the pilot and the log (arming, modes, failsafes, faults,
mission progress), queued as `sitl.inputs.VehicleEvent`s until the caller drains them.

Kinds are `EventKind`s (sitl.autopilot.events: a StrEnum, so the log and STATUSTEXT carry the same
text as before). Vehicle binds each function here as its method of the same name (with a leading
underscore where the method is private); their `self` is the Vehicle.
"""

from __future__ import annotations

from typing import Any

from sitl.autopilot.events import EventKind, Failsafe, LandItemPhase, RtlPhase
from sitl.inputs import Severity, VehicleEvent


def drain_events(self: Any) -> list[VehicleEvent]:
    """The events since the last call, oldest first (the queue is emptied)."""
    out: list[VehicleEvent]
    out, self._events = self._events, []
    return out


def notify(self: Any, kind: EventKind | str, text: str, severity: Severity = Severity.INFO) -> None:
    """Report something from outside the vehicle (the recorder's disk trouble, the bridge's link
    loss) as an event, which the bridge sends as STATUSTEXT and the log records. `kind`: an
    EventKind or its text (ValueError for an unknown one)."""
    self._event(EventKind(kind), text, severity)


def event(
    self: Any, kind: EventKind, text: str, severity: Severity = Severity.INFO, value: float = 0.0
) -> None:
    """Queue an event at the current time; `text` is cut to STATUSTEXT's 50 characters."""
    self._events.append(VehicleEvent(self.time_us, kind, text[:50], severity, float(value)))


def event_at(
    self: Any,
    time_us: int,
    kind: EventKind,
    text: str,
    severity: Severity = Severity.INFO,
    value: float = 0.0,
) -> None:
    """Queue an event stamped `time_us` (a plant event inside a batch of ticks)."""
    self._events.append(VehicleEvent(time_us, kind, text[:50], severity, float(value)))


__all__ = [
    "EventKind",
    "Failsafe",
    "LandItemPhase",
    "RtlPhase",
    "drain_events",
    "event",
    "event_at",
    "notify",
]
