"""The estimator's measurement fusions, compiled: GNSS position and velocity (delayed), baro
height (with its offset state), magnetic heading and the downward rangefinder; and `step` /
`run`, one autopilot tick (or a batch of ticks) from a measurement row (`MEAS` layout).

Every fusion is scalar and sequential (`estimator.fuse1`) behind an innovation gate: a group's
test ratio is innovation^2 / (gate^2 * S) (summed over a vector's components, as EKF3 does for
the GNSS velocity and the horizontal position); a ratio >= 1 rejects the group, counts it and
sets its health bit. GNSS is delayed by `gnss_lag_s`: its innovation is taken against the
nominal state of the fix's time of validity (the state now minus the delay ring's increments
since then) and the correction is applied to the state now. docs/estimator.md has the
Jacobians and the reset rules.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sitl.autopilot.estimator import (
    MAT,
    fuse1,
    fuse_att,
    has,
    inject,
    lag_sum,
    predict,
    reset_block,
    set_bit,
    since,
    status,
)
from sitl.autopilot.estimator_layout import (
    D_BARO,
    D_POS,
    D_VEL,
    E_BARO,
    E_BARO_INIT,
    E_IN_HGT,
    E_IN_MAG,
    E_IN_POS,
    E_IN_RNG,
    E_IN_VEL,
    E_MAG_NORM,
    E_MAG_REF,
    E_N_FUSED,
    E_N_REJ,
    E_N_RESET,
    E_POS,
    E_QUAT,
    E_R_HGT,
    E_R_MAG,
    E_R_POS,
    E_R_RNG,
    E_R_VEL,
    E_T_LAST,
    E_TICK,
    E_VAR_HGT,
    E_VAR_MAG,
    E_VAR_POS,
    E_VAR_RNG,
    E_VAR_VEL,
    E_VEL,
    H_ALIGNED,
    H_CONST_POS,
    H_DEAD_RECKONING,
    H_GNSS_AIDING,
    H_GNSS_HEIGHT,
    H_GNSS_POS_REJECTED,
    H_GNSS_VEL_REJECTED,
    H_HGT_REJECTED,
    H_MAG_REJECTED,
    H_RNG_REJECTED,
    K_DECL,
    K_G_HGT,
    K_G_MAG,
    K_G_POS,
    K_G_RNG,
    K_G_VEL,
    K_GLITCH_R2,
    K_LAG,
    K_MAG_TOL,
    K_R_BARO,
    K_R_MAG,
    K_R_POS_D,
    K_R_POS_NE,
    K_R_RNG,
    K_R_RNG_FRAC,
    K_R_VEL_D,
    K_R_VEL_NE,
    K_RNG_COS,
    K_RNG_MIN,
    K_RNG_OFF,
    K_RNG_USE,
    K_T_HGT_RESET,
    K_T_POS_RESET,
    K_T_VEL_RESET,
    M_BARO_H,
    M_BARO_NEW,
    M_DANG,
    M_DVEL,
    M_GNSS_NEW,
    M_GNSS_POS,
    M_GNSS_VEL,
    M_MAG,
    M_MAG_NEW,
    M_RNG,
    M_RNG_NEW,
    N_GNSS_POS,
    N_GNSS_VEL,
    N_HGT,
    N_MAG,
    N_OUT,
    N_RNG,
    R_HGT,
    R_POS,
    R_VEL,
    T_BARO_SEEN,
    T_GNSS_SEEN,
    T_HGT_BAD,
    T_HGT_OK,
    T_MAG_OK,
    T_POS_BAD,
    T_POS_OK,
    T_RNG_OK,
    T_VEL_BAD,
    T_VEL_OK,
)
from sitl.physics.jit import ARR, F64, inner, jit
from sitl.rotations import body_to_ned, dcm_of, wrap_pi


@inner
def _height(
    est: np.ndarray, cov: np.ndarray, nu: float, ia: int, ha: float, ib: int, hb: float, r: float
) -> None:
    """A height measurement (baro or GNSS D) with H = ha e_ia + hb e_ib: gate, fuse or count
    a rejection; a height rejected for height_reset_s resets the vertical position to it."""
    s = ha * ha * cov[ia, ia] + hb * hb * cov[ib, ib] + 2.0 * ha * hb * cov[ia, ib] + r
    g = est[K_G_HGT]
    ratio = nu * nu / (g * g * s)
    est[E_IN_HGT], est[E_VAR_HGT], est[E_R_HGT] = nu, s, ratio
    tick = est[E_TICK]
    if ratio < 1.0:
        fuse1(est, cov, ia, ha, ib, hb, nu, r)
        inject(est)
        est[E_T_LAST + T_HGT_OK] = tick
        est[E_N_FUSED + N_HGT] += 1.0
        set_bit(est, H_HGT_REJECTED, False)
        return
    est[E_N_REJ + N_HGT] += 1.0
    est[E_T_LAST + T_HGT_BAD] = tick
    set_bit(est, H_HGT_REJECTED, True)
    if since(est, T_HGT_OK) > est[K_T_HGT_RESET]:  # ia is the down position: move it
        est[E_POS + 2] += nu / ha
        reset_block(cov, D_POS + 2, 1, r)
        est[E_N_RESET + R_HGT] += 1.0
        est[E_T_LAST + T_HGT_OK] = tick
        est[E_R_HGT] = 0.0


@jit(numba.void(ARR, MAT, F64, F64, F64, F64, F64, F64))
def fuse_gnss(
    est: np.ndarray,
    cov: np.ndarray,
    pos_n_m: float,
    pos_e_m: float,
    pos_d_m: float,
    vel_n_m_s: float,
    vel_e_m_s: float,
    vel_d_m_s: float,
) -> None:
    """A GNSS fix (NED position from home, m; NED velocity, m/s) valid gnss_lag_s ago. The first
    fix after alignment (or after dead reckoning, when it fails its gate) resets the position
    and velocity to it; otherwise the velocity (3 scalars, one gate) and the horizontal
    position (2 scalars, one gate) are fused, and the vertical position when GNSS is the height
    source or the baro is lost. A group rejected for gnss_vel_reset_s / gnss_pos_reset_s, or a
    horizontal variance beyond glitch_radius_m^2, resets that group to GNSS."""
    if not has(est, H_ALIGNED):
        return
    tick = est[E_TICK]
    lag = int(est[K_LAG])
    was_dr = has(est, H_DEAD_RECKONING)
    est[E_T_LAST + T_GNSS_SEEN] = tick
    z = (pos_n_m, pos_e_m, pos_d_m, vel_n_m_s, vel_e_m_s, vel_d_m_s)
    back = (lag_sum(est, lag, 0), lag_sum(est, lag, 1), lag_sum(est, lag, 2))
    backv = (lag_sum(est, lag, 3), lag_sum(est, lag, 4), lag_sum(est, lag, 5))
    r_v = (est[K_R_VEL_NE], est[K_R_VEL_NE], est[K_R_VEL_D])
    r_p = (est[K_R_POS_NE], est[K_R_POS_NE], est[K_R_POS_D])
    if not has(est, H_GNSS_AIDING):  # the first fix: the position and velocity start here
        for i in range(3):
            est[E_VEL + i] = z[3 + i] + backv[i]
        est[E_POS] = z[0] + back[0]
        est[E_POS + 1] = z[1] + back[1]
        reset_block(cov, D_VEL, 3, est[K_R_VEL_NE])
        reset_block(cov, D_POS, 2, est[K_R_POS_NE])
        set_bit(est, H_GNSS_AIDING, True)
        set_bit(est, H_CONST_POS, False)
        est[E_T_LAST + T_POS_OK] = tick
        est[E_T_LAST + T_VEL_OK] = tick
        status(est, cov)
        return
    # innovations against the state at the fix's time of validity
    sv = 0.0
    nv = 0.0
    for i in range(3):
        nu = z[3 + i] - (est[E_VEL + i] - backv[i])
        s = cov[D_VEL + i, D_VEL + i] + r_v[i]
        est[E_IN_VEL + i], est[E_VAR_VEL + i] = nu, s
        nv += nu * nu
        sv += s
    g = est[K_G_VEL]
    ratio_v = nv / (g * g * sv)
    sp = 0.0
    np_ = 0.0
    for i in range(3):
        nu = z[i] - (est[E_POS + i] - back[i])
        s = cov[D_POS + i, D_POS + i] + r_p[i]
        est[E_IN_POS + i], est[E_VAR_POS + i] = nu, s
        if i < 2:
            np_ += nu * nu
            sp += s
    g = est[K_G_POS]
    ratio_p = np_ / (g * g * sp)
    est[E_R_VEL], est[E_R_POS] = ratio_v, ratio_p
    vel_ok = ratio_v < 1.0
    pos_ok = ratio_p < 1.0
    if vel_ok:
        for i in range(3):
            fuse1(est, cov, D_VEL + i, 1.0, D_VEL + i, 0.0, est[E_IN_VEL + i], r_v[i])
        est[E_T_LAST + T_VEL_OK] = tick
        est[E_N_FUSED + N_GNSS_VEL] += 1.0
    else:
        est[E_N_REJ + N_GNSS_VEL] += 1.0
        est[E_T_LAST + T_VEL_BAD] = tick
    if pos_ok:
        for i in range(2):
            fuse1(est, cov, D_POS + i, 1.0, D_POS + i, 0.0, est[E_IN_POS + i], r_p[i])
        est[E_T_LAST + T_POS_OK] = tick
        est[E_N_FUSED + N_GNSS_POS] += 1.0
    else:
        est[E_N_REJ + N_GNSS_POS] += 1.0
        est[E_T_LAST + T_POS_BAD] = tick
    inject(est)
    set_bit(est, H_GNSS_VEL_REJECTED, not vel_ok)
    set_bit(est, H_GNSS_POS_REJECTED, not pos_ok)
    if not vel_ok and (was_dr or since(est, T_VEL_OK) > est[K_T_VEL_RESET]):
        for i in range(3):
            est[E_VEL + i] = z[3 + i] + backv[i]
        reset_block(cov, D_VEL, 3, est[K_R_VEL_NE])
        est[E_N_RESET + R_VEL] += 1.0
        est[E_T_LAST + T_VEL_OK] = tick
        est[E_R_VEL] = 0.0
        set_bit(est, H_GNSS_VEL_REJECTED, False)
    wide = cov[D_POS, D_POS] + cov[D_POS + 1, D_POS + 1] > est[K_GLITCH_R2]
    if not pos_ok and (was_dr or wide or since(est, T_POS_OK) > est[K_T_POS_RESET]):
        est[E_POS] = z[0] + back[0]
        est[E_POS + 1] = z[1] + back[1]
        reset_block(cov, D_POS, 2, est[K_R_POS_NE])
        est[E_N_RESET + R_POS] += 1.0
        est[E_T_LAST + T_POS_OK] = tick
        est[E_R_POS] = 0.0
        set_bit(est, H_GNSS_POS_REJECTED, False)
    if has(est, H_GNSS_HEIGHT):
        nu = z[2] - (est[E_POS + 2] - back[2])
        _height(est, cov, nu, D_POS + 2, 1.0, D_POS + 2, 0.0, r_p[2])
    set_bit(est, H_DEAD_RECKONING, False)
    status(est, cov)


@jit(numba.void(ARR, MAT, F64))
def fuse_baro(est: np.ndarray, cov: np.ndarray, alt_m: float) -> None:
    """A baro altitude (m, up positive, any datum): h = -p_down + offset. The first sample sets
    the offset so that the height then is the estimate's (zero at home before alignment)."""
    tick = est[E_TICK]
    est[E_T_LAST + T_BARO_SEEN] = tick
    if est[E_BARO_INIT] < 0.5 or not has(est, H_ALIGNED):
        est[E_BARO] = alt_m + est[E_POS + 2]
        est[E_BARO_INIT] = 1.0
        return
    nu = alt_m - (est[E_BARO] - est[E_POS + 2])
    if has(est, H_GNSS_HEIGHT):  # GNSS holds the height: the baro only tracks its offset
        fuse1(est, cov, D_BARO, 1.0, D_BARO, 0.0, nu, est[K_R_BARO])
        inject(est)
        return
    _height(est, cov, nu, D_POS + 2, -1.0, D_BARO, 1.0, est[K_R_BARO])
    status(est, cov)


