"""The recorder's log tap (`LogTap`): the state rows the compiled plant writes in its tick
loop (`Plant.attach_tap`), read out as records, their mode changes as /mode records and their
running digests as /digest samples, with the vehicle's control digest folded in."""

from __future__ import annotations

from typing import Any

from sitl.log.digest import DigestRecords
from sitl.log.sink import ModeTrack
from sitl.log.state_samples import StateBatch
from sitl.physics.layout import T_MODE_ROW


class LogTap:
    """The compiled plant writes each state sample itself, in its tick loop (the plant's
    sample, the autopilot's setpoints and commands, time, mode, arming, landed flag and the
    running digest, one row every `period` ticks), so the runner calls on_tick only every
    `full` ticks (`full_digest_ticks`), for the control digest (`tick`), the rows' mode changes
    and the flush. The records and digests are those of the per-tick path; publish times are
    spread over the wall time between two reads of the rows.

    `attach` makes one, or None where it does not apply (a log period that does not divide the
    full digest's, a start off a multiple of it, a plant that keeps no digest)."""

    def __init__(
        self,
        vehicle: Any,
        batch: StateBatch,
        digests: DigestRecords,
        modes: ModeTrack,
        full: int,
        interval_ticks: int,
        dt_us: int,
    ) -> None:
        self._vehicle = vehicle
        self._batch = batch
        self._digests = digests
        self._modes = modes
        self.full = full
        self._interval_ticks = interval_ticks  # ticks a /digest record
        self._dt_us = dt_us
        self._period = digests.stride
        self._ctrl: dict[int, int] = {}  # control digests taken, by tick, not yet folded in
        self._ctrl_upto = -1  # the last tick at which `tick` took one
        self._pend: list[tuple[Any, Any]] = []  # (ticks, fold digests) not yet in the samples
        self._row_mode = float(vehicle.mode.value)  # the mode of the last row scanned
        self._tap = batch.use_tap(float(vehicle.mode.value), self._period, dt_us)
        # so that one more stride cannot fill it
        self._drain_at = batch.ROWS - full // self._period - 1

    @classmethod
    def attach(
        cls,
        vehicle: Any,
        batch: StateBatch,
        digests: DigestRecords,
        modes: ModeTrack,
        full: int,
        interval_ticks: int,
        period: int,
        dt_us: int,
        on_full: Any,
    ) -> LogTap | None:
        """A tap attached to the vehicle's plant (`on_full()` is called when the plant has
        filled it: the caller reads it out, `drain`), or None where it does not apply: the
        digest's stride is not the log period `period` (ticks a state sample) or does not divide
        `full`, or the vehicle is not at a multiple of `full`."""
        if digests.stride != period or full % period or vehicle.tick % full:
            return None
        tap = cls(vehicle, batch, digests, modes, full, interval_ticks, dt_us)
        if not vehicle.plant.attach_tap(tap._tap, batch.ap_state, on_full):
            batch.drop_tap()
            return None
        return tap

    def detach(self) -> None:
        """Let go of the tap: the plant steps on without it."""
        self._vehicle.plant.detach_tap()

    def tick(self, tick: int, control: int) -> None:
        """At a multiple of `full`: the vehicle's control digest there, the rows' mode changes
        so far, the rows read out if the next stride could fill the tap."""
        self._ctrl[tick] = control
        self._ctrl_upto = tick
        tap = self._tap
        k = int(tap[0])
        if tap[T_MODE_ROW] >= 0.0:  # a row whose mode differs from the one before it
            self._scan_modes(k)
        if k >= self._drain_at:
            self.drain()

    def _scan_modes(self, k: int) -> None:
        """/mode records for the mode changes in the tap's first k rows, from the first row the
        plant marked (T_MODE_ROW), each at the tick of the first row that shows it, unless
        on_event has written it already."""
        tap, batch = self._tap, self._batch
        first = int(tap[T_MODE_ROW])
        if first < 0:
            return
        tap[T_MODE_ROW] = -1.0
        col = batch.column
        rows = batch.rows
        modes = self._modes
        kind = type(modes.mode)
        for i in range(first, k):
            m = rows[i, col + 1]
            if m == self._row_mode:
                continue
            self._row_mode = m
            tick = int(rows[i, col]) // self._dt_us
            mode = kind(int(m))
            if mode != modes.mode:  # else on_event has written it, at the change's own tick
                modes.seen(tick, mode)

    def drain(self) -> None:
        """The tap's rows as records (`StateBatch.emit`), their digests into the samples."""
        batch = self._batch
        k = int(self._tap[0])
        if not k:
            return
        self._scan_modes(k)
        import numpy as np

        col = batch.column
        rows = batch.rows[:k]
        ticks = rows[:, col].astype(np.int64) // self._dt_us
        bits = np.ascontiguousarray(rows[:, col + 4]).view(np.uint64)
        self._pend.append((ticks, bits))
        batch.emit()  # empties the tap
        self._fold_digests()

    def _fold_digests(self) -> None:
        """The tap's digest samples into the samples (and /digest records), each at a multiple
        of `full` with its control digest folded in as `TickDigest` does; those whose control
        digest `tick` has not taken yet wait. A sample whose tick `tick` was never called at (a
        caller that skipped it) is left out: the records go on after a gap."""
        import numpy as np

        if not self._pend:
            return
        ticks = np.concatenate([t for t, _ in self._pend])
        bits = np.concatenate([b for _, b in self._pend])
        ctrl, full, digests = self._ctrl, self.full, self._digests
        stride = digests.stride
        n = int(np.searchsorted(ticks, self._ctrl_upto, side="right"))  # the rest wait
        due = np.flatnonzero(ticks[:n] % full == 0)
        due_ticks = ticks[due].tolist()
        if (
            n
            and ticks[0] == digests.next_tick
            and ticks[n - 1] - ticks[0] == (n - 1) * stride
            and all(t in ctrl for t in due_ticks)
        ):  # the usual case: in step, every control digest there
            bits[due] ^= np.array([ctrl.pop(t) for t in due_ticks], dtype=np.uint64)
            self._take_in_step(bits[:n])
        else:
            self._take_one_by_one(ticks[:n].tolist(), bits[:n].tolist())
        self._pend = [(ticks[n:], bits[n:])] if n < len(ticks) else []
        for t in [t for t in ctrl if t <= self._ctrl_upto and t < digests.first]:
            del ctrl[t]  # taken at a tick with no row (cannot happen while the period divides)

    def _take_in_step(self, vals: Any) -> None:
        """Samples that follow the record in progress without a gap: whole records straight
        from the array."""
        digests = self._digests
        per = -(-self._interval_ticks // digests.stride)  # samples a record
        if digests.samples:  # the record in progress first
            take = per - len(digests.samples)
            digests.samples.extend(vals[:take].tolist())
            vals = vals[take:]
            if len(digests.samples) >= per:
                digests.write()
        while len(vals) >= per:
            digests.write_values(vals[:per])
            vals = vals[per:]
        digests.samples.extend(vals.tolist())

    def _take_one_by_one(self, ticks: list[int], bits: list[int]) -> None:
        """Samples with a gap among them (or a control digest missing): a record ends at each."""
        digests, ctrl, full = self._digests, self._ctrl, self.full
        stride = digests.stride
        for tick, d in zip(ticks, bits, strict=True):
            if tick % full == 0:
                c = ctrl.pop(tick, None)
                if c is None:  # never taken: a gap
                    if digests.samples:
                        digests.write(tick)
                    digests.first = tick + stride
                    continue
                d ^= c
            if tick != digests.next_tick:
                if digests.samples:
                    digests.write(tick)
                digests.first = tick
            digests.samples.append(d)
            if len(digests.samples) * stride >= self._interval_ticks:
                digests.write(tick)

    _vehicle_digest_interval = 1000  # ticks a /digest record (the recorder's, set by it)

    def close(self, tick: int) -> None:
        """At the end: the control digest of the last tick if due and not taken, every row."""
        if tick % self.full == 0 and tick > self._ctrl_upto:
            self._ctrl[tick] = self._vehicle.control_digest()
        self._ctrl_upto = max(self._ctrl_upto, tick)
        self.drain()
        self._fold_digests()
