"""Static hover margin: the least possible largest rotor utilisation for a hover with some rotors
stopped, as a linear program (scipy.optimize.linprog).

Utilisation of rotor i = T_i / T_max,i with the plant's own per-rotor limit
T_max,i = k_i w_max^2 (w_max = ROTOR max_speed_rad_s, where the plant clips the speed command):
k_i = k_T for an upper rotor, eta_T k_T for a lower rotor in its upper rotor's wake, and k_T for
a lower rotor whose upper rotor is stopped (the plant's wake fade: its factors go to 1 as the
upper stops). The torque of rotor i is -s_i (Q/T)_i T_i with (Q/T) = k_D / k_T (upper, or a lower
in clean air) or eta_Q k_D / (eta_T k_T) (a lower in the wake).

The program: minimise u subject to B T = [m g, 0, 0, 0] (thrust, roll, pitch, yaw moments;
without the yaw row when `yaw` is False), 0 <= T_i <= u T_max,i, stopped rotors T_i = 0.
A healthy vehicle needs u = 0.5 without yaw (the rotors give twice the weight) and, with yaw,
u = 0.515 (the lower rotors' Q/T is eta_Q/eta_T = 1.32 times the uppers', so the lowers carry
less: 6 (T_u + T_l) = m g with T_u = 1.32 T_l).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from sitl.params import Params
from sitl.physics.airframe import N_ROTORS, effectiveness_with_stopped


def plant_limits(params: Params, stopped: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
    """(B (4 x 12: thrust, roll, pitch, yaw per N of each rotor's thrust), T_max (N) per rotor)
    for the rotors `stopped` (0-based) at zero; the lower rotors of stopped uppers in clean air."""
    dead = frozenset(stopped)
    b, k = effectiveness_with_stopped(params, dead)
    w_max2 = params.rotor.max_speed_rad_s**2
    t_max = np.array([0.0 if i in dead else k[i] * w_max2 for i in range(N_ROTORS)])
    return b, t_max


def min_max_allocation(
    b: np.ndarray,
    t_max: np.ndarray,
    wrench: np.ndarray,
    t_min: np.ndarray | None = None,
) -> tuple[float, np.ndarray]:
    """(u, T): the least u with B T = wrench, t_min_i <= T_i <= u t_max_i (N; rows of B as
    given; rotors with t_max_i = 0 are left out; t_min 0 unless given). u = inf when no such T
    meets the wrench."""
    from scipy.optimize import linprog

    alive = [i for i in range(len(t_max)) if t_max[i] > 0.0]
    lo = [0.0 if t_min is None else float(t_min[i]) for i in alive]
    n = len(alive)
    # variables: T (alive rotors), then u
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    a_ub = np.zeros((n, n + 1))
    for j, i in enumerate(alive):
        a_ub[j, j] = 1.0
        a_ub[j, -1] = -t_max[i]
    a_eq = np.hstack((b[:, alive], np.zeros((b.shape[0], 1))))
    res = linprog(
        cost,
        A_ub=a_ub,
        b_ub=np.zeros(n),
        A_eq=a_eq,
        b_eq=wrench,
        bounds=[(v, None) for v in lo] + [(0.0, None)],
        method="highs",
    )
    t = np.zeros(len(t_max))
    if res.status != 0:
        return math.inf, t
    t[alive] = res.x[:n]
    return float(res.x[-1]), t


def min_yaw_allocation(
    b: np.ndarray, t_cap: np.ndarray, thrust_n: float, t_min: np.ndarray
) -> np.ndarray | None:
    """The rotor thrusts T (N) with the smallest |yaw moment| (row 3 of B) that give `thrust_n`
    with zero roll and pitch moments within t_min_i <= T_i <= t_cap_i (rotors with t_cap_i = 0
    left out), or None when there are none."""
    from scipy.optimize import linprog

    alive = [i for i in range(len(t_cap)) if t_cap[i] > 0.0]
    n = len(alive)
    # variables: T (alive rotors), then y >= |yaw moment|
    cost = np.zeros(n + 1)
    cost[-1] = 1.0
    yaw = b[3, alive]
    a_ub = np.vstack((np.append(yaw, -1.0), np.append(-yaw, -1.0)))
    a_eq = np.hstack((b[:3, alive], np.zeros((3, 1))))
    res = linprog(
        cost,
        A_ub=a_ub,
        b_ub=np.zeros(2),
        A_eq=a_eq,
        b_eq=np.array([thrust_n, 0.0, 0.0]),
        bounds=[(float(t_min[i]), float(t_cap[i])) for i in alive] + [(0.0, None)],
        method="highs",
    )
    if res.status != 0:
        return None
    t = np.zeros(len(t_cap))
    t[alive] = res.x[:n]
    return t


def hover_margin(params: Params, stopped: Iterable[int], yaw: bool = True) -> float:
    """The least largest rotor utilisation (thrust / the rotor's plant maximum) that holds a
    hover at the airframe's mass with the rotors `stopped` (0-based) at zero: with zero yaw
    moment when `yaw`, else with the yaw moment free. Above 1: hover is impossible."""
    b, t_max = plant_limits(params, stopped)
    w = params.vehicle.mass_kg * params.environment.gravity_m_s2
    rows = 4 if yaw else 3
    u, _ = min_max_allocation(b[:rows], t_max, np.array([w, 0.0, 0.0, 0.0][:rows]))
    return u
