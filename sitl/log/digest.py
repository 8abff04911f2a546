"""The recorder's state digests: the /digest record (`DigestRecord`), the digest of a tick
(`TickDigest`, which `rerun` computes too), the full digest's interval, and the /digest
records of the samples taken (`DigestRecords`)."""

from __future__ import annotations

import dataclasses
import struct
from typing import Any

from sitl.log.codec import DataclassProto
from sitl.log.schema import RecorderError
from sitl.log.sink import RecordSink


@dataclasses.dataclass(frozen=True, slots=True)
class DigestRecord:
    """The vehicle's state digest at ticks first_tick, first_tick + stride, + 2 stride, ...

    `fold` packs them (tick digest "fold", see `TickDigest`) as little-endian uint64, 8 bytes a
    sample, one sample every `stride` ticks. `crc32` is empty: older builds packed a CRC-32 a
    tick there (tick digests "work" and "x", the Python reference kernel's); the field stays so
    that the record's schema does not change.
    """

    first_tick: int
    crc32: bytes
    stride: int = 1
    fold: bytes = b""


class TickDigest:
    """The digest that `on_tick` records; `rerun` computes the same.

    Kind "fold", the one kind (the plant keeps `Plant.digest`): the plant folds its whole state
    (state vector, ESC loops, bus current, landed flag, tick) into a running 64-bit digest after
    every physics tick, in compiled code. The recorder samples it every `stride` ticks (the
    state's period and the full digest's interval have it as a divisor: 20 ticks at the default
    50 Hz), so a difference at any tick changes every later sample, and the first differing
    sample names the tick at which it appeared to within `stride` ticks. Every `full_every`
    ticks the sample also holds `vehicle.control_digest()` (a CRC-32 of the state beyond the
    plant's: autopilot, timers, mode, mission, gusts; ~8 us) in its low 32 bits (xored in).

    Logs of older builds may name kinds "work" or "x" (a CRC-32 every tick, for the Python
    reference kernel, which is gone): those are refused (`RecorderError`).
    """

    KINDS = ("fold",)

    def __init__(self, vehicle: Any, full_every: int, kind: str | None = None) -> None:
        self.vehicle = vehicle
        self.full_every = full_every
        self.kind = kind or "fold"
        if self.kind not in self.KINDS:
            raise RecorderError(
                f"tick digest {self.kind!r}: this build records and compares only 'fold' "
                "(the log is of an older build, with the Python reference kernel)"
            )
        if not vehicle.plant.track_digest:
            raise RecorderError("tick digest 'fold': this plant keeps no running digest")
        self.fn = self._make_fn()

    def _make_fn(self) -> Any:
        """The digest as a closure over what it reads (~1 us a call): the plant's running
        digest, with the vehicle's control digest folded in every `full_every` ticks."""
        plant, every = self.vehicle.plant, self.full_every
        control = self.vehicle.control_digest
        digest = plant.digest_reader()

        def fold_control() -> int:
            d: int = digest()
            if plant.tick % every == 0:
                d ^= control()
            return d

        return fold_control

    def __call__(self) -> int:
        return int(self.fn())


FULL_DIGEST_TICKS = 100


def default_full_digest_ticks(params: Any) -> int:
    """Ticks between full digests: 100 (10 Hz at 1 kHz physics), a whole number of autopilot
    periods."""
    rates = params.rates
    hz = getattr(rates, "autopilot_hz", None)
    period = max(1, rates.physics_hz // hz) if hz else 1
    return max(period, (FULL_DIGEST_TICKS // period) * period)


class DigestRecords:
    """The /digest records: the samples taken (`samples`, one every `stride` ticks from tick
    `first`) and their writing, a record at a time."""

    def __init__(self, sink: RecordSink) -> None:
        self._sink = sink
        self._codec = DataclassProto(DigestRecord)
        self._cid = sink.proto_channel("/digest", self._codec.schema_name, self._codec.schema_data)
        self.samples: list[int] = []  # the record in progress
        self.first = 0  # the tick of samples[0] (or of the next sample, when there is none)
        self.stride = 1  # ticks between two samples

    @property
    def next_tick(self) -> int:
        """The tick of the next sample to come."""
        return self.first + len(self.samples) * self.stride

    def write(self, end_tick: int | None = None) -> None:
        """A record of `samples` (logged at `end_tick`, else at the last sample's tick)."""
        n = len(self.samples)
        self._put(struct.pack(f"<{n}Q", *self.samples), n, end_tick)
        self.samples = []

    def write_values(self, values: Any) -> None:
        """A record of `values` (a numpy uint64 array) from `first` on, with nothing kept in
        `samples`."""
        self._put(values.astype("<u8").tobytes(), len(values))

    def write_last(self, tick: int, value: int) -> None:
        """The record of the run's last tick, when it is short of a stride: one sample."""
        rec = DigestRecord(tick, b"", 1, struct.pack("<Q", value))
        self._sink.write(self._cid, tick * self._sink.dt_us, self._codec.encode(rec))

    def _put(self, data: bytes, n: int, end_tick: int | None = None) -> None:
        first, stride = self.first, self.stride
        if end_tick is None:
            end_tick = first + (n - 1) * stride
        rec = DigestRecord(first, b"", stride, data)
        self._sink.write(self._cid, end_tick * self._sink.dt_us, self._codec.encode(rec))
        self.first = first + n * stride
