"""The recorder's bad packets (`_BadPackets`, a base of `McapRecorder`): every datagram or
frame the bridge rejected counted once a second, the raw bytes of a few recorded."""

from __future__ import annotations

import re

from sitl.log.recorder_base import _RecorderBase

# Bad packets (datagrams and frames the bridge rejected): every one is counted, in one
# /mavlink/bad_count record per second of sim time that had any; the raw bytes of the first
# BAD_RAW_PER_S of each second go to /mavlink/bad, cut to BAD_RAW_MAX_BYTES (a MAVLink 2 frame
# is at most 280 bytes). A flood of garbage thus adds at most about 4 kB per second to the log.
BAD_RAW_PER_S = 10
BAD_RAW_MAX_BYTES = 300
_BAD_REASONS_MAX = 32  # distinct reasons kept per count record; more are counted as "other"
_DIGITS = re.compile(r"0x[0-9a-fA-F]+|\d+")


class _BadPackets(_RecorderBase):
    """McapRecorder's /mavlink/bad_count and /mavlink/bad records."""

    def on_bad_packet(self, time_us: int, peer: tuple[str, int], raw: bytes, reason: str) -> None:
        """A datagram or frame the bridge rejected (bad CRC, truncated, unknown id, refused by
        signing...): counted; its bytes recorded if fewer than BAD_RAW_PER_S came this second."""
        if not self._live:
            return
        try:
            sec = time_us // 1_000_000
            if sec != self._bad_sec:
                self._write_bad_count(time_us)
                self._bad_sec = sec
            self.bad_packets += 1
            self._bad_n += 1
            self._bad_last_us = time_us
            key = _DIGITS.sub("N", str(reason))[
                :80
            ]  # "unknown message id N": one key, not thousands
            reasons = self._bad_reasons
            if key not in reasons and len(reasons) >= _BAD_REASONS_MAX:
                key = "other"
            reasons[key] = reasons.get(key, 0) + 1
            if self._bad_raw >= BAD_RAW_PER_S:
                self._bad_dropped += 1
                return
            self._bad_raw += 1
            data = bytes(raw)
            self._write_json(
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
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def _write_bad_count(self, now_us: int) -> None:
        """The count of the second in progress, logged at the end of that second (or `now_us`,
        sim time now, if sooner: the run ends): no later record is earlier, which keeps the
        log in time order without holding the others back for it."""
        if not self._bad_n:
            return
        self._write_json(
            "/mavlink/bad_count",
            "dodeca.BadPacketCount",
            min((self._bad_sec + 1) * 1_000_000, now_us),
            {
                "time_us": self._bad_last_us,
                "second": self._bad_sec,
                "count": self._bad_n,
                "total": self.bad_packets,
                "raw_recorded": self._bad_raw,
                "raw_dropped": self._bad_dropped,
                "reasons": self._bad_reasons,
            },
        )
        self._bad_n = self._bad_raw = self._bad_dropped = 0
        self._bad_reasons = {}
