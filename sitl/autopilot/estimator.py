"""The estimator's compiled core: an error-state extended Kalman filter (Sola, "Quaternion
kinematics for the error-state Kalman filter", 2017, sections 5 and 7.2: global attitude error)
predicting on one IMU sample per autopilot tick. docs/estimator.md has the equations.

Nominal state (est array, `estimator_layout.EST`): q (w first, FRD -> NED), v and p (NED, p from
home), gyro bias bg and accelerometer bias ba (FRD), baro offset b. Error state (16, the
covariance's order): dtheta (NED: q_true = Exp(dtheta) * q), dv, dp, dbg, dba, db.

Per tick `predict` integrates the nominal state (the delta angle and delta velocity of the tick,
bias-corrected; the delta velocity rotated to the tick's mid attitude) and accumulates the
sums the covariance needs; every `cov_every` ticks `_cov_predict` propagates P = F P F^T + Q over
the accumulated time with F's blocks written out (no dense products). The fusions
(`estimator_fuse`) are scalar and sequential (`fuse1`), accumulate their correction in the
state array's `dx` and `inject` it into the nominal state once per measurement group.

Nothing here allocates: every function works in `est` and `cov`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sitl.autopilot.estimator_layout import (
    D_AB,
    D_ATT,
    D_BARO,
    D_GB,
    D_POS,
    D_VEL,
    D_WIND,
    E_AB,
    E_ACC,
    E_ACC_DT,
    E_ACC_DV,
    E_ACC_N,
    E_ACC_R,
    E_ALIGN,
    E_BARO,
    E_BARO_INIT,
    E_DRAG_ACC,
    E_DX,
    E_GB,
    E_H,
    E_HEALTH,
    E_IN_DRAG,
    E_MAG_NORM,
    E_MAG_REF,
    E_N_DRAG,
    E_PHT,
    E_POS,
    E_QUAT,
    E_R_DRAG,
    E_RATES,
    E_RATES_LPF,
    E_RING,
    E_STATUS,
    E_T_LAST,
    E_TICK,
    E_VEL,
    E_WIND,
    GRAVITY_M_S2,
    H_ALIGNED,
    H_BARO_TIMEOUT,
    H_CONST_POS,
    H_DEAD_RECKONING,
    H_GNSS_AIDING,
    H_GNSS_HEIGHT,
    H_GNSS_POS_REJECTED,
    H_MAG_TIMEOUT,
    H_RNG_IN_USE,
    K_ALIGN_N,
    K_BDRAG,
    K_CONST_EVERY,
    K_COV_EVERY,
    K_DECL,
    K_DRAG_EVERY,
    K_DRAG_HMIN,
    K_DT,
    K_G_DRAG,
    K_HGT_GNSS,
    K_HGT_LIM2,
    K_IMU_POS,
    K_LPF_A,
    K_MCOEF,
    K_P0_AB,
    K_P0_GB,
    K_P0_GB_CAL,
    K_P0_LEVEL,
    K_P0_POS,
    K_P0_TILT,
    K_P0_VEL,
    K_P0_WIND,
    K_P0_YAW,
    K_POS_LIM2,
    K_Q_WIND,
    K_QA,
    K_QAB,
    K_QBARO,
    K_QG,
    K_QGB,
    K_R_BARO,
    K_R_CONST,
    K_R_DRAG,
    K_T_BARO,
    K_T_DRAG_FAIL,
    K_T_DRAG_USED,
    K_T_GNSS,
    K_T_HGT_RESET,
    K_T_MAG,
    K_T_POS_LOST,
    K_T_POS_LOST_VEL,
    K_T_RNG,
    K_TILT_LIM2,
    K_VEL_LIM2,
    N_ERR,
    RING,
    ST_ATTITUDE,
    ST_CONST_POS_MODE,
    ST_GPS_GLITCHING,
    ST_POS_HORIZ_ABS,
    ST_POS_HORIZ_REL,
    ST_POS_VERT_ABS,
    ST_POS_VERT_AGL,
    ST_PRED_POS_HORIZ_ABS,
    ST_PRED_POS_HORIZ_REL,
    ST_UNINITIALIZED,
    ST_VELOCITY_HORIZ,
    ST_VELOCITY_VERT,
    T_BARO_SEEN,
    T_DRAG_OK,
    T_GNSS_SEEN,
    T_HGT_OK,
    T_MAG_OK,
    T_RNG_OK,
)
from sitl.physics.jit import ARR, F64, hot, inner, jit
from sitl.rotations import body_to_ned, dcm_of, euler_of, quat_of_euler

MAT = numba.float64[:, ::1]  # the 16 x 16 covariance
_MAX_BOOT_GYRO = 0.05  # rad/s: a larger mean rate at alignment is motion, not a bias
# the largest variance of each error block: attitude (rad^2), velocity, position, gyro bias,
# accelerometer bias, baro offset, wind (EKF3's WIND_VEL_VARIANCE_MAX)
_VAR_CAP = (0.5, 1.0e4, 1.0e8, 0.01, 4.0, 1.0e4, 400.0)


@hot
def has(est: np.ndarray, bit: int) -> bool:
    """Whether the health bit `bit` (H_*) is set."""
    return (int(est[E_HEALTH]) & bit) != 0


@hot
def set_bit(est: np.ndarray, bit: int, on: bool) -> None:
    """Set (on) or clear the health bit `bit`."""
    h = int(est[E_HEALTH])
    est[E_HEALTH] = float(h | bit) if on else float(h & ~bit)


@hot
def since(est: np.ndarray, timer: int) -> float:
    """Ticks since the timer `timer` (T_*) last fired."""
    return est[E_TICK] - est[E_T_LAST + timer]


@inner
def lag_sum(est: np.ndarray, lag: int, k: int) -> float:
    """Sum over the last `lag` ticks of the ring's increment `k` (0-2: position NED, 3-5:
    velocity NED): the nominal state now minus this sum is the state `lag` ticks ago."""
    n = int(est[E_TICK])
    if lag > n:
        lag = n
    s = 0.0
    for j in range(lag):
        s += est[E_RING + 6 * ((n - j) % RING) + k]
    return s


@inner
def fuse1(
    est: np.ndarray, cov: np.ndarray, ia: int, ha: float, ib: int, hb: float, nu: float, r: float
) -> None:
    """One scalar measurement with H = ha e_ia + hb e_ib (hb = 0: one element), innovation
    `nu` against the nominal state, noise variance `r`: the Kalman update of P, its correction
    added to `dx` (the innovation is first corrected by the group's earlier corrections)."""
    for i in range(N_ERR):
        est[E_PHT + i] = ha * cov[i, ia] + hb * cov[i, ib]
    s = ha * est[E_PHT + ia] + hb * est[E_PHT + ib] + r
    if not s > 0.0:
        return
    nu = nu - ha * est[E_DX + ia] - hb * est[E_DX + ib]
    inv = 1.0 / s
    for i in range(N_ERR):
        k = est[E_PHT + i] * inv
        est[E_DX + i] += k * nu
        for j in range(N_ERR):
            cov[i, j] -= k * est[E_PHT + j]
    for i in range(N_ERR):  # rounding must not leave a negative variance
        if cov[i, i] < 1e-14:
            cov[i, i] = 1e-14


@inner
def fuse_att(
    est: np.ndarray, cov: np.ndarray, h0: float, h1: float, h2: float, nu: float, r: float
) -> float:
    """`fuse1` for a measurement of the attitude error alone, H = (h0, h1, h2) on dtheta;
    returns its innovation variance S (the caller has gated it with the same S)."""
    for i in range(N_ERR):
        est[E_PHT + i] = h0 * cov[i, D_ATT] + h1 * cov[i, D_ATT + 1] + h2 * cov[i, D_ATT + 2]
    s = h0 * est[E_PHT + D_ATT] + h1 * est[E_PHT + D_ATT + 1] + h2 * est[E_PHT + D_ATT + 2] + r
    if not s > 0.0:
        return s
    dx = E_DX + D_ATT
    nu = nu - h0 * est[dx] - h1 * est[dx + 1] - h2 * est[dx + 2]
    inv = 1.0 / s
    for i in range(N_ERR):
        k = est[E_PHT + i] * inv
        est[E_DX + i] += k * nu
        for j in range(N_ERR):
            cov[i, j] -= k * est[E_PHT + j]
    for i in range(N_ERR):
        if cov[i, i] < 1e-14:
            cov[i, i] = 1e-14
    return s


@inner
def inject(est: np.ndarray) -> None:
    """Add the accumulated error-state correction `dx` to the nominal state and clear it: the
    attitude by q <- Exp(dtheta) * q (global error), the rest by addition."""
    hx, hy, hz = 0.5 * est[E_DX + D_ATT], 0.5 * est[E_DX + D_ATT + 1], 0.5 * est[E_DX + D_ATT + 2]
    qw, qx, qy, qz = est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3]
    w = qw - hx * qx - hy * qy - hz * qz
    x = qx + qw * hx + (hy * qz - hz * qy)
    y = qy + qw * hy + (hz * qx - hx * qz)
    z = qz + qw * hz + (hx * qy - hy * qx)
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3] = w * n, x * n, y * n, z * n
    for i in range(3):
        est[E_VEL + i] += est[E_DX + D_VEL + i]
        est[E_POS + i] += est[E_DX + D_POS + i]
        est[E_GB + i] += est[E_DX + D_GB + i]
        est[E_AB + i] += est[E_DX + D_AB + i]
    est[E_BARO] += est[E_DX + D_BARO]
    est[E_WIND] += est[E_DX + D_WIND]
    est[E_WIND + 1] += est[E_DX + D_WIND + 1]
    for i in range(N_ERR):
        est[E_DX + i] = 0.0


