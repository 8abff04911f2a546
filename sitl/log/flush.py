"""The recorder's interruption handling (`_Interruption`, a base of `McapRecorder`): the
flush that writes out what every source holds up to the watermark in log-time order, the
sync that waits for the writer thread, the vehicle's events taken at a flush, and a write
failure that stops the recording and never the vehicle."""

from __future__ import annotations

import logging
import time
from typing import Any

from sitl.inputs import Severity
from sitl.log.recorder_base import _RecorderBase

log = logging.getLogger("sitl.log.recorder")  # the recorder's logger, as before the split

# Records held for the log-time merge beyond which on_tick flushes before flush_interval_s
# when no MAVLink frames wait (with them, the flush at _MAV_LATER_MAX frames comes first: ~40
# simulated s with one peer; a flush catches the frames up, and small MAVLink batches cost
# more), and beyond which a flush no longer waits for the digest in progress (a caller that
# never calls on_tick: 32 MB is about 8 simulated minutes).
_RELEASE_BYTES = 4 << 20
_MERGE_BUFFER_BYTES = 3 << 20  # made at start for the merge (more is made if needed)
_HOLD_MAX_BYTES = 32 << 20


class _Interruption(_RecorderBase):
    """McapRecorder's flushes, sync and write failures."""

    def _fail(self, exc: BaseException) -> None:
        if isinstance(exc, OSError) or (isinstance(exc, ValueError) and "closed file" in str(exc)):
            self._live = False
            if self.error is None:
                why = getattr(exc, "strerror", None) or exc
                self.error = f"log {self.path}: write failed ({why}); recording stopped"
                log.error("dodeca-sitl: %s", self.error)
                notify = getattr(self._vehicle, "notify", None)
                if notify is not None:  # an event: the bridge sends it as STATUSTEXT
                    notify("log_failed", "Log write failed: recording stopped", Severity.ERROR)
            self._stop_writer()
            self._order.discard()
            try:
                self._file.close()
            except OSError:
                pass
            self._closed = True
        else:
            self.dropped += 1
            if self.dropped == 1:
                log.warning("dodeca-sitl: log record dropped: %s: %s", type(exc).__name__, exc)

    def _flush(self) -> None:
        """Everything held up to the watermark to the writer in log-time order, the chunk to
        the writer thread."""
        self._take_events()
        self._mav_catch_up()
        self._emit_state()
        if self._crcs:  # the digest samples so far as a record: a kill loses no more of them
            self._write_digest()
        self._order.release(self._watermark_ns())
        self._writer.flush()
        self._last_flush = time.monotonic()

    def _watermark_ns(self) -> int:
        """The earliest log time (ns) of any record still to come: nothing that is added to
        the log after now is earlier (see `_flush`, which has just written out what every
        source holds).

        Sim time now bounds them all: inputs, MAVLink in and out, bad packets and events are
        stamped with the vehicle's time when they come (the events waiting in the vehicle were
        taken by `_take_events`), state samples are read up to now, a bad-packet count is
        logged at the end of its second. The exception is the next /digest record with the log
        tap: it is logged at its last sample's tick, and samples wait for the control digest
        of their tick (taken at on_tick, every `full_digest_ticks`), so the next sample's tick
        bounds it (a flush writes the samples taken so far as a record first)."""
        plant_tick = self._vehicle.plant.tick
        tick = plant_tick
        if self._tap is not None:
            tick = min(tick, self._digest_first + len(self._crcs) * self._digest_stride)
            if self._order.held_bytes > _HOLD_MAX_BYTES:  # on_tick never comes (a misuse)
                tick = plant_tick
        return tick * self._dt_us * 1000

    def _tee_events(self, vehicle: Any) -> None:
        """Record every event the runner drains from the vehicle, without taking them from it."""
        original = getattr(vehicle, "drain_events", None)
        if original is None:
            return

        def drain_events() -> list[Any]:
            events = original()
            for e in events:
                self.on_event(e)
            held = self._events_held
            if held:  # taken from the vehicle by a flush (recorded then): theirs, first
                self._events_held = []
                events = held + events
            return events

        try:
            vehicle.drain_events = drain_events
        except AttributeError:  # a slotted vehicle: events reach the log as STATUSTEXT only
            log.info("dodeca-sitl: vehicle events are not teed into the log")
            return
        self._take_vehicle_events = original

    def _take_events(self) -> None:
        """The vehicle's events not yet drained, recorded now (at their own times) and kept for
        its caller's next `drain_events` (see `_tee_events`)."""
        take = self._take_vehicle_events
        if take is not None and self._live:
            events = take()
            if events:
                self._events_held.extend(events)
                for e in events:
                    self.on_event(e)

    def _stop_writer(self) -> None:
        writer = getattr(self, "_writer", None)
        if writer is not None:
            writer.stop_thread()

    def flush(self) -> None:
        """Write out the batches held (state samples, MAVLink messages) and every record up to
        the watermark, in log-time order, to the writer thread, without waiting for it."""
        if not self._live:
            return
        try:
            self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def sync(self) -> None:
        """`flush`, then wait until the writer thread has handed everything to the operating
        system (what a SIGKILL after this would leave: every record up to the watermark, ~0.1 s
        of sim time behind the vehicle at most); a failed write stops the recording as in
        flight."""
        if not self._live:
            return
        try:
            self._flush()
            self._writer.sync()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
