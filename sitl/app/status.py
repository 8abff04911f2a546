"""What `dodeca-sitl run` shows on a terminal: one live status line (a run hook), and the
first-run message while the kernels compile.

The line (mode, arming, height above home, ground speed, battery, real-time factor, peers, log)
is rewritten in place at most 4 times a second of wall time, read from `Vehicle.telemetry()`
every 100 ticks; it is shown only when the output is a terminal (a script or a test reading the
output sees only the start and stop lines).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, TextIO

from sitl import jitcache
from sitl.vehicle.runhooks import NoHooks

REFRESH_S = 0.25  # wall seconds between two rewrites of the line


def kernels_are_cold() -> bool:
    """True when this run must compile a kernel first (its cache is empty or stale)."""
    return any(
        jitcache.cache_is_cold(m) for m in (jitcache.PLANT_KERNEL, jitcache.AUTOPILOT_KERNEL)
    )


class FirstRun:
    """Says that the kernels compile (before) and how long it took (after), on a cold cache;
    says nothing on a warm one. Use as a context manager around building the vehicle."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self.cold = kernels_are_cold()
        self._t0 = 0.0

    def __enter__(self) -> FirstRun:
        self._t0 = time.monotonic()
        if self.cold:
            self.out.write(
                "dodeca-sitl: first run here: compiling the kernels (about 30 s, once; "
                "later runs load them from the cache)\n"
            )
            self.out.flush()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.cold and exc[0] is None:
            self.out.write(
                f"dodeca-sitl: kernels compiled in {time.monotonic() - self._t0:.1f} s\n"
            )
            self.out.flush()


def load_kernels_first(out: TextIO | None = None) -> None:
    """The compiled kernels, before a command imports the modules that use them (an import
    first would compile the autopilot's alone, then the plant's: `jitcache.load_kernels` compiles
    them at once); on a cold cache with the first-run message on `out` (default stdout)."""
    import sys

    with FirstRun(out or sys.stdout):
        jitcache.load_kernels()


class StatusLine(NoHooks):
    """A run hook writing the live line to `out` (a terminal). `peers()` counts the ground
    stations the bridge serves; `log_path` is the recorder's file ("" without a log)."""

    tick_stride = 100

    def __init__(self, out: TextIO, log_path: str = "", peers: Callable[[], int] | None = None):
        self.out = out
        self.log_path = log_path
        self.peers = peers or (lambda: 0)
        self._wall0 = self._next = 0.0
        self._sim0_us = 0
        self._shown = False

    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        self._wall0 = time.monotonic()
        self._sim0_us = vehicle.time_us

    def on_tick(self, vehicle: Any) -> None:
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + REFRESH_S
        self.out.write("\r\x1b[2K" + self.line(vehicle, now))
        self.out.flush()
        self._shown = True

    def line(self, vehicle: Any, now: float) -> str:
        """The status of `vehicle` at wall time `now` (monotonic s)."""
        t = vehicle.telemetry()
        p = t.plant
        height = -(p.pos_ned_m[2] - t.home_ned_m[2])
        speed = math.hypot(p.vel_ned_m_s[0], p.vel_ned_m_s[1])
        wall = now - self._wall0
        rtf = (vehicle.time_us - self._sim0_us) * 1e-6 / wall if wall > 0 else 0.0
        state = "ARMED" if t.armed else "disarmed"
        fs = f" FAILSAFE {t.failsafe}" if t.failsafe else ""
        log = f" | log {self.log_path}" if self.log_path else ""
        return (
            f"{t.mode.name} {state}{fs} | alt {height:6.1f} m | {speed:5.1f} m/s | "
            f"batt {t.battery_remaining_pct:3.0f} % | {rtf:6.1f}x | peers {self.peers()}{log}"
        )

    def on_close(self) -> None:
        if self._shown:
            self.out.write("\n")
            self.out.flush()