@inner
def reset_block(cov: np.ndarray, at: int, size: int, var: float) -> None:
    """Forget the correlations of the error elements at..at+size-1 and set their variance (a
    reset of those states to a measurement)."""
    for i in range(at, at + size):
        for j in range(N_ERR):
            cov[i, j] = 0.0
            cov[j, i] = 0.0
        cov[i, i] = var


@inner
def status(est: np.ndarray, cov: np.ndarray) -> None:
    """Refresh the timeout health bits and the EKF_STATUS_FLAGS (docs/estimator.md, "Flags")."""
    if not has(est, H_ALIGNED):
        est[E_STATUS] = float(ST_UNINITIALIZED)
        return
    aiding = has(est, H_GNSS_AIDING)
    set_bit(est, H_DEAD_RECKONING, aiding and since(est, T_GNSS_SEEN) > est[K_T_GNSS])
    set_bit(est, H_MAG_TIMEOUT, since(est, T_MAG_OK) > est[K_T_MAG])
    baro_lost = since(est, T_BARO_SEEN) > est[K_T_BARO]
    set_bit(est, H_BARO_TIMEOUT, baro_lost)
    set_bit(est, H_GNSS_HEIGHT, est[K_HGT_GNSS] > 0.5 or baro_lost)
    rng = since(est, T_RNG_OK) <= est[K_T_RNG]
    set_bit(est, H_RNG_IN_USE, rng)
    st = 0
    if cov[D_ATT, D_ATT] + cov[D_ATT + 1, D_ATT + 1] < est[K_TILT_LIM2]:
        st |= ST_ATTITUDE
    vel_h = cov[D_VEL, D_VEL] + cov[D_VEL + 1, D_VEL + 1] < est[K_VEL_LIM2]
    if vel_h and (aiding or has(est, H_CONST_POS)):
        st |= ST_VELOCITY_HORIZ
    if cov[D_VEL + 2, D_VEL + 2] < est[K_VEL_LIM2] and since(est, T_HGT_OK) <= est[K_T_HGT_RESET]:
        st |= ST_VELOCITY_VERT
    # EKF3's posAidLossCritical: 10 s without a GNSS position while the drag aids the velocity,
    # else 7 s; then only the relative position while the drag has not timed out (doingWindRelNav)
    drag = since(est, T_DRAG_OK)
    t_lost = est[K_T_POS_LOST_VEL] if drag <= est[K_T_DRAG_USED] else est[K_T_POS_LOST]
    lost = has(est, H_DEAD_RECKONING) and since(est, T_GNSS_SEEN) > t_lost
    if aiding and cov[D_POS, D_POS] + cov[D_POS + 1, D_POS + 1] < est[K_POS_LIM2]:
        if not lost:
            st |= ST_POS_HORIZ_ABS | ST_PRED_POS_HORIZ_ABS
        if not lost or drag <= est[K_T_DRAG_FAIL]:
            st |= ST_POS_HORIZ_REL | ST_PRED_POS_HORIZ_REL
    if cov[D_POS + 2, D_POS + 2] < est[K_HGT_LIM2] and since(est, T_HGT_OK) <= est[K_T_HGT_RESET]:
        st |= ST_POS_VERT_ABS | ST_POS_VERT_AGL  # flat ground at home height assumed
    elif rng:
        st |= ST_POS_VERT_AGL
    if has(est, H_CONST_POS):
        st |= ST_CONST_POS_MODE
    if has(est, H_GNSS_POS_REJECTED) and not has(est, H_DEAD_RECKONING):
        st |= ST_GPS_GLITCHING
    est[E_STATUS] = float(st)


