"""Setpoint shaping: ArduPilot's square-root controller and a kinematic reference that follows a
target with limited speed and acceleration and never overshoots it.

sqrt_controller(err, p, a): the speed that closes `err` (linear, p err, near zero; sqrt(2 a |err|)
beyond, so that decelerating at `a` ends exactly at the target).
"""

from __future__ import annotations

import math


def sqrt_controller(err: float, p: float, accel: float, dt: float) -> float:
    """Closing speed for an error (units/s); never more than err/dt (no overshoot in one step)."""
    if accel <= 0.0:
        v = p * err
    elif p <= 0.0:
        v = math.copysign(math.sqrt(2.0 * accel * abs(err)), err)
    else:
        lin = accel / (p * p)
        if err > lin:
            v = math.sqrt(2.0 * accel * (err - 0.5 * lin))
        elif err < -lin:
            v = -math.sqrt(2.0 * accel * (-err - 0.5 * lin))
        else:
            v = p * err
    lim = abs(err) / dt
    return lim if v > lim else (-lim if v < -lim else v)


class Reference1:
    """A shaped 1-D setpoint: position `x`, rate `v` and acceleration `a` (for feed-forward)."""

    __slots__ = ("x", "v", "a", "p", "accel", "vmax_up", "vmax_dn")

    def __init__(
        self, p: float, accel: float, vmax_up: float = math.inf, vmax_dn: float = math.inf
    ) -> None:
        self.x = 0.0
        self.v = 0.0
        self.a = 0.0
        self.p = p
        self.accel = accel
        self.vmax_up = vmax_up  # limit on +v
        self.vmax_dn = vmax_dn  # limit on -v

    def reset(self, x: float, v: float = 0.0) -> None:
        self.x, self.v, self.a = x, v, 0.0

    def update(self, target: float, dt: float, v_ff: float = 0.0) -> None:
        """Move towards `target` (with a target rate `v_ff`, e.g. a pilot's rate command)."""
        vd = v_ff + sqrt_controller(target - self.x, self.p, self.accel, dt)
        if vd > self.vmax_up:
            vd = self.vmax_up
        elif vd < -self.vmax_dn:
            vd = -self.vmax_dn
        dv_max = self.accel * dt
        dv = vd - self.v
        if dv > dv_max:
            dv = dv_max
        elif dv < -dv_max:
            dv = -dv_max
        self.a = dv / dt
        self.v += dv
        self.x += self.v * dt


class Reference2:
    """A shaped horizontal setpoint (north, east): speed, acceleration and jerk limited as vectors.

    The acceleration follows `kv` x the velocity shortfall (a first-order velocity response,
    time constant 1/kv) within `accel`, and changes at most `jerk` per second, so that the lean
    angle it becomes can be flown (ArduCopter limits the jerk the same way: PSC_JERK_XY).
    """

    __slots__ = ("n", "e", "vn", "ve", "an", "ae", "p", "accel", "speed", "jerk", "kv")

    def __init__(
        self, p: float, accel: float, speed: float, jerk: float = 5.0, kv: float = 3.0
    ) -> None:
        self.n = self.e = self.vn = self.ve = self.an = self.ae = 0.0
        self.p, self.accel, self.speed, self.jerk, self.kv = p, accel, speed, jerk, kv

    def reset(self, n: float, e: float, vn: float = 0.0, ve: float = 0.0) -> None:
        self.n, self.e, self.vn, self.ve, self.an, self.ae = n, e, vn, ve, 0.0, 0.0

    def update(
        self, tn: float | None, te: float | None, dt: float, vn_ff: float = 0.0, ve_ff: float = 0.0
    ) -> None:
        """Towards the target (tn, te), or at the velocity (vn_ff, ve_ff) with no target (None)."""
        if tn is not None and te is not None:
            en, ee = tn - self.n, te - self.e
            dist = math.hypot(en, ee)
            # decelerate early enough for the jerk-limited acceleration to follow
            s = sqrt_controller(dist, self.p, 0.5 * self.accel, dt) if dist > 1e-9 else 0.0
            vdn = vn_ff + (s * en / dist if dist > 1e-9 else 0.0)
            vde = ve_ff + (s * ee / dist if dist > 1e-9 else 0.0)
        else:
            vdn, vde = vn_ff, ve_ff
        sp = math.hypot(vdn, vde)
        if sp > self.speed:
            vdn *= self.speed / sp
            vde *= self.speed / sp
        kv = self.kv
        adn, ade = kv * (vdn - self.vn), kv * (vde - self.ve)
        a = math.hypot(adn, ade)
        if a > self.accel:
            adn *= self.accel / a
            ade *= self.accel / a
        jn, je = adn - self.an, ade - self.ae
        j = math.hypot(jn, je)
        jmax = self.jerk * dt
        if j > jmax:
            jn *= jmax / j
            je *= jmax / j
        self.an += jn
        self.ae += je
        self.vn += self.an * dt
        self.ve += self.ae * dt
        self.n += self.vn * dt
        self.e += self.ve * dt
