"""Full-loop figures of `dodeca-sitl bench` (the runner, its sockets and the recorder)."""

from __future__ import annotations

from typing import Any

from .params import Params

LOOP_KEYS = ("full_loop_rtf", "full_loop_rtf_no_io", "realtime_error_pct", "telemetry_jitter_p99_ms",
             "ack_latency_p99_ms", "ready_s", "rss_mb", "log_mb_per_min", "recorder_cost_pct")


def loop_figures(params: Params, seconds: float, repeats: int) -> tuple[dict[str, Any], dict[str, str]]:
    return {k: None for k in LOOP_KEYS}, {k: "not measured yet" for k in LOOP_KEYS}