@jit(numba.void(ARR, MAT, F64, F64, F64))
def fuse_mag(est: np.ndarray, cov: np.ndarray, mag_x: float, mag_y: float, mag_z: float) -> None:
    """A magnetometer sample (body FRD, any unit) as a heading: the field turned to NED by the
    estimated attitude has the heading psi_m = atan2(m_e, m_n), which is the declination when
    the yaw is right; a yaw error dtheta_d turns it by -dtheta_d (H = -1 on the attitude
    error's down element; the tilt is left to the accelerometer, as EKF3's yaw fusion does).
    A field norm off the aligned norm by more than mag_norm_tolerance is a fault: rejected."""
    if not has(est, H_ALIGNED):
        est[E_MAG_REF], est[E_MAG_REF + 1], est[E_MAG_REF + 2] = mag_x, mag_y, mag_z
        est[E_MAG_REF + 3] = 1.0
        return
    norm = math.sqrt(mag_x * mag_x + mag_y * mag_y + mag_z * mag_z)
    r = dcm_of(est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3])
    mn, me, md = body_to_ned(r, mag_x, mag_y, mag_z)
    ref = est[E_MAG_NORM]
    h2 = mn * mn + me * me
    if not abs(norm - ref) <= est[K_MAG_TOL] * ref or h2 < 1e-6 * ref * ref:
        est[E_N_REJ + N_MAG] += 1.0
        set_bit(est, H_MAG_REJECTED, True)
        return
    nu = wrap_pi(math.atan2(me, mn) - est[K_DECL])
    hn, he = md * mn / h2, md * me / h2
    c = cov
    s = (
        hn * (hn * c[0, 0] + he * c[0, 1] - c[0, 2])
        + he * (hn * c[1, 0] + he * c[1, 1] - c[1, 2])
        - (hn * c[2, 0] + he * c[2, 1] - c[2, 2])
        + est[K_R_MAG]
    )
    g = est[K_G_MAG]
    ratio = nu * nu / (g * g * s)
    est[E_IN_MAG], est[E_VAR_MAG], est[E_R_MAG] = nu, s, ratio
    if ratio < 1.0:
        fuse_att(est, cov, hn, he, -1.0, nu, est[K_R_MAG])
        inject(est)
        est[E_T_LAST + T_MAG_OK] = est[E_TICK]
        est[E_N_FUSED + N_MAG] += 1.0
        set_bit(est, H_MAG_REJECTED, False)
    else:
        est[E_N_REJ + N_MAG] += 1.0
        set_bit(est, H_MAG_REJECTED, True)


