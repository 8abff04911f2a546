"""A scalar PID for the cascade: derivative on measurement, clamped integrator that stops while
the output it drives is saturated in the direction of the error (anti-windup), output limit."""

from __future__ import annotations


class Pid:
    __slots__ = ("kp", "ki", "kd", "imax", "out_max", "integ", "last_meas", "primed")

    def __init__(
        self, kp: float, ki: float, kd: float, imax: float, out_max: float = float("inf")
    ) -> None:
        self.kp, self.ki, self.kd, self.imax, self.out_max = kp, ki, kd, imax, out_max
        self.integ = 0.0
        self.last_meas = 0.0
        self.primed = False

    def reset(self, integ: float = 0.0) -> None:
        self.integ = integ
        self.primed = False

    def update(
        self,
        target: float,
        meas: float,
        dt: float,
        ff: float = 0.0,
        hold_hi: bool = False,
        hold_lo: bool = False,
    ) -> float:
        """Output = ff + kp e + integ - kd d(meas)/dt. hold_hi/hold_lo: the actuator is saturated
        high/low, so the integrator may not grow in that direction."""
        err = target - meas
        d = 0.0
        if self.primed and self.kd != 0.0:
            d = -self.kd * (meas - self.last_meas) / dt
        self.last_meas = meas
        self.primed = True
        if self.ki != 0.0:
            step = self.ki * err * dt
            if not ((step > 0.0 and hold_hi) or (step < 0.0 and hold_lo)):
                i = self.integ + step
                lim = self.imax
                self.integ = lim if i > lim else (-lim if i < -lim else i)
        out = ff + self.kp * err + self.integ + d
        lim = self.out_max
        return lim if out > lim else (-lim if out < -lim else out)
