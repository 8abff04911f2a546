"""A scalar PID for the cascade: derivative on measurement, clamped integrator that stops while
the output it drives is saturated in the direction of the error (anti-windup), output limit.

The computation is the kernel's (`sitl.autopilot.kernel.pid_update`); `Pid` is a typed view of a
PID block of its state array (or of a block of its own).
"""

from __future__ import annotations

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.views import BlockView, bool_field, field


class Pid(BlockView):
    """Gains kp, ki, kd; integrator limit imax; output limit out_max; state integ, last_meas,
    primed (False: no derivative on the next update)."""

    FIELDS = ("kp", "ki", "kd", "imax", "out_max", "integ", "last_meas", "primed")
    SIZE = k.P_SIZE
    kp = field(k.P_KP)
    ki = field(k.P_KI)
    kd = field(k.P_KD)
    imax = field(k.P_IMAX)
    out_max = field(k.P_OUT)
    integ = field(k.P_INTEG)
    last_meas = field(k.P_LAST)
    primed = bool_field(k.P_PRIMED)

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        imax: float,
        out_max: float = float("inf"),
        *,
        s: np.ndarray | None = None,
        o: int = 0,
    ) -> None:
        super().__init__(s, o)
        self.kp, self.ki, self.kd, self.imax, self.out_max = kp, ki, kd, imax, out_max
        self.integ = self.last_meas = 0.0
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
        return k.pid_update(self.block, target, meas, dt, ff, hold_hi, hold_lo)  # type: ignore[no-any-return]