@jit(numba.void(ARR, MAT, F64))
def fuse_range(est: np.ndarray, cov: np.ndarray, range_m: float) -> None:
    """A downward range (m, along body z): height above flat ground at home height,
    range * cos(tilt) - range_offset_m = -p_down, fused below range_use_below_m at a tilt
    under range_max_tilt_rad (H = -1 on the down position)."""
    if not has(est, H_ALIGNED):
        return
    r = dcm_of(est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3])
    if not (est[K_RNG_MIN] <= range_m <= est[K_RNG_USE]) or r[8] < est[K_RNG_COS]:
        return
    nu = range_m * r[8] - est[K_RNG_OFF] + est[E_POS + 2]
    sig = math.sqrt(est[K_R_RNG]) + est[K_R_RNG_FRAC] * range_m
    rv = sig * sig
    s = cov[D_POS + 2, D_POS + 2] + rv
    g = est[K_G_RNG]
    ratio = nu * nu / (g * g * s)
    est[E_IN_RNG], est[E_VAR_RNG], est[E_R_RNG] = nu, s, ratio
    if ratio < 1.0:
        fuse1(est, cov, D_POS + 2, -1.0, D_POS + 2, 0.0, nu, rv)
        inject(est)
        est[E_T_LAST + T_RNG_OK] = est[E_TICK]
        est[E_N_FUSED + N_RNG] += 1.0
        set_bit(est, H_RNG_REJECTED, False)
    else:
        est[E_N_REJ + N_RNG] += 1.0
        set_bit(est, H_RNG_REJECTED, True)


