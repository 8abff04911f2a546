"""The one clock: an integer count of physics ticks, each a whole number of microseconds.

Every loop rate is a whole number of physics ticks (checked when parameters load). Only the
`Pacer`, at the edge, reads wall time: it decides how long to wait, never what happens.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from sitl.errors import SitlError


@dataclass(slots=True)
class SimClock:
    """Simulated time. `tick` counts physics steps of `dt_us` microseconds."""

    dt_us: int
    tick: int = 0

    @property
    def time_us(self) -> int:
        return self.tick * self.dt_us

    @property
    def time_s(self) -> float:
        return self.tick * self.dt_us * 1e-6

    def period_ticks(self, hz: float) -> int:
        """Ticks per period of a loop at `hz`; the period must be a whole number of ticks."""
        if not hz > 0:
            raise SitlError(f"rate {hz!r} Hz: expected a positive rate")
        ticks = round(1e6 / (hz * self.dt_us))
        if ticks < 1 or abs(ticks * self.dt_us * hz - 1e6) > 1e-6 * 1e6:
            raise SitlError(
                f"rate {hz!r} Hz: expected a rate that divides {1e6 / self.dt_us:g} Hz into whole ticks"
            )
        return ticks

    def due(self, period_ticks: int, phase: int = 0) -> bool:
        return (self.tick - phase) % period_ticks == 0

    def advance(self) -> None:
        self.tick += 1


class Pacer:
    """Keeps sim time at `speed` times wall time (None: flat out). Reads the wall clock only."""

    def __init__(self, speed: float | None) -> None:
        if speed is not None and not speed > 0:
            raise SitlError(f"speed {speed!r}: expected a positive factor or max")
        self.speed = speed
        self._wall0 = time.perf_counter()
        self._sim0_us = 0

    def restart(self, sim_us: int) -> None:
        self._wall0 = time.perf_counter()
        self._sim0_us = sim_us

    def wait_s(self, sim_us: int) -> float:
        """Seconds of wall time until `sim_us` is due (<= 0: due now)."""
        if self.speed is None:
            return 0.0
        target = self._wall0 + (sim_us - self._sim0_us) * 1e-6 / self.speed
        return target - time.perf_counter()

    def lag_s(self, sim_us: int) -> float:
        return -self.wait_s(sim_us)
