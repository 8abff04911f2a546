"""Rotors and coaxial pairs: thrust and drag torque of each rotor, the lower rotor in the
upper's wake, ground effect, and the rotors' in-plane (H) drag.

- Rotor (eq. 6 and 9, corrected in airframe.md section 6): T = k_GE eta_T s (k_T w^2 - k_z w V_in),
  Q = eta_Q s k_D w^2, never a negative thrust; V_in = -hw is the hub's axial air speed
  (climbing: air from above). s is the thrust scale of a THRUST_LOSS failure: a damaged
  propeller loses thrust and drag torque alike.
- Coaxial pair (airframe.md 4.2): eta = 1 for an upper rotor; a lower rotor works in its upper
  rotor's wake with eta_T, eta_Q, fading to 1 as the upper slows below `wake_full_speed_ratio` of
  it: eta = 1 - (1 - eta_full) (w_u / (ratio w_l))^2.
- Ground effect (airframe.md 4.3, Cheeseman & Bennett 1955), per rotor from its own hub height z:
  k_GE = 1 / (1 - (R/4z)^2), at and below the knee its value there (the cap, or z/R = 0.5). It
  multiplies the thrust at the same speed and the same drag torque, i.e. at the same shaft
  power, as the formula states (T_IGE / T_OGE at constant power). The ground is the plane
  z_ned = gear_height (the landed CG is at z = 0): a hub's height is gear_h - z_cg - (R r_hub)_z.
- H drag: -k_h w_i (v_air + omega x r_i)_xy at each hub, linear in w_i, so the sums of w_i,
  x_i w_i, y_i w_i per rotor level (all uppers share one z, all lowers another, and every hub is
  one arm length R from the geometric centre's z axis) give its force and moment (`h_drag`).
  The hubs r_i are from the CG, which may sit d from the centre: then
  sum (x_i^2 + y_i^2) w_i = (R^2 - |d_xy|^2) sum w_i - 2 (d_x sum x_i w_i + d_y sum y_i w_i).
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.airframe import N_ROTORS
from sitl.physics.jit import hot, inner
from sitl.physics.layout import (
    C_CG,
    C_ETA_Q,
    C_ETA_T,
    C_GE_KNEE,
    C_GE_LOW,
    C_GEAR_H,
    C_KD,
    C_KH,
    C_KT,
    C_KZ,
    C_R2,
    C_R4,
    C_WAKE,
    C_ZL,
    C_ZU,
    X_POS,
    X_QUAT,
)
from sitl.rotations import dcm_of


@hot
def ge_ratio(h: float, r4_sq: float, knee: float, low: float) -> float:
    """T_IGE / T_OGE at hub height h (m): z^2 / (z^2 - (R/4)^2) (one division), held at `low` at
    and below `knee`; 1 at h = inf (out of ground effect: the hover trim's default height);
    r4_sq = (R/4)^2."""
    if h <= knee:
        return low
    if h == math.inf:
        return 1.0
    h *= h
    return h / (h - r4_sq)


@hot
def hub_height(g0_level: float, r20: float, r21: float, x: float, y: float) -> float:
    """A hub's height above the ground (m): g0_level = gear_h - z_cg - r22 z_hub, less the tilt's
    share r20 x + r21 y of (R r_hub)_z."""
    return g0_level - (r20 * x + r21 * y)


@hot
def rotor_constants(c: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """(k_T, k_D, k_z, eta_T, eta_Q, wake ratio) for `coax_pair`, read once an evaluation: the
    constants share the work array's memory, so the compiler cannot hoist their loads out of
    a loop that writes it."""
    return c[C_KT], c[C_KD], c[C_KZ], c[C_ETA_T], c[C_ETA_Q], c[C_WAKE]


@hot
def coax_pair(
    k: tuple[float, float, float, float, float, float],
    wu: float,
    wl: float,
    hw: float,
    geu: float,
    gel: float,
    su: float,
    sl: float,
) -> tuple[float, float, float, float]:
    """(T_upper, Q_upper, T_lower, Q_lower) (N, N m) of one arm's pair at speeds wu, wl (rad/s),
    hub axial air speed hw (m/s, down positive: V_in = -hw), ground-effect ratios geu, gel and
    thrust scales su, sl (module docstring); k from `rotor_constants`."""
    k_t, k_d, k_z, eta_t_l, eta_q_l, wake = k
    tu = wu * (k_t * wu + k_z * hw)
    qu = k_d * wu * wu
    tl = wl * (k_t * wl + k_z * hw)
    ql = k_d * wl * wl
    ref = wake * wl
    if wu >= ref:  # the lower rotor fully in the upper's wake
        tl *= eta_t_l
        ql *= eta_q_l
    else:
        s = (wu / ref) * (wu / ref)
        tl *= 1.0 - (1.0 - eta_t_l) * s
        ql *= 1.0 - (1.0 - eta_q_l) * s
    tu = 0.0 if tu < 0.0 else tu * geu * su
    tl = 0.0 if tl < 0.0 else tl * gel * sl
    return tu, qu * su, tl, ql * sl


@hot
def h_drag(
    c: np.ndarray,
    au: float,
    av: float,
    p: float,
    q: float,
    r: float,
    su: float,
    sl: float,
    sxu: float,
    sxl: float,
    syu: float,
    syl: float,
) -> tuple[float, float, float, float, float]:
    """(Fx, Fy, L, M, N) (N, N m, FRD) of the rotors' in-plane drag from the sums of the upper
    and lower speeds (su, sl) and of x and y times them; au, av the body-axis air speed (m/s).
    Per hub hx_i = -k_h w_i (au + q z_i - r y_i), hy_i = -k_h w_i (av + r x_i - p z_i), moments
    r_i x (hx_i, hy_i, 0)."""
    zu, zl = c[C_ZU], c[C_ZL]
    s_w = su + sl
    s_wx = sxu + sxl
    s_wy = syu + syl
    # sum of (x_i^2 + y_i^2) w_i; C_R2 = R^2 - |d|^2 (module docstring; d = 0: R^2 s_w)
    s_wrr = c[C_R2] * s_w - 2.0 * (c[C_CG] * s_wx + c[C_CG + 1] * s_wy)
    s_wz = zu * su + zl * sl
    s_wzz = zu * zu * su + zl * zl * sl
    s_wxz = zu * sxu + zl * sxl
    s_wyz = zu * syu + zl * syl
    k_h = c[C_KH]
    fx = -k_h * (au * s_w + q * s_wz - r * s_wy)
    fy = -k_h * (av * s_w + r * s_wx - p * s_wz)
    mx = k_h * (av * s_wz + r * s_wxz - p * s_wzz)
    my = -(k_h * (au * s_wz + q * s_wzz - r * s_wyz))
    mz = -(k_h * (av * s_wx - au * s_wy + r * s_wrr - p * s_wxz - q * s_wyz))
    return fx, fy, mx, my, mz


@inner
def hub_heights_into(x: np.ndarray, c: np.ndarray, hubs: np.ndarray, out: np.ndarray) -> None:
    """Each rotor hub's height above the ground (m, paper order) at state x into out;
    hubs holds each hub's x, y, z (FRD, m) row by row."""
    r = dcm_of(x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3])
    g0 = c[C_GEAR_H] - x[X_POS + 2]
    for i in range(N_ROTORS):
        out[i] = hub_height(g0 - r[8] * hubs[i, 2], r[6], r[7], hubs[i, 0], hubs[i, 1])


def ground_effect_ratio(height_m: float, c: np.ndarray) -> float:
    """`ge_ratio` of a hub `height_m` above the ground, with the constants of `c` (CONST)."""
    r4 = c[C_R4]
    return float(ge_ratio(float(height_m), r4 * r4, c[C_GE_KNEE], c[C_GE_LOW]))
