"""The recorder's state digests: the /digest record (`DigestRecord`), the digest of a tick
(`TickDigest`, which `rerun` computes too), the full digest's interval, and the recorder's
/digest writing (`_DigestRecords`, a base of `McapRecorder`)."""

from __future__ import annotations

import dataclasses
import struct
import zlib
from typing import Any

from sitl.log.recorder_base import _RecorderBase
from sitl.log.schema import RecorderError


@dataclasses.dataclass(frozen=True, slots=True)
class DigestRecord:
    """The vehicle's state digest at ticks first_tick, first_tick + stride, + 2 stride, ...

    Tick digest "fold" (see `TickDigest`): `fold` packs them as little-endian uint64, 8 bytes a
    sample, one sample every `stride` ticks. Tick digests "work" and "x": `crc32` packs them as
    little-endian uint32, 4 bytes a tick (stride 1).
    """

    first_tick: int
    crc32: bytes
    stride: int = 1
    fold: bytes = b""


class TickDigest:
    """The digest that `on_tick` records; `rerun` computes the same.

    Kind "fold" (the compiled kernel, whose plant keeps `Plant.digest`): the plant folds its whole
    state (state vector, ESC loops, bus current, landed flag, tick) into a running 64-bit digest
    after every physics tick, in compiled code. The recorder samples it every `stride` ticks
    (the state's period and the full digest's interval have it as a divisor: 20 ticks at the
    default 50 Hz), so a difference at any tick changes every later sample, and the first
    differing sample names the tick at which it appeared to within `stride` ticks. Every
    `full_every` ticks the sample also holds `vehicle.control_digest()` (a CRC-32 of the state
    beyond the plant's: autopilot, timers, mode, mission, gusts; ~8 us) in its low 32 bits
    (xored in); a vehicle without it, the CRC-32 of `vehicle.state_digest()`.

    Kinds "work" and "x" (another kernel, a plant without `digest`): a CRC-32 every tick.
    Every tick it covers the plant's whole state: with the compiled kernel, its work array (the
    state vector, ESC loops, battery, held inputs, failures and wind: one `zlib.crc32` of the
    buffer, ~0.3 us); otherwise the state vector, landed flag, bus current and tick. Every
    `full_every` ticks it also folds in `vehicle.state_digest()` (the autopilot's integrators
    and filters, timers, mode, mission, the gust generator), which costs ~50-70 us a call, two to
    three times a whole loop tick with the compiled kernel: at the default (`FULL_DIGEST_TICKS`,
    100 ms) it costs ~0.6 us a tick. A difference anywhere in the plant shows at the very tick it
    appears; one inside the autopilot shows on the next tick its output moves the plant, and at
    the latest at the next full digest.
    """

    def __init__(self, vehicle: Any, full_every: int, kind: str | None = None) -> None:
        self.vehicle = vehicle
        self.full_every = full_every
        self.full = getattr(vehicle, "state_digest", None)
        plant = vehicle.plant
        work = _plant_work_state(plant)
        usable = work is not None
        self.kind = kind or ("work" if usable else "x")
        if self.kind == "work" and not usable:
            raise RecorderError("tick digest 'work': this plant has no work array (another kernel)")
        self._work = work
        self._pack = struct.Struct(f"<{len(plant.x)}d?dq").pack
        if self.kind == "fold" and getattr(plant, "digest", None) is None:
            raise RecorderError(
                "tick digest 'fold': this plant keeps no running digest (another kernel)"
            )
        self.fn = self._make_fn()

    @staticmethod
    def default_kind(vehicle: Any) -> str | None:
        """ "fold" where the plant keeps its running digest, else None (TickDigest's own choice)."""
        return "fold" if getattr(vehicle.plant, "digest", None) is not None else None

    def _make_fn(self) -> Any:
        """The digest as a closure over what it reads (the per-tick path: ~1 us)."""
        plant, full, every, crc32 = self.vehicle.plant, self.full, self.full_every, zlib.crc32
        if self.kind == "fold":
            # the plant folds its own state in every tick: the rest is the vehicle's control state
            control = getattr(self.vehicle, "control_digest", None)
            reader = getattr(plant, "digest_reader", None)
            if full is not None and control is not None and reader is not None:
                digest = reader()

                def fold_control() -> int:
                    d: int = digest()
                    if plant.tick % every == 0:
                        d ^= control()
                    return d

                return fold_control

            def fold_digest() -> int:
                d: int = plant.digest
                if full is not None and plant.tick % every == 0:
                    d ^= crc32(full())
                return d

            return fold_digest
        if self.kind == "work":
            buf = memoryview(self._work).cast("B")  # the kernel's array lives as long as the plant

            def work_digest() -> int:
                crc = crc32(buf)
                if full is not None and plant.tick % every == 0:
                    crc = crc32(full(), crc)
                return crc

            return work_digest
        pack = self._pack

        def state_digest() -> int:
            crc = crc32(
                pack(*plant.x, bool(plant.landed), float(plant.bus_current_a), int(plant.tick))
            )
            if full is not None and plant.tick % every == 0:
                crc = crc32(full(), crc)
            return crc

        return state_digest

    def __call__(self) -> int:
        return int(self.fn())


FULL_DIGEST_TICKS = 100


def _plant_work_state(plant: Any) -> Any:
    """The plant's persistent state words (`Plant.state_words`: a live view, without the
    scratch space `plant.state()` overwrites), or None for a plant without them."""
    words = getattr(plant, "state_words", None)
    if words is None:
        return None
    view = words()
    return view if view.flags.c_contiguous else None


def default_full_digest_ticks(params: Any) -> int:
    """Ticks between full digests: 100 (10 Hz at 1 kHz physics), a whole number of autopilot
    periods."""
    rates = params.rates
    hz = getattr(rates, "autopilot_hz", None)
    period = max(1, rates.physics_hz // hz) if hz else 1
    return max(period, (FULL_DIGEST_TICKS // period) * period)


class _DigestRecords(_RecorderBase):
    """McapRecorder's /digest records of the samples taken (`_crcs`)."""

    def _write_digest(self, end_tick: int | None = None) -> None:
        """A /digest record of the samples in `_crcs` (logged at `end_tick`, else at the last
        sample's tick)."""
        n = len(self._crcs)
        kind = "Q" if self._digest.kind == "fold" else "I"
        self._put_digest(struct.pack(f"<{n}{kind}", *self._crcs), n, end_tick)
        self._crcs = []

    def _write_digest_values(self, values: Any) -> None:
        """A /digest record of `values` (a numpy uint64 array, the "fold" kind) from
        `_digest_first` on, with nothing kept in `_crcs`."""
        self._put_digest(values.astype("<u8").tobytes(), len(values))

    def _put_digest(self, data: bytes, n: int, end_tick: int | None = None) -> None:
        first, stride = self._digest_first, self._digest_stride
        if end_tick is None:
            end_tick = first + (n - 1) * stride
        rec = (
            DigestRecord(first, b"", stride, data)
            if self._digest.kind == "fold"
            else DigestRecord(first, data)
        )
        self._write(
            self._digest_cid, "/digest", end_tick * self._dt_us, self._digest_codec.encode(rec)
        )
        self._digest_first = first + n * stride
