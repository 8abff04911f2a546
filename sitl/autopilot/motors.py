"""Motor-failure detection from ESC speed against command (the autopilot is not told).

The check runs in the kernel at every armed autopilot tick (`kernel.monitor_and_truth`, the
OP_PRE part of `kernel.step`; its docstring gives the rule): a rotor more than MOT_FAIL_ERR
below its command, not spinning up, for MOT_FAIL_TIME is found failed; the allocator then
commands it MOT_SPIN_MIN (the probe) and the monitor finds it healthy again once it holds that
command steady for MOT_FAIL_TIME. A stopped rotor at hover decelerates at about 200 rad/s^2, so
the detection delay is MOT_FAIL_TIME plus some tens of milliseconds (about 0.15 s; measured by
`dodeca-sitl failures`); a rotor that spins again is back in the allocation within about 0.5 s.

`MotorMonitor` is the typed view of the monitor's part of the kernel's state array: its
settings, its timers, and the rotors it has found failed (`failed`, 0-based).
"""

from __future__ import annotations

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.views import flag, scalar

N = k.N


class MotorMonitor:
    """The monitor over the kernel's state array `s` (fresh: no rotor failed, not primed)."""

    def __init__(self, s: np.ndarray, err_frac: float, hold_s: float) -> None:
        self._s = s
        for o in (k.S_MON_TIMER, k.S_MON_LAST, k.S_MON_FLAGS, k.S_MON_NEW):
            s[o : o + N] = 0.0
        s[k.S_MON_PRIMED] = 0.0
        self.err_frac, self.hold_s = err_frac, hold_s
        self.failed: set[int] = set()

    err_frac = scalar(k.S_MON_ERR, "MOT_FAIL_ERR: the shortfall, as a fraction of the command")
    hold_s = scalar(k.S_MON_HOLD, "MOT_FAIL_TIME (s)")
    primed = flag(k.S_MON_PRIMED)

    @property
    def timer(self) -> list[float]:
        """Per rotor: how long (s) its current condition has held."""
        return self._s[k.S_MON_TIMER : k.S_MON_TIMER + N].tolist()  # type: ignore[no-any-return]

    @property
    def last_w(self) -> list[float]:
        """Per rotor: the speed (rad/s) at the last check."""
        return self._s[k.S_MON_LAST : k.S_MON_LAST + N].tolist()  # type: ignore[no-any-return]

    @property
    def flags(self) -> list[float]:
        """Per rotor: 1.0 when found failed."""
        return self._s[k.S_MON_FLAGS : k.S_MON_FLAGS + N].tolist()  # type: ignore[no-any-return]

    def check(self, x: np.ndarray, active: bool = True) -> tuple[list[int], list[int]]:
        """Run one armed check on the plant state `x` (float64, the speeds at X_MOTOR) against
        the last commands in the state array (the truth is read too) and take its findings."""
        k.STEP(self._s, x, k.NO_ARR, k.NO_ARR, k.NO_COV, k.OP_PRE, True, active)  # (truth from x)
        return self.take_new()

    def take_new(self) -> tuple[list[int], list[int]]:
        """(The rotors (0-based) the last check found failed, those it found healthy again), in
        order; records them."""
        s = self._s
        new = [i for i in range(N) if s[k.S_MON_NEW + i] > 0.0]
        back = [i for i in range(N) if s[k.S_MON_NEW + i] < 0.0]
        s[k.S_MON_NEW : k.S_MON_NEW + N] = 0.0
        self.failed.update(new)
        self.failed.difference_update(back)
        return new, back

    def state(self) -> tuple[float, ...]:
        """Every float of the monitor's state (for the state digest)."""
        return (*self.timer, *self.last_w, *self.flags)
