"""The rigid body (eq. 2, Newton-Euler in body axes) and its kinematics.

  m (v' + w x v) = F,   I w' + w x (I w + h_r z_b) + h_r' z_b = M
with the rotors' angular momentum h_r = J sum(s_i w_i) along z_b (gyroscopic and spin-up
reaction terms that the paper leaves out; the spin-up reaction enters M through the motors'
drive torques). F: gravity (eq. 12) as R^T g, thrust along -z_b (eq. 6 corrected), body drag
-1/2 rho CdA |v_a| v_a per axis (`body_drag`), rotor H drag. Wind enters through the
air-relative velocity v_a = v - R^T wind.
Kinematics: p_ned' = R(q) v, q' = 1/2 q (x) (0, w) (w-first quaternion, `sitl.rotations`).
"""

from __future__ import annotations

import numpy as np

from sitl.physics.jit import hot
from sitl.physics.layout import C_CDA, C_DIAG, C_G, C_I, C_IINV, C_MASS
from sitl.rotations import body_to_ned


@hot
def body_drag(c: np.ndarray, au: float, av: float, aw: float) -> tuple[float, float, float]:
    """Quadratic body drag (N, FRD) at the body-axis air speed (au, av, aw) (m/s)."""
    return (
        c[C_CDA] * abs(au) * au,
        c[C_CDA + 1] * abs(av) * av,
        c[C_CDA + 2] * abs(aw) * aw,
    )


@hot
def newton_euler(
    c: np.ndarray,
    fx: float,
    fy: float,
    fz: float,
    mx: float,
    my: float,
    mz: float,
    h_r: float,
    vu: float,
    vv: float,
    vw: float,
    p: float,
    q: float,
    r: float,
    r20: float,
    r21: float,
    r22: float,
) -> tuple[float, float, float, float, float, float]:
    """(u', v', w', p', q', r') of eq. 2: body force F (N, gravity excluded), moment M (N m)
    about the CG, rotor angular momentum h_r (N m s, along z_b), body velocity (m/s) and rates
    (rad/s); (r20, r21, r22) is the last row of R(q) (gravity's direction in body axes).
    v' = F/m + R^T g - w x v;  I w' = M - w x (I w + h_r z_b)."""
    mass = c[C_MASS]
    g = c[C_G]
    du = fx / mass + g * r20 - (q * vw - r * vv)
    dv = fy / mass + g * r21 - (r * vu - p * vw)
    dw = fz / mass + g * r22 - (p * vv - q * vu)
    if c[C_DIAG] != 0.0:  # no products of inertia: the same sums without their zero terms
        lx = c[C_I] * p
        ly = c[C_I + 4] * q
        lz = c[C_I + 8] * r + h_r
        tx = mx - (q * lz - r * ly)
        ty = my - (r * lx - p * lz)
        tz = mz - (p * ly - q * lx)
        dp = c[C_IINV] * tx
        dq = c[C_IINV + 4] * ty
        dr = c[C_IINV + 8] * tz
    else:
        lx = c[C_I] * p + c[C_I + 1] * q + c[C_I + 2] * r
        ly = c[C_I + 3] * p + c[C_I + 4] * q + c[C_I + 5] * r
        lz = c[C_I + 6] * p + c[C_I + 7] * q + c[C_I + 8] * r + h_r
        tx = mx - (q * lz - r * ly)
        ty = my - (r * lx - p * lz)
        tz = mz - (p * ly - q * lx)
        dp = c[C_IINV] * tx + c[C_IINV + 1] * ty + c[C_IINV + 2] * tz
        dq = c[C_IINV + 3] * tx + c[C_IINV + 4] * ty + c[C_IINV + 5] * tz
        dr = c[C_IINV + 6] * tx + c[C_IINV + 7] * ty + c[C_IINV + 8] * tz
    return du, dv, dw, dp, dq, dr


@hot
def kinematics_into(
    w: np.ndarray,
    oo: int,
    r: tuple[float, ...],
    vu: float,
    vv: float,
    vw: float,
    qw: float,
    qx: float,
    qy: float,
    qz: float,
    p: float,
    q: float,
    rr: float,
) -> None:
    """p_ned' = R v into w[oo:oo+3] and q' = 1/2 q (x) (0, w) into w[oo+6:oo+10]; r is R(q)
    row-major (`rotations.dcm_of`)."""
    w[oo + 0], w[oo + 1], w[oo + 2] = body_to_ned(r, vu, vv, vw)
    w[oo + 6] = 0.5 * (-qx * p - qy * q - qz * rr)
    w[oo + 7] = 0.5 * (qw * p + qy * rr - qz * q)
    w[oo + 8] = 0.5 * (qw * q - qx * rr + qz * p)
    w[oo + 9] = 0.5 * (qw * rr + qx * q - qy * p)