@inner
def _align(est: np.ndarray, cov: np.ndarray) -> None:
    """Initial attitude: level from the mean specific force of the first samples, heading from
    the last magnetometer sample; gyro bias from the mean rate when that is small (the vehicle
    at rest, as ArduPilot's boot gyro calibration assumes); v = 0, p = 0 (home)."""
    n = est[E_ALIGN]
    dt = est[K_DT]
    fx, fy, fz = est[E_ALIGN + 1] / n / dt, est[E_ALIGN + 2] / n / dt, est[E_ALIGN + 3] / n / dt
    # On a level pad (tilt sigma s_l) the horizontal specific force f_h = g tilt + b_h is
    # shared by the priors: the bias takes p_ab / (p_ab + g^2 s_l^2) of it, the rest is tilt;
    # an f_h beyond 3 bias sigmas is a slope, not a bias (no pad: levelled on f alone)
    pab = est[K_P0_AB]
    g = GRAVITY_M_S2
    pl = est[K_P0_LEVEL]
    pad = pl > 0.0 and fx * fx + fy * fy < 9.0 * pab
    kb = pab / (pab + g * g * pl) if pad else 0.0
    bx, by = kb * fx, kb * fy
    fx -= bx
    fy -= by
    roll = math.atan2(-fy, -fz)
    pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
    q0 = quat_of_euler(roll, pitch, 0.0)
    r = dcm_of(q0[0], q0[1], q0[2], q0[3])
    mx, my, mz = est[E_MAG_REF], est[E_MAG_REF + 1], est[E_MAG_REF + 2]
    mn, me, _ = body_to_ned(r, mx, my, mz)
    yaw = est[K_DECL] - math.atan2(me, mn)
    q = quat_of_euler(roll, pitch, yaw)
    for i in range(4):
        est[E_QUAT + i] = q[i]
    gx, gy, gz = est[E_ALIGN + 4] / n / dt, est[E_ALIGN + 5] / n / dt, est[E_ALIGN + 6] / n / dt
    boot_cal = math.sqrt(gx * gx + gy * gy + gz * gz) < _MAX_BOOT_GYRO
    for i in range(3):
        est[E_VEL + i] = 0.0
        est[E_POS + i] = 0.0
        est[E_AB + i] = bx if i == 0 else (by if i == 1 else 0.0)
        est[E_GB + i] = est[E_ALIGN + 4 + i] / n / dt if boot_cal else 0.0
    est[E_MAG_NORM] = math.sqrt(mx * mx + my * my + mz * mz)
    for i in range(N_ERR):
        for j in range(N_ERR):
            cov[i, j] = 0.0
    # The levelling error is the accelerometer bias seen in NED: dtheta_n = (R dba)_e / g,
    # dtheta_e = -(R dba)_n / g, and the magnetic heading taken at that tilt carries it on:
    # dtheta_d = (B_d / B_h^2)(B_n dtheta_n + B_e dtheta_e) (B the field in NED). So the initial
    # covariance is P = M P_ba M^T + (independent tilt and heading parts), with the
    # correlations P_theta,ba = M P_ba that let the first yaw turn separate tilt from bias.
    r = dcm_of(q[0], q[1], q[2], q[3])
    bn, be, bd = body_to_ned(r, mx, my, mz)
    bh2 = bn * bn + be * be
    cn, ce = (bd * bn / bh2, bd * be / bh2) if bh2 > 0.0 else (0.0, 0.0)
    # the level prior leaves the body-horizontal biases the variance p_ab (1 - kb)
    pab_h = pab * (1.0 - kb)
    for k in range(3):
        pk = pab_h if k < 2 else pab
        m0 = r[3 + k] / g  # d dtheta_n / d dba_k
        m1 = -r[k] / g  # d dtheta_e / d dba_k
        m2 = cn * m0 + ce * m1
        cov[D_ATT, D_AB + k] = cov[D_AB + k, D_ATT] = pk * m0
        cov[D_ATT + 1, D_AB + k] = cov[D_AB + k, D_ATT + 1] = pk * m1
        cov[D_ATT + 2, D_AB + k] = cov[D_AB + k, D_ATT + 2] = pk * m2
    for i in range(3):
        for j in range(3):
            sij = 0.0
            for k in range(3):
                pk = pab_h if k < 2 else pab
                sij += cov[D_ATT + i, D_AB + k] * cov[D_ATT + j, D_AB + k] / pk
            cov[D_ATT + i, D_ATT + j] = sij
    cov[D_ATT, D_ATT] += est[K_P0_TILT]
    cov[D_ATT + 1, D_ATT + 1] += est[K_P0_TILT]
    cov[D_ATT + 2, D_ATT + 2] += est[K_P0_YAW]
    for i in range(3):
        cov[D_VEL + i, D_VEL + i] = est[K_P0_VEL]
        cov[D_POS + i, D_POS + i] = est[K_P0_POS]
        cov[D_GB + i, D_GB + i] = est[K_P0_GB_CAL] if boot_cal else est[K_P0_GB]
        cov[D_AB + i, D_AB + i] = pab_h if i < 2 else pab
    cov[D_BARO, D_BARO] = est[K_R_BARO]
    est[E_WIND] = est[E_WIND + 1] = 0.0
    cov[D_WIND, D_WIND] = cov[D_WIND + 1, D_WIND + 1] = est[K_P0_WIND]
    if est[E_BARO_INIT] > 0.5:  # the offset makes the height at alignment zero (home)
        cov[D_POS + 2, D_POS + 2] = est[K_R_BARO]
    est[E_T_LAST + T_MAG_OK] = est[E_TICK]
    est[E_T_LAST + T_HGT_OK] = est[E_TICK]
    set_bit(est, H_ALIGNED, True)
    set_bit(est, H_CONST_POS, True)
    for i in range(E_ACC_N, E_ACC_DV + 3):
        est[i] = 0.0


