"""The recorder's bad packets (`BadPackets`): every datagram or frame the bridge rejected
counted once a second (/mavlink/bad_count), the raw bytes of a few recorded (/mavlink/bad)."""

from __future__ import annotations

import re

from sitl.log.sink import RecordSink

# Bad packets (datagrams and frames the bridge rejected): every one is counted, in one
# /mavlink/bad_count record per second of sim time that had any; the raw bytes of the first
# BAD_RAW_PER_S of each second go to /mavlink/bad, cut to BAD_RAW_MAX_BYTES (a MAVLink 2 frame
# is at most 280 bytes). A flood of garbage thus adds at most about 4 kB per second to the log.
BAD_RAW_PER_S = 10
BAD_RAW_MAX_BYTES = 300
_BAD_REASONS_MAX = 32  # distinct reasons kept per count record; more are counted as "other"
_DIGITS = re.compile(r"0x[0-9a-fA-F]+|\d+")


class BadPackets:
    """The count of the second of sim time in progress and the raw packets kept of it."""

    def __init__(self, sink: RecordSink) -> None:
        self._sink = sink
        self.total = 0  # bad packets told to `add` while recording
        self._sec = -1  # the second of sim time the count in progress is for
        self._n = 0
        self._raw = 0
        self._dropped = 0
        self._last_us = 0
        self._reasons: dict[str, int] = {}

    def add(self, time_us: int, peer: tuple[str, int], raw: bytes, reason: str) -> None:
        """A rejected datagram or frame at sim time `time_us`: counted; its bytes recorded if
        fewer than BAD_RAW_PER_S came this second."""
        sec = time_us // 1_000_000
        if sec != self._sec:
            self.write_count(time_us)
            self._sec = sec
        self.total += 1
        self._n += 1
        self._last_us = time_us
        key = _DIGITS.sub("N", str(reason))[:80]  # "unknown message id N": one key, not thousands
        reasons = self._reasons
        if key not in reasons and len(reasons) >= _BAD_REASONS_MAX:
            key = "other"
        reasons[key] = reasons.get(key, 0) + 1
        if self._raw >= BAD_RAW_PER_S:
            self._dropped += 1
            return
        self._raw += 1
        data = bytes(raw)
        self._sink.write_json(
            "/mavlink/bad",
            "dodeca.BadPacket",
            time_us,
            {
                "time_us": time_us,
                "peer": f"{peer[0]}:{peer[1]}",
                "reason": str(reason)[:200],
                "length": len(data),
                "raw_hex": data[:BAD_RAW_MAX_BYTES].hex(),
                "truncated": len(data) > BAD_RAW_MAX_BYTES,
            },
        )

    def second_over(self, time_us: int) -> bool:
        """Whether a count waits whose second of sim time is over at `time_us`."""
        return bool(self._n) and time_us // 1_000_000 != self._sec

    def write_count(self, now_us: int) -> None:
        """The count of the second in progress, logged at the end of that second (or `now_us`,
        sim time now, if sooner: the run ends): no later record is earlier, which keeps the
        log in time order without holding the others back for it."""
        if not self._n:
            return
        self._sink.write_json(
            "/mavlink/bad_count",
            "dodeca.BadPacketCount",
            min((self._sec + 1) * 1_000_000, now_us),
            {
                "time_us": self._last_us,
                "second": self._sec,
                "count": self._n,
                "total": self.total,
                "raw_recorded": self._raw,
                "raw_dropped": self._dropped,
                "reasons": self._reasons,
            },
        )
        self._n = self._raw = self._dropped = 0
        self._reasons = {}
