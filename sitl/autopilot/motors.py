"""Motor-failure detection from ESC speed against command (the autopilot is not told).

A rotor counts as failed when its speed is more than MOT_FAIL_ERR below its command (and at
least 5 rad/s) and it is not spinning up (less than 20 rad/s^2; a healthy motor at its current
limit accelerates at 100 rad/s^2 or more on this airframe), continuously for MOT_FAIL_TIME.
A stopped rotor at hover decelerates at about 200 rad/s^2, so the shortfall builds within tens
of milliseconds: the detection delay is MOT_FAIL_TIME plus that (about 0.15 s; measured by
`dodeca-sitl failures`). A stuck rotor is caught the same way once its command moves away.
"""

from __future__ import annotations

N = 12


class MotorMonitor:
    __slots__ = ("err_frac", "hold_s", "timer", "last_w", "failed", "primed", "flags")

    def __init__(self, err_frac: float, hold_s: float) -> None:
        self.err_frac, self.hold_s = err_frac, hold_s
        self.timer = [0.0] * N
        self.last_w = [0.0] * N
        self.failed: set[int] = set()
        self.flags = [0.0] * N  # 1.0 for a rotor found failed (for the state digest)
        self.primed = False

    def update(self, cmd: list[float], w: list[float], dt: float, active: bool) -> list[int]:
        """One check per autopilot tick; returns the rotors (0-based) newly found failed."""
        new: list[int] = []
        last = self.last_w
        if active and self.primed:
            ef, hold, timer = self.err_frac, self.hold_s, self.timer
            for i in range(N):
                if i in self.failed:
                    continue
                c, wi = cmd[i], w[i]
                short = c - wi
                if short > 5.0 and short > ef * c and (wi - last[i]) < 20.0 * dt:
                    timer[i] += dt
                    if timer[i] >= hold:
                        self.failed.add(i)
                        self.flags[i] = 1.0
                        new.append(i)
                else:
                    timer[i] = 0.0
        for i in range(N):
            last[i] = w[i]
        self.primed = True
        return new

    def state(self) -> tuple[float, ...]:
        return (*self.timer, *self.last_w, *self.flags)