@inner
def _cov_predict(est: np.ndarray, cov: np.ndarray) -> None:
    """P <- F P F^T + Q over the accumulated time T, with (global attitude error)
        F = I + [[0, 0, 0, -A, 0, 0], [-[V]x, 0, 0, 0, -A, 0], [0, T I, 0, 0, 0, 0], 0...]
    in blocks (att, vel, pos, bg, ba, baro): A = sum of R dt, V = sum of the rotated delta
    velocities (both over the accumulated ticks). F P is formed in place row block by row
    block (pos first: it reads the old vel rows; vel before att: it reads the old att rows),
    then (F P) F^T column block by column block in the same order."""
    t = est[E_ACC_DT]
    a = est[E_ACC_R : E_ACC_R + 9]
    vx, vy, vz = est[E_ACC_DV], est[E_ACC_DV + 1], est[E_ACC_DV + 2]
    # rows: M = F P
    for j in range(N_ERR):
        for i in range(3):
            cov[D_POS + i, j] += t * cov[D_VEL + i, j]
        t0, t1, t2 = cov[D_ATT, j], cov[D_ATT + 1, j], cov[D_ATT + 2, j]
        b0, b1, b2 = cov[D_AB, j], cov[D_AB + 1, j], cov[D_AB + 2, j]
        # -[V]x dtheta: rows (0, -vz, vy), (vz, 0, -vx), (-vy, vx, 0), negated
        cov[D_VEL, j] -= -vz * t1 + vy * t2 + a[0] * b0 + a[1] * b1 + a[2] * b2
        cov[D_VEL + 1, j] -= vz * t0 - vx * t2 + a[3] * b0 + a[4] * b1 + a[5] * b2
        cov[D_VEL + 2, j] -= -vy * t0 + vx * t1 + a[6] * b0 + a[7] * b1 + a[8] * b2
        g0, g1, g2 = cov[D_GB, j], cov[D_GB + 1, j], cov[D_GB + 2, j]
        cov[D_ATT, j] -= a[0] * g0 + a[1] * g1 + a[2] * g2
        cov[D_ATT + 1, j] -= a[3] * g0 + a[4] * g1 + a[5] * g2
        cov[D_ATT + 2, j] -= a[6] * g0 + a[7] * g1 + a[8] * g2
    # columns: P' = M F^T
    for i in range(N_ERR):
        for k in range(3):
            cov[i, D_POS + k] += t * cov[i, D_VEL + k]
        t0, t1, t2 = cov[i, D_ATT], cov[i, D_ATT + 1], cov[i, D_ATT + 2]
        b0, b1, b2 = cov[i, D_AB], cov[i, D_AB + 1], cov[i, D_AB + 2]
        cov[i, D_VEL] -= -vz * t1 + vy * t2 + a[0] * b0 + a[1] * b1 + a[2] * b2
        cov[i, D_VEL + 1] -= vz * t0 - vx * t2 + a[3] * b0 + a[4] * b1 + a[5] * b2
        cov[i, D_VEL + 2] -= -vy * t0 + vx * t1 + a[6] * b0 + a[7] * b1 + a[8] * b2
        g0, g1, g2 = cov[i, D_GB], cov[i, D_GB + 1], cov[i, D_GB + 2]
        cov[i, D_ATT] -= a[0] * g0 + a[1] * g1 + a[2] * g2
        cov[i, D_ATT + 1] -= a[3] * g0 + a[4] * g1 + a[5] * g2
        cov[i, D_ATT + 2] -= a[6] * g0 + a[7] * g1 + a[8] * g2
    # Q: white noise on the integrated rates and specific forces (isotropic, so R Q R^T = Q),
    # random walks on the biases and the baro offset
    qg, qa = est[K_QG] * t, est[K_QA] * t
    for k in range(3):
        cov[D_ATT + k, D_ATT + k] += qg
        cov[D_VEL + k, D_VEL + k] += qa
        cov[D_POS + k, D_POS + k] += qa * t * t / 3.0
        cov[D_GB + k, D_GB + k] += est[K_QGB] * t
        cov[D_AB + k, D_AB + k] += est[K_QAB] * t
    cov[D_BARO, D_BARO] += est[K_QBARO] * t
    if not has(est, H_DEAD_RECKONING):  # the wind is held while nothing observes it (EKF3)
        cov[D_WIND, D_WIND] += est[K_Q_WIND] * t
        cov[D_WIND + 1, D_WIND + 1] += est[K_Q_WIND] * t
    for i in range(N_ERR):  # symmetric against rounding
        for j in range(i + 1, N_ERR):
            m = 0.5 * (cov[i, j] + cov[j, i])
            cov[i, j] = m
            cov[j, i] = m
    # bounded variances (EKF3's ConstrainVariances) for hours of dead reckoning; a row and its
    # column scaled together (D P D), so P stays positive semi-definite
    for i in range(N_ERR):
        cap = _VAR_CAP[i // 3] if i < D_BARO else _VAR_CAP[5 if i == D_BARO else 6]
        if cov[i, i] > cap:
            f = math.sqrt(cap / cov[i, i])
            for j in range(N_ERR):
                cov[i, j] *= f
                cov[j, i] *= f
    for i in range(E_ACC_N, E_ACC_DV + 3):
        est[i] = 0.0


@inner
def _const_pos(est: np.ndarray, cov: np.ndarray) -> None:
    """Before the first GNSS fix (on the ground at home): the horizontal position held at home
    as a pseudo-measurement, fused every covariance step with its variance scaled so that the
    information rate is that of one fusion per const_pos_s (EKF3's constant position mode)."""
    r = est[K_R_CONST] * est[K_CONST_EVERY] / est[K_COV_EVERY]
    fuse1(est, cov, D_POS, 1.0, D_POS, 0.0, -est[E_POS], r)
    fuse1(est, cov, D_POS + 1, 1.0, D_POS + 1, 0.0, -est[E_POS + 1], r)
    inject(est)


@inner
def _drag_row(est: np.ndarray, r: tuple[float, ...], k: int) -> float:
    """The drag measurement of body axis k (0: x, 1: y): its row H into est[E_H:] and its
    prediction f_k = -mcoef u_k - rho |u_k| u_k / (2 BCOEF_k) + ba_k (m/s^2), u = R^T (v - w) the air-relative velocity in
    body axes (the wind horizontal). With the global attitude error R_true = Exp(dtheta) R,
    du_k = c_k . (dv - dw) + dtheta . (c_k x a) (c_k column k of R, a = v - w in NED)."""
    ax = est[E_VEL] - est[E_WIND]
    ay = est[E_VEL + 1] - est[E_WIND + 1]
    az = est[E_VEL + 2]
    c0, c1, c2 = r[k], r[3 + k], r[6 + k]
    u = c0 * ax + c1 * ay + c2 * az
    kb = est[K_BDRAG + k]
    f = -est[K_MCOEF] * u - kb * abs(u) * u + est[E_AB + k]
    m = est[K_MCOEF] + 2.0 * kb * abs(u)  # -df/du
    for i in range(N_ERR):
        est[E_H + i] = 0.0
    est[E_H + D_ATT] = -m * (c1 * az - c2 * ay)
    est[E_H + D_ATT + 1] = -m * (c2 * ax - c0 * az)
    est[E_H + D_ATT + 2] = -m * (c0 * ay - c1 * ax)
    est[E_H + D_VEL] = -m * c0
    est[E_H + D_VEL + 1] = -m * c1
    est[E_H + D_VEL + 2] = -m * c2
    est[E_H + D_WIND] = m * c0
    est[E_H + D_WIND + 1] = m * c1
    est[E_H + D_AB + k] = 1.0
    return f


@inner
def _pht(est: np.ndarray, cov: np.ndarray) -> float:
    """P H^T of the dense row est[E_H:] into est[E_PHT:]; returns H P H^T."""
    hph = 0.0
    for i in range(N_ERR):
        s = 0.0
        for j in range(N_ERR):
            s += cov[i, j] * est[E_H + j]
        est[E_PHT + i] = s
        hph += est[E_H + i] * s
    return hph


@inner
def _fuse_row(est: np.ndarray, cov: np.ndarray, nu: float, r: float, hold_wind: bool) -> None:
    """`fuse1` for the dense row est[E_H:]. hold_wind: the wind is a consider state (Schmidt):
    no correction of it and its own covariance block kept, the rest updated as usual."""
    s = _pht(est, cov) + r
    if not s > 0.0:
        return
    for i in range(N_ERR):
        nu -= est[E_H + i] * est[E_DX + i]
    inv = 1.0 / s
    for i in range(N_ERR):
        held = hold_wind and i >= D_WIND
        if not held:
            est[E_DX + i] += est[E_PHT + i] * inv * nu
        for j in range(N_ERR):
            if not (held and j >= D_WIND):
                cov[i, j] -= est[E_PHT + i] * est[E_PHT + j] * inv
    for i in range(N_ERR):
        if cov[i, i] < 1e-14:
            cov[i, i] = 1e-14


@inner
def _drag(est: np.ndarray, cov: np.ndarray, r: tuple[float, ...]) -> None:
    """Drag fusion (EKF3's FuseDragForces, EK3_DRAG_MCOEF and BCOEF) at the end of a drag
    window, `r` the attitude's DCM: the window's mean raw specific force at the IMU, less the
    lever arm's (the mean angular acceleration x r, from the filtered rates at its ends, plus
    the centripetal w x (w x r)), body x and y (m/s^2), against `_drag_row`'s prediction;
    gated as one group; fused in flight (above drag_min_height_m) once GNSS has aided, the
    wind held while dead reckoning. The window restarts."""
    a = est[E_DRAG_ACC : E_DRAG_ACC + 6]
    t = a[2] * est[K_DT]
    w0, w1, w2 = est[E_RATES_LPF], est[E_RATES_LPF + 1], est[E_RATES_LPF + 2]
    al0, al1, al2 = (w0 - a[3]) / t, (w1 - a[4]) / t, (w2 - a[5]) / t
    r0, r1, r2 = est[K_IMU_POS], est[K_IMU_POS + 1], est[K_IMU_POS + 2]
    wr = w0 * r0 + w1 * r1 + w2 * r2
    ww = w0 * w0 + w1 * w1 + w2 * w2
    fx = a[0] / t - (al1 * r2 - al2 * r1) - (w0 * wr - r0 * ww)
    fy = a[1] / t - (al2 * r0 - al0 * r2) - (w1 * wr - r1 * ww)
    a[0] = a[1] = a[2] = 0.0
    a[3], a[4], a[5] = w0, w1, w2
    if est[K_MCOEF] <= 0.0 or not has(est, H_GNSS_AIDING) or -est[E_POS + 2] < est[K_DRAG_HMIN]:
        return
    rd = est[K_R_DRAG]
    nux = fx - _drag_row(est, r, 0)
    sx = _pht(est, cov) + rd
    nuy = fy - _drag_row(est, r, 1)
    sy = _pht(est, cov) + rd
    g = est[K_G_DRAG]
    ratio = (nux * nux + nuy * nuy) / (g * g * (sx + sy))
    est[E_IN_DRAG], est[E_IN_DRAG + 1], est[E_R_DRAG] = nux, nuy, ratio
    if not ratio < 1.0:
        est[E_N_DRAG + 1] += 1.0
        return
    hold = has(est, H_DEAD_RECKONING)
    _drag_row(est, r, 0)
    _fuse_row(est, cov, nux, rd, hold)
    _drag_row(est, r, 1)
    _fuse_row(est, cov, nuy, rd, hold)
    inject(est)
    est[E_N_DRAG] += 1.0
    est[E_T_LAST + T_DRAG_OK] = est[E_TICK]


@jit(numba.void(ARR, MAT, F64, F64, F64, F64, F64, F64))
def predict(
    est: np.ndarray,
    cov: np.ndarray,
    dang_x_rad: float,
    dang_y_rad: float,
    dang_z_rad: float,
    dvel_x_m_s: float,
    dvel_y_m_s: float,
    dvel_z_m_s: float,
) -> None:
    """One autopilot tick of the IMU: its delta angle (rad) and delta velocity (m/s) over the
    tick, FRD. Integrates the nominal state, stores the tick's increments in the delay ring,
    and every cov_every ticks propagates the covariance. Before alignment it only averages."""
    est[E_TICK] += 1.0
    dt = est[K_DT]
    if not has(est, H_ALIGNED):
        est[E_ALIGN] += 1.0
        est[E_ALIGN + 1] += dvel_x_m_s
        est[E_ALIGN + 2] += dvel_y_m_s
        est[E_ALIGN + 3] += dvel_z_m_s
        est[E_ALIGN + 4] += dang_x_rad
        est[E_ALIGN + 5] += dang_y_rad
        est[E_ALIGN + 6] += dang_z_rad
        if est[E_ALIGN] >= est[K_ALIGN_N] and est[E_MAG_REF + 3] > 0.5:
            _align(est, cov)
            status(est, cov)
        return
    ax = dang_x_rad - est[E_GB] * dt
    ay = dang_y_rad - est[E_GB + 1] * dt
    az = dang_z_rad - est[E_GB + 2] * dt
    ux = dvel_x_m_s - est[E_AB] * dt
    uy = dvel_y_m_s - est[E_AB + 1] * dt
    uz = dvel_z_m_s - est[E_AB + 2] * dt
    lpf = est[K_LPF_A]
    est[E_RATES], est[E_RATES + 1], est[E_RATES + 2] = ax / dt, ay / dt, az / dt
    for i in range(3):
        est[E_RATES_LPF + i] += lpf * (est[E_RATES + i] - est[E_RATES_LPF + i])
    qw, qx, qy, qz = est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3]
    r = dcm_of(qw, qx, qy, qz)
    # the delta velocity at the tick's mid attitude (first order in the delta angle)
    dn, de, dd = body_to_ned(
        r,
        ux + 0.5 * (ay * uz - az * uy),
        uy + 0.5 * (az * ux - ax * uz),
        uz + 0.5 * (ax * uy - ay * ux),
    )
    dd += GRAVITY_M_S2 * dt
    slot = E_RING + 6 * (int(est[E_TICK]) % RING)
    for i in range(3):
        dv = dn if i == 0 else (de if i == 1 else dd)
        v0 = est[E_VEL + i]
        est[E_VEL + i] = v0 + dv
        dp = (v0 + 0.5 * dv) * dt
        est[E_POS + i] += dp
        est[slot + i] = dp
        est[slot + 3 + i] = dv
        est[E_ACC + i] = dv / dt
        est[E_ACC_DV + i] += dv if i < 2 else dv - GRAVITY_M_S2 * dt
    est[E_DRAG_ACC] += dvel_x_m_s
    est[E_DRAG_ACC + 1] += dvel_y_m_s
    est[E_DRAG_ACC + 2] += 1.0
    # q <- q * Exp(a): the body-frame increment, its half-angle series to 4th order
    a2 = ax * ax + ay * ay + az * az
    c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
    s = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    px, py, pz = s * ax, s * ay, s * az
    w = qw * c - qx * px - qy * py - qz * pz
    x = qw * px + qx * c + qy * pz - qz * py
    y = qw * py - qx * pz + qy * c + qz * px
    z = qw * pz + qx * py - qy * px + qz * c
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3] = w * n, x * n, y * n, z * n
    for i in range(9):
        est[E_ACC_R + i] += r[i] * dt
    est[E_ACC_DT] += dt
    est[E_ACC_N] += 1.0
    if est[E_ACC_N] >= est[K_COV_EVERY]:
        _cov_predict(est, cov)
        if has(est, H_CONST_POS):
            _const_pos(est, cov)
        if est[E_DRAG_ACC + 2] >= est[K_DRAG_EVERY]:
            _drag(est, cov, r)  # r: the attitude before this tick's increment
        status(est, cov)


@inner
def euler(est: np.ndarray) -> tuple[float, float, float]:
    """ZYX roll, pitch, yaw (rad) of the estimated attitude."""
    return euler_of(est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3])
