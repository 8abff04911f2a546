"""`dodeca-sitl info LOG`: what a log holds (channels, counts, duration) and a flight summary."""

from __future__ import annotations

import argparse
import math
from typing import Any

HELP = "print a log's channels, message counts, duration and a flight summary"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="an MCAP log written by `dodeca-sitl run`")


def flight_summary(run_log: Any) -> dict[str, Any]:
    """Maximum altitude above home (m), horizontal distance flown (m), top speed (m/s), events
    and modes."""
    max_alt = 0.0
    distance = 0.0
    top_speed = 0.0
    last: tuple[float, float] | None = None
    for _, st in run_log.decoded("/vehicle/state"):
        n, e, d = st["pos_ned_m"]
        max_alt = max(max_alt, -d)
        top_speed = max(top_speed, math.sqrt(sum(v * v for v in st["vel_ned_m_s"])))
        if last is not None:
            distance += math.hypot(n - last[0], e - last[1])
        last = (n, e)
    events = [(m.time_s, rec["kind"], rec["text"]) for m, rec in run_log.decoded("/events")]
    modes = [(m.time_s, rec["name"]) for m, rec in run_log.decoded("/mode")]
    return {
        "max_altitude_m": max_alt,
        "distance_m": distance,
        "top_speed_m_s": top_speed,
        "events": events,
        "modes": modes,
    }


def bad_packet_summary(run_log: Any) -> dict[str, Any]:
    """Bad packets the bridge rejected: the total and the count by reason (/mavlink/bad_count)."""
    total = 0
    reasons: dict[str, int] = {}
    for _, rec in run_log.decoded("/mavlink/bad_count"):
        total += int(rec.get("count", 0))
        for r, n in (rec.get("reasons") or {}).items():
            reasons[r] = reasons.get(r, 0) + int(n)
    return {"total": total, "reasons": reasons}


def run(args: argparse.Namespace) -> int:
    from sitl.log.reader import read_log

    log = read_log(args.log)
    meta = log.meta
    print(
        f"{log.path}: {meta.get('airframe', '?')}, dodeca-sitl {meta.get('version', '?')}, "
        f"seed {meta.get('seed', '?')}, kernel {meta.get('kernel', '?')}"
    )
    print(
        f"  recorded {meta.get('started_utc', '?')} on {meta.get('cpu', '?')} "
        f"(Python {meta.get('python', '?')}, numpy {meta.get('numpy', '?')})"
    )
    state = (
        "complete (summary, indexes, statistics)"
        if log.complete
        else (
            "interrupted: no summary, read up to its last complete chunk "
            f"({log.truncated or 'end of file'})"
        )
    )
    print(f"  file: {state}")
    dur = log.duration_s
    print(f"  duration {dur:.3f} s of sim time; log rate {meta.get('log_rate_hz', '?')} Hz")
    print("  channels:")
    for topic in log.topics():
        ch = log.channels[topic]
        n = len(ch.messages)
        span = (ch.messages[-1].log_time_ns - ch.messages[0].log_time_ns) * 1e-9 if n > 1 else 0.0
        rate = f"{(n - 1) / span:8.1f} Hz" if span > 0 else " " * 11
        print(f"    {topic:36s} {n:8d}  {rate}  {ch.schema_name} ({ch.message_encoding})")
    mav_in = sum(log.count(t) for t in log.topics("/mavlink/in/"))
    mav_out = sum(log.count(t) for t in log.topics("/mavlink/out/"))
    s = flight_summary(log)
    print("  flight:")
    print(
        f"    maximum altitude {s['max_altitude_m']:.2f} m above home, "
        f"distance {s['distance_m']:.1f} m, "
        f"top speed {s['top_speed_m_s']:.2f} m/s"
    )
    print(
        f"    MAVLink messages: {mav_in} in, {mav_out} out; "
        f"inputs: {log.count('/inputs')} commands, "
        f"{log.count('/pilot')} pilot"
    )
    bad = bad_packet_summary(log)
    if bad["total"] or log.count("/mavlink/bad"):
        reasons = ", ".join(
            f"{n} {r}" for r, n in sorted(bad["reasons"].items(), key=lambda kv: -kv[1])
        )
        print(
            f"    bad packets: {bad['total']} rejected ({reasons}); "
            f"{log.count('/mavlink/bad')} recorded raw"
        )
    else:
        print("    bad packets: 0")
    if s["modes"]:
        print("    modes: " + ", ".join(f"{name} at {t:.2f} s" for t, name in s["modes"]))
    print(f"    events: {len(s['events'])}")
    for t, kind, text in s["events"]:
        print(f"      {t:9.3f} s  {kind:24s} {text}")
    return 0