@jit(numba.void(ARR, MAT, ARR))
def step(est: np.ndarray, cov: np.ndarray, meas: np.ndarray) -> None:
    """One autopilot tick from a measurement row (MEAS layout): predict on the IMU sample, then
    fuse what arrived this tick (GNSS, baro, magnetometer, rangefinder, in that order)."""
    predict(
        est,
        cov,
        meas[M_DANG],
        meas[M_DANG + 1],
        meas[M_DANG + 2],
        meas[M_DVEL],
        meas[M_DVEL + 1],
        meas[M_DVEL + 2],
    )
    if meas[M_GNSS_NEW] > 0.5:
        fuse_gnss(
            est,
            cov,
            meas[M_GNSS_POS],
            meas[M_GNSS_POS + 1],
            meas[M_GNSS_POS + 2],
            meas[M_GNSS_VEL],
            meas[M_GNSS_VEL + 1],
            meas[M_GNSS_VEL + 2],
        )
    if meas[M_BARO_NEW] > 0.5:
        fuse_baro(est, cov, meas[M_BARO_H])
    if meas[M_MAG_NEW] > 0.5:
        fuse_mag(est, cov, meas[M_MAG], meas[M_MAG + 1], meas[M_MAG + 2])
    if meas[M_RNG_NEW] > 0.5:
        fuse_range(est, cov, meas[M_RNG])


@jit(numba.void(ARR, MAT, numba.float64[:, ::1], numba.float64[:, ::1]))
def run(est: np.ndarray, cov: np.ndarray, meas: np.ndarray, out: np.ndarray) -> None:
    """`step` over the rows of `meas` (ticks x MEAS), the head of the state array after each
    (est[:N_OUT]: nominal state, outputs, status and the tick) copied into the rows of `out`."""
    for k in range(meas.shape[0]):
        step(est, cov, meas[k])
        for i in range(N_OUT):
            out[k, i] = est[i]
