"""What the parts of `sitl.log.recorder.McapRecorder` (its mixin bases) share: the recorder's
attributes and the methods one part calls in another, declared for the type checker only (no
attribute or method exists here at run time: `McapRecorder.__init__` makes the attributes)."""

from __future__ import annotations

from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from sitl.log.codec import DataclassProto, MavlinkProto
    from sitl.log.mcapfile import McapFileWriter, TimeOrder
    from sitl.log.state_samples import _StateBatch


class _Digest(Protocol):
    """What the parts read of the recorder's `sitl.log.digest.TickDigest`: declared here, not
    imported, because digest.py builds on this module (an import back would be a cycle)."""

    kind: str  # "fold", "work" or "x" (see TickDigest)


class _RecorderBase:
    """The attributes of a McapRecorder (see its `__init__`) its parts use."""

    path: Path
    log_rate_hz: float
    digest_interval_ticks: int
    full_digest_ticks: int | None
    flush_interval_s: float
    error: str | None
    dropped: int
    bad_packets: int
    tick_stride: int
    _closed: bool
    _started: bool
    _live: bool
    _file: IO[bytes]
    _writer: McapFileWriter
    _order: TimeOrder
    _add: Any
    _mavlink: dict[tuple[str, str], tuple[int, MavlinkProto]]
    _mav_later: list[tuple[Any, ...]]
    _mav_seq: int
    _last_flush: float
    _crcs: list[int]
    _digest_first: int
    _digest_stride: int
    _digest: _Digest
    _digest_cid: int
    _digest_codec: DataclassProto
    _log_cid: int
    _log_msg: Any
    _mode: Any
    _has_mode: bool
    _vehicle: Any
    _period: int
    _dt_us: int
    _batch: _StateBatch | None
    _tap: Any
    _ctrl: dict[int, int]
    _ctrl_upto: int
    _row_mode: Any
    _tap_pend: list[tuple[Any, Any]]
    _bad_sec: int
    _bad_n: int
    _bad_raw: int
    _bad_dropped: int
    _bad_last_us: int
    _bad_reasons: dict[str, int]
    _take_vehicle_events: Any
    _events_held: list[Any]

    if TYPE_CHECKING:  # made by McapRecorder or another of its parts

        def _proto_channel(self, topic: str, schema_name: str, schema_data: bytes) -> int: ...

        def _write(
            self, cid: int, topic: str, time_us: int, data: bytes, sequence: int = 0
        ) -> None: ...

        def _write_json(
            self, topic: str, schema: str, time_us: int, obj: dict[str, Any], sequence: int = 0
        ) -> None: ...

        def _write_mode(self, tick: int, mode: Any) -> None: ...

        def _write_digest(self, end_tick: int | None = None) -> None: ...

        def _write_digest_values(self, values: Any) -> None: ...

        def _write_bad_count(self, now_us: int) -> None: ...

        def _emit_state(self) -> None: ...

        def _mav_catch_up(self) -> None: ...

        def _fail(self, exc: BaseException) -> None: ...

        def _flush(self) -> None: ...

        def on_event(self, event: Any) -> None: ...
