"""The recorder's log tap (`_LogTap`, a base of `McapRecorder`): the state rows the
compiled plant writes in its tick loop, read out as records, their mode changes as /mode
records and their running digests as /digest samples."""

from __future__ import annotations

import time
from typing import Any

from sitl.log.flush import _HOLD_MAX_BYTES, _RELEASE_BYTES
from sitl.log.recorder_base import _RecorderBase


class _LogTap(_RecorderBase):
    """McapRecorder's reading of the log tap."""

    def _tap_tick(self, vehicle: Any) -> Any:
        """`on_tick` with a log tap: the compiled plant writes each state sample itself, in its
        tick loop (`Plant.attach_tap`: the plant's sample, the autopilot's setpoints and commands,
        time, mode, arming, landed flag and the running digest, one row every `_period` ticks),
        so the runner calls on_tick only every `full_digest_ticks`, for the control digest, the
        rows' mode changes, the batch and the flush. The records and digests are those of the
        per-tick path; publish times are spread over the wall time between two reads of the rows.
        None where it does not apply (the Python plant or autopilot, a log period that does not
        divide the full digest's)."""
        batch = self._batch
        plant = vehicle.plant
        slots = getattr(vehicle, "status_slots", lambda: None)()
        control = getattr(vehicle, "control_digest", None)
        full = int(self.full_digest_ticks or 0)
        if (
            batch is None
            or not batch._compiled
            or slots is None
            or slots[0] is not batch._ap_state
            or control is None
            or getattr(vehicle, "state_digest", None) is None
            or self._digest.kind != "fold"
            or self._digest_stride != self._period
            or full % self._period
            or vehicle.tick % full
            or not self._has_mode
            or not hasattr(plant, "attach_tap")
        ):
            return None
        tap = batch.use_tap(slots[1], float(vehicle.mode.value), self._period, self._dt_us)
        if not plant.attach_tap(tap, slots[0], self._tap_full):
            batch.tap = None
            return None
        self._tap = tap
        self.tick_stride = full
        self._row_mode = float(vehicle.mode.value)
        ctrl, dt_us = self._ctrl, self._dt_us
        from sitl.physics.layout import T_MODE_ROW as mode_row

        drain_at = batch.ROWS - full // self._period - 1  # so that one more stride cannot fill it
        monotonic = time.monotonic
        order = self._order

        def on_tick(v: Any) -> None:
            tick = plant.tick
            if tick % full or not self._live:
                return
            try:
                ctrl[tick] = control()
                self._ctrl_upto = tick
                k = int(tap[0])
                if tap[mode_row] >= 0.0:  # a row whose mode differs from the one before it
                    self._tap_modes(k)
                if k >= drain_at:
                    self._tap_drain()
                if self._bad_n and tick * dt_us // 1_000_000 != self._bad_sec:
                    self._write_bad_count(tick * dt_us)  # the second is over
                if monotonic() - self._last_flush >= self.flush_interval_s or (
                    not self._mav_later and order.held_bytes > _RELEASE_BYTES
                ):
                    self._flush()
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)

        return on_tick

    def _tap_modes(self, k: int) -> None:
        """/mode records for the mode changes in the tap's first k rows, from the first row the
        plant marked (T_MODE_ROW), each at the tick of the first row that shows it, unless
        on_event has written it already."""
        from sitl.physics.layout import T_MODE_ROW

        tap, batch = self._tap, self._batch
        assert batch is not None
        first = int(tap[T_MODE_ROW])
        if first < 0:
            return
        tap[T_MODE_ROW] = -1.0
        col = batch.column
        rows = batch._rows
        kind = type(self._mode)
        for i in range(first, k):
            m = rows[i, col + 1]
            if m == self._row_mode:
                continue
            self._row_mode = m
            tick = int(rows[i, col]) // self._dt_us
            mode = kind(int(m))
            if mode != self._mode:  # else on_event has written it, at the change's own tick
                self._mode = mode
                self._write_mode(tick, mode)

    def _tap_full(self) -> None:
        """The plant filled the tap (on_tick was not called for a while): read it out."""
        if not self._live:
            self._detach_tap()
            return
        try:
            self._tap_drain()
            if self._order.held_bytes > _HOLD_MAX_BYTES:  # on_tick has not come for minutes
                self._flush()
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)
            if self._tap is not None:
                self._detach_tap()

    def _tap_drain(self) -> None:
        """The tap's rows as records (`_StateBatch.emit`), their digests into `_crcs`."""
        tap, batch = self._tap, self._batch
        assert batch is not None
        k = int(tap[0])
        if not k:
            return
        self._tap_modes(k)
        import numpy as np

        col = batch.column
        rows = batch._rows[:k]
        ticks = rows[:, col].astype(np.int64) // self._dt_us
        bits = np.ascontiguousarray(rows[:, col + 4]).view(np.uint64)
        self._tap_pend.append((ticks, bits))
        batch.emit()  # empties the tap
        self._tap_digests()

    def _tap_digests(self) -> None:
        """The tap's digest samples into `_crcs` (and /digest records), each at a multiple of
        `full_digest_ticks` with its control digest folded in as `TickDigest` does; those whose
        control digest on_tick has not taken yet wait. A sample whose tick on_tick was never
        called at (a caller that skipped it) is left out: the records go on after a gap."""
        import numpy as np

        if not self._tap_pend:
            return
        ticks = np.concatenate([t for t, _ in self._tap_pend])
        bits = np.concatenate([b for _, b in self._tap_pend])
        ctrl, full = self._ctrl, int(self.full_digest_ticks or 1)
        stride, crcs = self._digest_stride, self._crcs
        n = int(np.searchsorted(ticks, self._ctrl_upto, side="right"))  # the rest wait
        due = np.flatnonzero(ticks[:n] % full == 0)
        due_ticks = ticks[due].tolist()
        start = self._digest_first + len(crcs) * stride
        if (
            n
            and ticks[0] == start
            and ticks[n - 1] - ticks[0] == (n - 1) * stride
            and all(t in ctrl for t in due_ticks)
        ):  # the usual case: in step, every control digest there
            bits[due] ^= np.array([ctrl.pop(t) for t in due_ticks], dtype=np.uint64)
            vals = bits[:n]
            per = -(-self.digest_interval_ticks // stride)  # samples a record
            if crcs:  # the record in progress first
                take = per - len(crcs)
                crcs.extend(vals[:take].tolist())
                vals = vals[take:]
                if len(crcs) >= per:
                    self._write_digest()
                    crcs = self._crcs
            while len(vals) >= per:  # whole records straight from the array
                self._write_digest_values(vals[:per])
                vals = vals[per:]
            crcs.extend(vals.tolist())
        else:
            for tick, d in zip(ticks[:n].tolist(), bits[:n].tolist(), strict=True):
                if tick % full == 0:
                    c = ctrl.pop(tick, None)
                    if c is None:  # never taken: a gap
                        if crcs:
                            self._write_digest(tick)
                            crcs = self._crcs
                        self._digest_first = tick + stride
                        continue
                    d ^= c
                if tick != self._digest_first + len(crcs) * stride:
                    if crcs:
                        self._write_digest(tick)
                        crcs = self._crcs
                    self._digest_first = tick
                crcs.append(d)
                if len(crcs) * stride >= self.digest_interval_ticks:
                    self._write_digest(tick)
                    crcs = self._crcs
        self._tap_pend = [(ticks[n:], bits[n:])] if n < len(ticks) else []
        for t in [t for t in ctrl if t <= self._ctrl_upto and t < self._digest_first]:
            del ctrl[t]  # taken at a tick with no row (cannot happen while the period divides)

    def _tap_close(self, tick: int) -> None:
        """At the end: the control digest of the last tick if due and not taken, every row."""
        control = getattr(self._vehicle, "control_digest", None)
        full = int(self.full_digest_ticks or 1)
        if tick % full == 0 and tick > self._ctrl_upto and control is not None:
            self._ctrl[tick] = control()
        self._ctrl_upto = max(self._ctrl_upto, tick)
        self._tap_drain()
        self._tap_digests()

    def _detach_tap(self) -> None:
        if self._tap is None:
            return
        self._tap = None
        self._vehicle.plant.detach_tap()

    def _emit_state(self) -> None:
        """Write out the state samples kept (the batch's, or the tap's rows)."""
        if self._tap is not None:
            self._tap_drain()
        elif self._batch is not None:
            self._batch.emit()
