"""Hover trim: the 12 rotor speeds (and motor voltages) at which the plant hangs still.

Thrust = m g and zero roll, pitch and yaw moments, level, in still air. The four wrench
equations are linear in the squared speeds u_i = w_i^2 (with the coaxial factors fixed), so the
trim is the minimum-norm u that meets them exactly, within 0 <= u <= w_max^2; failed rotors are
held at zero, and a lower rotor whose upper rotor has failed gets its isolated thrust back.
The trim is for a height (`alt_m` above the landed CG, i.e. the altitude the vehicle reports;
by default infinite: out of ground effect, the allocator's model): each rotor's thrust carries its
ground effect there (rotors.ge_ratio: +0.03 % at 10 m, +2.6 % for a lower rotor standing
on the gear). It is the plant's trim: with a CG offset the hubs are placed about the true CG
(`Model`), so the thrusts balance the moment m g x d that the offset adds.
`hover_wrench` evaluates the plant's own (compiled) dynamics at the trim, so tests can check it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from sitl.errors import SitlError
from sitl.params import Params
from sitl.physics.airframe import N_ARMS, N_ROTORS, rotor_layout
from sitl.physics.layout import DRIVE, N_STATE, X_MOTOR, X_POS, X_QUAT
from sitl.physics.model import Model, StepInputs


@dataclass(frozen=True, slots=True)
class Trim:
    speed_rad_s: tuple[float, ...]  # 12, paper order
    voltage_v: tuple[float, ...]  # motor terminal voltage holding each speed
    current_a: tuple[float, ...]
    alt_m: float = math.inf  # its height, -z_ned of the CG (m; 0: on the gear, inf: no ground)


def hover_trim(params: Params, failed: Iterable[int] = (), alt_m: float = math.inf) -> Trim:
    """Trim speeds for a level hover at `alt_m` (m above the landed CG height, >= 0; the default,
    infinity, is out of ground effect); `failed` holds paper rotor numbers (1..12) that give no
    thrust."""
    dead = {int(k) - 1 for k in failed}
    if any(not 0 <= k < N_ROTORS for k in dead):
        raise SitlError(f"failed rotors {sorted(k + 1 for k in dead)}: expected numbers 1..12")
    if not alt_m >= 0.0:  # (NaN fails too)
        raise SitlError(f"trim altitude {alt_m!r}: expected a height >= 0 m (or inf)")
    from sitl.physics import dynamics  # (compiled modules load at the first use, jitcache)

    model = Model.from_params(params)
    level = [0.0] * N_STATE
    level[X_QUAT] = 1.0
    level[X_POS + 2] = -float(alt_m)
    ground = [dynamics.ground_effect(h, model) for h in dynamics.rotor_heights_m(level, model)]
    lay = rotor_layout(params)  # (the spins; the hubs are the plant's, from the true CG)
    r, c = params.rotor, params.coax
    a = np.zeros((4, N_ROTORS))
    for i in range(N_ROTORS):
        if i in dead:
            continue
        lower = i >= N_ARMS
        wake = lower and (i - N_ARMS) not in dead
        kt = r.thrust_coeff_n_per_rad_s2 * (c.thrust_factor if wake else 1.0) * ground[i]
        kd = r.torque_coeff_nm_per_rad_s2 * (c.torque_factor if wake else 1.0)
        a[:, i] = (kt, -model.ry[i] * kt, model.rx[i] * kt, -lay.spin[i] * kd)
    b = np.array([params.vehicle.mass_kg * params.environment.gravity_m_s2, 0.0, 0.0, 0.0])
    alive = [i for i in range(N_ROTORS) if i not in dead]
    sub = a[:, alive]
    u_alive = sub.T @ np.linalg.solve(sub @ sub.T, b)
    umax = r.max_speed_rad_s**2
    if u_alive.min() < 0.0 or u_alive.max() > umax:
        from scipy.optimize import lsq_linear  # only for saturated trims: keeps start-up light

        res = lsq_linear(sub, b, bounds=(0.0, umax), tol=1e-14, max_iter=10_000)
        u_alive = res.x
        if np.max(np.abs(sub @ u_alive - b)) > 1e-6 * b[0]:
            raise SitlError(f"no hover trim with rotors {sorted(k + 1 for k in dead)} failed")
    u = np.zeros(N_ROTORS)
    u[alive] = u_alive
    speeds = [math.sqrt(max(0.0, v)) for v in u]
    m = params.motor
    volts, currents = [], []
    for i, w in enumerate(speeds):
        lower = i >= N_ARMS
        wake = lower and (i - N_ARMS) not in dead
        kd = r.torque_coeff_nm_per_rad_s2 * (c.torque_factor if wake else 1.0)
        cur = (kd * w * w + m.viscous_nm_s_per_rad * w) / m.torque_constant_nm_per_a
        currents.append(cur)
        volts.append(m.torque_constant_nm_per_a * w + m.resistance_ohm * cur)
    return Trim(tuple(speeds), tuple(volts), tuple(currents), float(alt_m))


def hover_wrench(params: Params, trim: Trim, bus_v: float = 100.0) -> tuple[float, ...]:
    """(thrust N, L, M, N N m, rotor accelerations...) of the plant's dynamics at the trim.

    Evaluated level at the trim's height, at rest, in still air, with the trim voltages
    applied: thrust is the sum of
    the rotor thrusts, the moments are the body moments about the CG (including the rotors' drive
    reaction), so a perfect trim gives (m g, 0, 0, 0) and zero rotor accelerations.
    """
    from sitl.physics import dynamics

    model = Model.from_params(params)
    x = [0.0] * N_STATE
    x[X_QUAT] = 1.0
    x[X_POS + 2] = -trim.alt_m
    x[X_MOTOR : X_MOTOR + N_ROTORS] = list(trim.speed_rad_s)
    u = StepInputs(trim.voltage_v, (DRIVE,) * N_ROTORS, (1.0,) * N_ROTORS, (0.0, 0.0, 0.0), bus_v)
    out = dynamics.outputs(x, u, model)
    d = dynamics.derivative(x, u, model)
    return (sum(out.thrust_n), *out.moment_frd_nm, *d[X_MOTOR : X_MOTOR + N_ROTORS])
