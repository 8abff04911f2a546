"""ESC speed loop: a discrete PID of the paper's eq. 26 form, one per rotor, at the physics rate.

V = Kp e + Ki integral(e) dt - Kd dw/dt, e = w_cmd - w (derivative on measurement, so a speed
step does not kick the voltage). The ESC limits its current by limiting its voltage to
K w +- R I_lim (it knows the speed it commutates at), and to [0, V_bus]; the integrator stops
while the output is held at a limit in the direction of the error (conditional integration), so
a current-limited spin-up does not wind it up.
"""

from __future__ import annotations

from sitl.params import EscGains, MotorParams


class EscBank:
    """The 12 speed controllers. Their state is the integrators and the last measured speeds."""

    __slots__ = ("kp", "ki", "kd", "dt_s", "integ", "last_w", "k_v_s", "ri_lim_v")

    def __init__(self, gains: EscGains, dt_s: float, motor: MotorParams, n: int = 12) -> None:
        self.k_v_s = motor.torque_constant_nm_per_a
        self.ri_lim_v = motor.resistance_ohm * motor.current_limit_a
        self.kp = gains.kp_v_per_rad_s
        self.ki = gains.ki_v_per_rad
        self.kd = gains.kd_v_s_per_rad
        self.dt_s = dt_s
        self.integ = [0.0] * n
        self.last_w = [0.0] * n

    def preset(self, speeds_rad_s: list[float], volts: list[float]) -> None:
        """Start in steady state: each loop outputs `volts` at `speeds_rad_s` with zero error."""
        self.last_w = list(speeds_rad_s)
        self.integ = [v / self.ki if self.ki > 0 else 0.0 for v in volts]

    def update(
        self, cmd_rad_s: list[float] | tuple[float, ...], w_rad_s: list[float], bus_v: float
    ) -> list[float]:
        """The 12 output voltages for commanded speeds `cmd_rad_s` at measured speeds `w_rad_s`."""
        kp, ki, kd_dt, dt = self.kp, self.ki, self.kd / self.dt_s, self.dt_s
        k, ri = self.k_v_s, self.ri_lim_v
        integ = self.integ
        out = [0.0] * len(integ)
        i = 0  # (a counter and stores: cheaper than enumerate and appends)
        for c, w, w_prev, acc in zip(cmd_rad_s, w_rad_s, self.last_w, integ, strict=True):
            e = c - w
            v = kp * e + ki * acc - kd_dt * (w - w_prev)
            kw = k * w
            hi = kw + ri
            if hi > bus_v:
                hi = bus_v
            if v > hi:
                v = hi
                if e < 0.0:
                    integ[i] = acc + e * dt
            else:
                lo = kw - ri
                if v < lo or v < 0.0:
                    v = lo if lo > 0.0 else 0.0
                    if e > 0.0:
                        integ[i] = acc + e * dt
                else:
                    integ[i] = acc + e * dt
            out[i] = v
            i += 1
        self.last_w = list(w_rad_s)
        return out

    def state(self) -> tuple[float, ...]:
        return (*self.integ, *self.last_w)
