"""Motor-failure detection from ESC speed against command (the autopilot is not told).

A rotor counts as failed when its speed is more than MOT_FAIL_ERR below its command (and at
least 5 rad/s) and it is not spinning up (less than 20 rad/s^2; a healthy motor at its current
limit accelerates at 100 rad/s^2 or more on this airframe), continuously for MOT_FAIL_TIME.
A stopped rotor at hover decelerates at about 200 rad/s^2, so the shortfall builds within tens
of milliseconds: the detection delay is MOT_FAIL_TIME plus that (about 0.15 s; measured by
`dodeca-sitl failures`). A stuck rotor is caught the same way once its command moves away.

A rotor found failed is still watched: the allocator commands it MOT_SPIN_MIN (the probe: about
13 N of thrust on this airframe, 2 % of a rotor's maximum) and the monitor marks it healthy again
once it holds that command within the same band (MOT_FAIL_ERR of it, at least 5 rad/s) and
steady (less than 2 rad/s^2: a stopped rotor coasting through the band decelerates at 6 rad/s^2
or more on its own drag) for MOT_FAIL_TIME. A rotor that spins again (SIM_MOT_FAIL cleared) is
back in the allocation within about 0.5 s (its spin-up to the probe, then MOT_FAIL_TIME). There
is no latch: any sequence of failures and recoveries is followed.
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

    def update(
        self, cmd: list[float], w: list[float], dt: float, active: bool
    ) -> tuple[list[int], list[int]]:
        """One check per autopilot tick with the last commands `cmd` and the speeds `w` (rad/s);
        returns (the rotors (0-based) newly found failed, those newly found healthy again)."""
        new: list[int] = []
        back: list[int] = []
        last = self.last_w
        if active and self.primed:
            ef, hold, timer, flags = self.err_frac, self.hold_s, self.timer, self.flags
            for i in range(N):
                c, wi = cmd[i], w[i]
                short = c - wi
                dw = wi - last[i]
                if flags[i] != 0.0:
                    band = max(5.0, ef * c)
                    if c > 0.0 and -band <= short <= band and -2.0 * dt < dw < 2.0 * dt:
                        timer[i] += dt
                        if timer[i] >= hold:
                            self.failed.discard(i)
                            flags[i] = 0.0
                            timer[i] = 0.0
                            back.append(i)
                    else:
                        timer[i] = 0.0
                    continue
                if short > 5.0 and short > ef * c and dw < 20.0 * dt:
                    timer[i] += dt
                    if timer[i] >= hold:
                        self.failed.add(i)
                        flags[i] = 1.0
                        timer[i] = 0.0
                        new.append(i)
                else:
                    timer[i] = 0.0
        for i in range(N):
            last[i] = w[i]
        self.primed = True
        return new, back

    def state(self) -> tuple[float, ...]:
        return (*self.timer, *self.last_w, *self.flags)
