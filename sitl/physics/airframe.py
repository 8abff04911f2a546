"""Frame geometry and the 4x12 effectiveness matrix (the paper's eqs. 8-11, corrected).

Rotors use the paper's numbering everywhere: rotor j (1..6) is the upper rotor on arm j and spins
clockwise seen from above; rotor j+6 is the lower rotor on the same arm and spins
counter-clockwise. Arm j sits at azimuth 30 deg + 60 deg (j-1), clockwise from the nose seen from
above, so arm 1 is front-right, arm 2 right, arm 3 rear-right, ... (paper-notes, "Layout").

The effectiveness matrix maps the 12 rotor thrusts T_i (N, each already including its coaxial
factor) to [U1 total thrust (N, upward), L roll (N m, +right wing down), M pitch (N m, +nose up),
N yaw (N m, +nose right)] in FRD body axes:

    L = -sum(y_i T_i)        (eq. 9:  l(-T2 - T8 + T5 + T11 + cos60 (-T1 - T7 - T3 - T9 + T4 + T10 + T6 + T12)))
    M = +sum(x_i T_i)        (eq. 10: l sin60 (T1 + T7 - T3 - T9 - T4 - T10 + T6 + T12))
    N = sum_i -s_i (Q_i/T_i) T_i,  s_i = +1 for CW (upper), -1 for CCW (lower)

The yaw row has the opposite sign to the paper's eq. 11 (U4 = kD/kT (sum T_CW - sum T_CCW)): in
NED a CW rotor's spin vector points down (+z), the air's drag on it reacts on the body as a
nose-left (negative) moment, so faster CCW (lower) rotors yaw the vehicle right (paper-notes
error 4; ArduPilot's YAW_FACTOR_CCW = +1 agrees). The ratio Q/T also differs between the two
rotors of a pair: k_D/k_T for the upper, (eta_Q k_D)/(eta_T k_T) for the lower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.params import Params

N_ROTORS = 12
N_ARMS = 6

#: ArduPilot dodeca-hexa (FRAME_CLASS 12) motor number of each paper rotor 1..12
#: (ardupilot.md: uppers (CW) are AP 2, 3, 6, 7, 10, 11; lowers (CCW) AP 1, 4, 5, 8, 9, 12).
ARDUPILOT_MOTOR_OF_ROTOR: tuple[int, ...] = (2, 3, 6, 7, 10, 11, 1, 4, 5, 8, 9, 12)


@dataclass(frozen=True, slots=True)
class RotorLayout:
    """Per-rotor geometry, index 0..11 = paper rotor 1..12.

    x_m, y_m, z_m: hub position from the CG in body FRD (m); spin: +1 CW seen from above (spin
    vector along +z, down), -1 CCW; arm: 1..6; upper: True for rotors 1-6.
    """

    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    z_m: tuple[float, ...]
    spin: tuple[int, ...]
    arm: tuple[int, ...]
    upper: tuple[bool, ...]


def arm_azimuth_rad(arm: int) -> float:
    """Azimuth of arm 1..6, clockwise from the nose seen from above (rad)."""
    return math.radians(30.0 + 60.0 * (arm - 1))


def rotor_layout(params: Params) -> RotorLayout:
    g = params.geometry
    xs, ys, zs, spin, arms, upper = [], [], [], [], [], []
    for i in range(N_ROTORS):
        arm = i % N_ARMS + 1
        is_upper = i < N_ARMS
        psi = arm_azimuth_rad(arm)
        xs.append(g.arm_length_m * math.cos(psi))
        ys.append(g.arm_length_m * math.sin(psi))
        zs.append(g.upper_rotor_z_m if is_upper else g.lower_rotor_z_m)
        spin.append(1 if is_upper else -1)
        arms.append(arm)
        upper.append(is_upper)
    return RotorLayout(tuple(xs), tuple(ys), tuple(zs), tuple(spin), tuple(arms), tuple(upper))


def torque_to_thrust_m(params: Params) -> tuple[float, ...]:
    """Q_i / T_i per rotor (m): k_D/k_T for uppers, (eta_Q k_D)/(eta_T k_T) for lowers."""
    r, c = params.rotor, params.coax
    upper = r.torque_coeff_nm_per_rad_s2 / r.thrust_coeff_n_per_rad_s2
    lower = upper * c.torque_factor / c.thrust_factor
    return tuple(upper if i < N_ARMS else lower for i in range(N_ROTORS))


def effectiveness_matrix(params: Params) -> np.ndarray:
    """4x12 matrix B with [U1, L, M, N] = B @ T for rotor thrusts T (N); see the module docstring."""
    lay = rotor_layout(params)
    ratio = torque_to_thrust_m(params)
    b = np.empty((4, N_ROTORS))
    for i in range(N_ROTORS):
        b[0, i] = 1.0
        b[1, i] = -lay.y_m[i]
        b[2, i] = lay.x_m[i]
        b[3, i] = -lay.spin[i] * ratio[i]
    return b


def effectiveness_with_stopped(
    params: Params, stopped: frozenset[int] | set[int] = frozenset()
) -> tuple[np.ndarray, list[float]]:
    """(B, k): the effectiveness matrix and each rotor's thrust per (rad/s)^2 with the rotors
    `stopped` (0-based) out: their columns zero (k kept), and a lower rotor whose upper rotor is
    stopped in clean air (the plant's wake fade: k = k_T, Q/T = k_D/k_T)."""
    b = effectiveness_matrix(params)
    lay = rotor_layout(params)
    k_t, k_d = params.rotor.thrust_coeff_n_per_rad_s2, params.rotor.torque_coeff_nm_per_rad_s2
    k = list(thrust_gain_per_speed2(params))
    for i in range(N_ARMS, N_ROTORS):
        if (i - N_ARMS) in stopped:  # the lower rotor is in free air now
            k[i] = k_t
            b[3, i] = -lay.spin[i] * k_d / k_t
    for i in stopped:
        b[:, i] = 0.0
    return b, k


def thrust_gain_per_speed2(params: Params) -> tuple[float, ...]:
    """Nominal thrust per (rad/s)^2 of each rotor (N s^2): k_T for uppers, eta_T k_T for lowers."""
    k_t = params.rotor.thrust_coeff_n_per_rad_s2
    return tuple(k_t if i < N_ARMS else params.coax.thrust_factor * k_t for i in range(N_ROTORS))
