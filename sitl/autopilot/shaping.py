"""Setpoint shaping: ArduPilot's square-root controller and kinematic references that follow a
target with limited speed and acceleration and never overshoot it.

sqrt_controller(err, p, a, dt): the speed that closes `err` (linear, p err, near zero;
sqrt(2 a |err|) beyond, so that decelerating at `a` ends exactly at the target), never more than
err / dt. The computation is the kernel's (sitl.autopilot.kernel); `Reference1` and `Reference2`
are typed views of a reference block of its state array.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.views import BlockView, field

#: the closing speed for an error (units/s): kernel.sqrt_controller(err, p, accel, dt)
sqrt_controller = k.sqrt_controller


class Reference1(BlockView):
    """A shaped 1-D setpoint: position `x`, rate `v` and acceleration `a` (for feed-forward),
    with its gain `p` (1/s), acceleration limit `accel` and rate limits `vmax_up` (on +v) and
    `vmax_dn` (on -v)."""

    FIELDS = ("x", "v", "a", "p", "accel", "vmax_up", "vmax_dn")
    SIZE = k.R1_SIZE
    x = field(k.R1_X)
    v = field(k.R1_V)
    a = field(k.R1_A)
    p = field(k.R1_P)
    accel = field(k.R1_ACCEL)
    vmax_up = field(k.R1_VUP)
    vmax_dn = field(k.R1_VDN)

    def __init__(
        self,
        p: float,
        accel: float,
        vmax_up: float = math.inf,
        vmax_dn: float = math.inf,
        *,
        s: np.ndarray | None = None,
        o: int = 0,
    ) -> None:
        super().__init__(s, o)
        self.x = self.v = self.a = 0.0
        self.p, self.accel, self.vmax_up, self.vmax_dn = p, accel, vmax_up, vmax_dn

    def reset(self, x: float, v: float = 0.0) -> None:
        self.x, self.v, self.a = x, v, 0.0

    def update(self, target: float, dt: float, v_ff: float = 0.0) -> None:
        """Move towards `target` (with a target rate `v_ff`, e.g. a pilot's rate command)."""
        k.ref1_update(self.block, target, dt, v_ff)


class Reference2(BlockView):
    """A shaped horizontal setpoint (north, east; m, m/s, m/s^2): speed, acceleration and jerk
    limited as vectors (kernel.ref2_update)."""

    FIELDS = ("n", "e", "vn", "ve", "an", "ae", "p", "accel", "speed", "jerk", "kv")
    SIZE = k.R2_SIZE
    n = field(k.R2_N)
    e = field(k.R2_E)
    vn = field(k.R2_VN)
    ve = field(k.R2_VE)
    an = field(k.R2_AN)
    ae = field(k.R2_AE)
    p = field(k.R2_P)
    accel = field(k.R2_ACCEL)
    speed = field(k.R2_SPEED)
    jerk = field(k.R2_JERK)
    kv = field(k.R2_KV)

    def __init__(
        self,
        p: float,
        accel: float,
        speed: float,
        jerk: float = 5.0,
        kv: float = 3.0,
        *,
        s: np.ndarray | None = None,
        o: int = 0,
    ) -> None:
        super().__init__(s, o)
        self.reset(0.0, 0.0)
        self.p, self.accel, self.speed, self.jerk, self.kv = p, accel, speed, jerk, kv

    def reset(self, n: float, e: float, vn: float = 0.0, ve: float = 0.0) -> None:
        self.n, self.e, self.vn, self.ve, self.an, self.ae = n, e, vn, ve, 0.0, 0.0

    def update(
        self, tn: float | None, te: float | None, dt: float, vn_ff: float = 0.0, ve_ff: float = 0.0
    ) -> None:
        """Towards the target (tn, te), or at the velocity (vn_ff, ve_ff) with no target (None)."""
        has_t = tn is not None and te is not None
        k.ref2_update(self.block, has_t, tn or 0.0, te or 0.0, dt, vn_ff, ve_ff)
