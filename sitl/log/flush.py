"""The recorder's interruption handling: when a flush is due (`Interruption`), the watermark
up to which a flush writes out what every source holds in log-time order (`watermark_ns`), the
vehicle's events taken at a flush, and which failures are failed writes (`write_failure`:
they stop the recording and never the vehicle)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

log = logging.getLogger("sitl.log.recorder")  # the recorder's logger, as before the split

# Records held for the log-time merge beyond which on_tick flushes before flush_interval_s
# when no MAVLink frames wait (with them, the flush at _MAV_LATER_MAX frames comes first: ~40
# simulated s with one peer; a flush catches the frames up, and small MAVLink batches cost
# more), and beyond which a flush no longer waits for the digest in progress (a caller that
# never calls on_tick: 32 MB is about 8 simulated minutes).
_RELEASE_BYTES = 4 << 20
_MERGE_BUFFER_BYTES = 3 << 20  # made at start for the merge (more is made if needed)
_HOLD_MAX_BYTES = 32 << 20


def write_failure(exc: BaseException) -> bool:
    """Whether `exc` is a failed write (the file or disk: the recording stops) rather than a
    record that could not be encoded (dropped, the recording goes on)."""
    return isinstance(exc, OSError) or (isinstance(exc, ValueError) and "closed file" in str(exc))


class Interruption:
    """When a flush is due (every `interval_s` of wall time, or once _RELEASE_BYTES wait), and
    the vehicle's events taken at a flush (`tee`, `take`) so that each reaches the log at its
    own time, before the watermark passes it."""

    def __init__(self, interval_s: float, on_event: Callable[[Any], None]) -> None:
        self.interval_s = interval_s
        self.last_s = time.monotonic()  # wall time (monotonic s) of the last flush
        self._on_event = on_event
        self._take_vehicle_events: Any = None  # the vehicle's own drain_events, once teed
        self._held: list[Any] = []  # taken by a flush, for the vehicle's caller

    def due(self, mav_waiting: bool, held_bytes: int) -> bool:
        """Whether a flush is due now (MAVLink frames waiting: their batch comes at
        _MAV_LATER_MAX frames, so the bytes held do not call for one)."""
        return time.monotonic() - self.last_s >= self.interval_s or (
            not mav_waiting and held_bytes > _RELEASE_BYTES
        )

    def interval_over(self) -> bool:
        return time.monotonic() - self.last_s >= self.interval_s

    def flushed(self) -> None:
        self.last_s = time.monotonic()

    def tee(self, vehicle: Any) -> None:
        """Record every event the runner drains from the vehicle, without taking them from it."""
        original = getattr(vehicle, "drain_events", None)
        if original is None:
            return
        on_event = self._on_event

        def drain_events() -> list[Any]:
            events = original()
            for e in events:
                on_event(e)
            held = self._held
            if held:  # taken from the vehicle by a flush (recorded then): theirs, first
                self._held = []
                events = held + events
            return events

        try:
            vehicle.drain_events = drain_events
        except AttributeError:  # a slotted vehicle: events reach the log as STATUSTEXT only
            log.info("dodeca-sitl: vehicle events are not teed into the log")
            return
        self._take_vehicle_events = original

    def take(self) -> None:
        """The vehicle's events not yet drained, recorded now (at their own times) and kept for
        its caller's next `drain_events` (see `tee`)."""
        take = self._take_vehicle_events
        if take is not None:
            events = take()
            if events:
                self._held.extend(events)
                for e in events:
                    self._on_event(e)


def watermark_ns(plant_tick: int, dt_us: int, digest_next_tick: int | None, held_bytes: int) -> int:
    """The earliest log time (ns) of any record still to come: nothing that is added to the
    log after a flush is earlier (the flush has just written out what every source holds).

    Sim time now (`plant_tick`) bounds them all: inputs, MAVLink in and out, bad packets and
    events are stamped with the vehicle's time when they come (the events waiting in the
    vehicle were taken by `Interruption.take`), state samples are read up to now, a bad-packet
    count is logged at the end of its second. The exception is the next /digest record with the
    log tap (`digest_next_tick`, else None): it is logged at its last sample's tick, and samples
    wait for the control digest of their tick (taken at on_tick, every `full_digest_ticks`), so
    the next sample's tick bounds it (a flush writes the samples taken so far as a record
    first)."""
    tick = plant_tick
    if digest_next_tick is not None:
        tick = min(tick, digest_next_tick)
        if held_bytes > _HOLD_MAX_BYTES:  # on_tick never comes (a misuse)
            tick = plant_tick
    return tick * dt_us * 1000
