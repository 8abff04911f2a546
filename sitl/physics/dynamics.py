"""The plant's continuous dynamics dx/dt = f(x, u): 12 DC motors with rotors in coaxial pairs,
and the 6-DOF rigid body, as one compiled evaluation (`derivative_into`).

It is a pure function of the work array (state and held inputs) and the constants: no clock,
randomness, I/O or globals. Its parts live in their own modules: `rotors` (eqs. 6 and 9
corrected, coaxial pairs, ground effect, H drag), `motors` (eq. 25), `rigid_body` (eq. 2, body
drag, kinematics), `battery` (the bus current integrates into the charge drawn). The fixed-step
integrator is `integrator.rk4_into`.

State x (STATE layout in `layout.py`): pos_ned_m (3), vel_frd_m_s (3), q_body_to_ned (4, w
first), rates_frd_rad_s (3), motor_speed_rad_s (12, paper order, >= 0: the spin sense is the
layout's), charge_used_ah (1).
Inputs u, held over the step (zero-order hold from the ESCs and the battery, WORK layout):
motor voltages (12), rotor modes (DRIVE, FREEWHEEL or STUCK), thrust scales (12, 1 = healthy),
wind NED (m/s), bus voltage (V).
Battery: charge_used' = I_bus / 3600, I_bus = sum(P_i / eta_ESC if P_i > 0 else P_i eta_ESC) /
V_bus with P_i = V_i i_i (the ESC's loss shows in the current the battery gives; regeneration
returns eta_ESC of the motor's); counted even for an unlimited pack (its SoC ignores it).

`derivative`, `outputs`, `rotor_heights_m`, `ground_effect` and `gear_drop_m` are Python faces
of the same compiled functions, on a state list and `StepInputs` (for tests, trim and analysis).
"""

from __future__ import annotations

import numba
import numpy as np

from sitl.physics import ground, rotors
from sitl.physics.airframe import N_ARMS, N_ROTORS
from sitl.physics.jit import ARR, F64, jit
from sitl.physics.layout import (
    C_ARMS,
    C_ESC_EFF,
    C_GE_KNEE,
    C_GE_LOW,
    C_GEAR_H,
    C_JR,
    C_MASS,
    C_R4,
    C_ZL,
    C_ZU,
    DRIVE,
    FREEWHEEL,
    N_STATE,
    O_ACCEL,
    O_BUS_A,
    O_CURRENT,
    O_FORCE,
    O_MOMENT,
    O_RATE_ACC,
    O_SF,
    O_THRUST,
    O_TORQUE,
    STUCK,
    W_BUS_V,
    W_K1,
    W_MODE,
    W_OUT,
    W_SCALE,
    W_SIZE,
    W_VOLTS,
    W_WIND,
    W_X,
    X_CHARGE,
    X_MOTOR,
    X_POS,
    X_QUAT,
    X_RATES,
    X_VEL,
)
from sitl.physics.model import Model, Outputs, StepInputs, model_const
from sitl.physics.motors import motor, motor_constants
from sitl.physics.rigid_body import body_drag, kinematics_into, newton_euler
from sitl.rotations import dcm_of, ned_to_body

__all__ = ["DRIVE", "FREEWHEEL", "N_STATE", "STUCK", "Model", "Outputs", "StepInputs"]


@jit(F64(ARR, ARR, numba.int64, numba.int64, numba.boolean))
def derivative_into(w: np.ndarray, c: np.ndarray, xo: int, oo: int, keep: bool) -> float:
    """dx/dt of the state at w[xo:xo+26] into w[oo:oo+26], with the inputs held in w (WORK
    layout) and the constants c (CONST); returns the bus current (A); with `keep`, also the
    outputs into W_OUT (OUTPUT layout).

    Offsets into one array rather than array views: each array argument costs a reference
    count round trip, which is a tenth of the whole evaluation."""
    vu, vv, vw = w[xo + X_VEL], w[xo + X_VEL + 1], w[xo + X_VEL + 2]
    qw, qx, qy, qz = w[xo + X_QUAT], w[xo + X_QUAT + 1], w[xo + X_QUAT + 2], w[xo + X_QUAT + 3]
    p, q, r = w[xo + X_RATES], w[xo + X_RATES + 1], w[xo + X_RATES + 2]
    rot = dcm_of(qw, qx, qy, qz)
    r20, r21, r22 = rot[6], rot[7], rot[8]

    # air-relative velocity in body axes: v - R^T wind
    wn, we, wd = w[W_WIND], w[W_WIND + 1], w[W_WIND + 2]
    if wn != 0.0 or we != 0.0 or wd != 0.0:
        bu, bv, bw = ned_to_body(rot, wn, we, wd)
        au, av, aw = vu - bu, vv - bv, vw - bw
    else:
        au, av, aw = vu, vv, vw

    jr = c[C_JR]
    kr = rotors.rotor_constants(c)
    km = motor_constants(c)
    eta_esc = c[C_ESC_EFF]
    inv_eta = 1.0 / eta_esc  # (one division an evaluation, not one a rotor)
    r4 = c[C_R4]
    r4_sq, ge_knee, ge_low = r4 * r4, c[C_GE_KNEE], c[C_GE_LOW]
    g0 = c[C_GEAR_H] - w[xo + X_POS + 2]  # hub height = gear_h - z_cg - (R r_hub)_z
    g0u = g0 - r22 * c[C_ZU]
    g0l = g0 - r22 * c[C_ZL]

    fz = mx = my = mz = 0.0
    power_w = 0.0
    su = sl = sxu = sxl = syu = syl = 0.0
    # One arm (a coaxial pair: upper rotor j, CW, spin +1; lower k = j + 6, CCW, spin -1) at a
    # time: both hubs of an arm share x, y and so the axial inflow.
    for j in range(N_ARMS):
        k = j + N_ARMS
        xj, yj = c[C_ARMS + 2 * j], c[C_ARMS + 2 * j + 1]
        wu = w[xo + X_MOTOR + j]
        wl = w[xo + X_MOTOR + k]
        hw = aw + p * yj - q * xj  # hub axial air speed, V_in = -hw
        geu = rotors.ge_ratio(rotors.hub_height(g0u, r20, r21, xj, yj), r4_sq, ge_knee, ge_low)
        gel = rotors.ge_ratio(rotors.hub_height(g0l, r20, r21, xj, yj), r4_sq, ge_knee, ge_low)
        tu, qu, tl, ql = rotors.coax_pair(kr, wu, wl, hw, geu, gel, w[W_SCALE + j], w[W_SCALE + k])
        # motors (eq. 25): J w' = tau - Q; the drive torque's reaction -s tau acts on the body
        cu, tau_u, pw = motor(km, w[W_MODE + j], w[W_VOLTS + j], wu, qu)
        power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
        cl, tau_l, pw = motor(km, w[W_MODE + k], w[W_VOLTS + k], wl, ql)
        power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
        w[oo + X_MOTOR + j] = (tau_u - qu) / jr
        w[oo + X_MOTOR + k] = (tau_l - ql) / jr
        mz += tau_l - tau_u

        t_arm = tu + tl  # along -z_b at (xj, yj): L = -sum(y T), M = +sum(x T)
        fz -= t_arm
        mx -= yj * t_arm
        my += xj * t_arm
        su += wu
        sl += wl
        sxu += xj * wu
        sxl += xj * wl
        syu += yj * wu
        syl += yj * wl
        if keep:
            w[W_OUT + O_THRUST + j], w[W_OUT + O_THRUST + k] = tu, tl
            w[W_OUT + O_TORQUE + j], w[W_OUT + O_TORQUE + k] = qu, ql
            w[W_OUT + O_CURRENT + j], w[W_OUT + O_CURRENT + k] = cu, cl
    h_r = jr * (su - sl)  # the rotors' angular momentum along z body (CW positive)

    fx, fy, dmx, dmy, dmz = rotors.h_drag(c, au, av, p, q, r, su, sl, sxu, sxl, syu, syl)
    mx += dmx
    my += dmy
    mz += dmz
    dx, dy, dz = body_drag(c, au, av, aw)
    fx -= dx
    fy -= dy
    fz -= dz

    du, dv, dw, dp, dq, dr = newton_euler(
        c, fx, fy, fz, mx, my, mz, h_r, vu, vv, vw, p, q, r, r20, r21, r22
    )
    bus_v = w[W_BUS_V]
    bus_current = power_w / bus_v if bus_v > 0.0 else 0.0
    if keep:
        o = W_OUT
        mass = c[C_MASS]
        w[o + O_BUS_A] = bus_current
        w[o + O_FORCE], w[o + O_FORCE + 1], w[o + O_FORCE + 2] = fx, fy, fz
        w[o + O_MOMENT], w[o + O_MOMENT + 1], w[o + O_MOMENT + 2] = mx, my, mz
        w[o + O_ACCEL], w[o + O_ACCEL + 1], w[o + O_ACCEL + 2] = du, dv, dw
        w[o + O_SF], w[o + O_SF + 1], w[o + O_SF + 2] = fx / mass, fy / mass, fz / mass
        w[o + O_RATE_ACC], w[o + O_RATE_ACC + 1], w[o + O_RATE_ACC + 2] = dp, dq, dr
    kinematics_into(w, oo, rot, vu, vv, vw, qw, qx, qy, qz, p, q, r)
    w[oo + 3] = du
    w[oo + 4] = dv
    w[oo + 5] = dw
    w[oo + 10] = dp
    w[oo + 11] = dq
    w[oo + 12] = dr
    w[oo + X_CHARGE] = bus_current / 3600.0
    return bus_current


def work_for(x: list[float] | tuple[float, ...], u: StepInputs) -> np.ndarray:
    """A work array (WORK layout, no constants) holding state x and inputs u."""
    w = np.zeros(W_SIZE)
    w[W_X : W_X + N_STATE] = x
    w[W_VOLTS : W_VOLTS + N_ROTORS] = u.motor_v
    w[W_MODE : W_MODE + N_ROTORS] = u.mode
    w[W_SCALE : W_SCALE + N_ROTORS] = u.thrust_scale
    w[W_WIND : W_WIND + 3] = u.wind_ned_m_s
    w[W_BUS_V] = u.bus_v
    return w


def derivative(x: list[float] | tuple[float, ...], u: StepInputs, m: Model) -> list[float]:
    """dx/dt at state x with inputs u (`derivative_into`)."""
    w = work_for(x, u)
    derivative_into(w, model_const(m), W_X, W_K1, False)
    return w[W_K1 : W_K1 + N_STATE].tolist()  # type: ignore[no-any-return]


def outputs(x: list[float] | tuple[float, ...], u: StepInputs, m: Model) -> Outputs:
    """Forces, moments, thrusts, currents and accelerations at state x with inputs u."""
    w = work_for(x, u)
    derivative_into(w, model_const(m), W_X, W_K1, True)
    return outputs_of(w)


def outputs_of(w: np.ndarray) -> Outputs:
    """The Outputs held in a work array's W_OUT (after `derivative_into(..., keep=True)`)."""
    o = w[W_OUT : W_OUT + O_RATE_ACC + 3].tolist()
    return Outputs(
        thrust_n=tuple(o[O_THRUST : O_THRUST + N_ROTORS]),
        torque_nm=tuple(o[O_TORQUE : O_TORQUE + N_ROTORS]),
        current_a=tuple(o[O_CURRENT : O_CURRENT + N_ROTORS]),
        bus_current_a=o[O_BUS_A],
        force_frd_n=(o[O_FORCE], o[O_FORCE + 1], o[O_FORCE + 2]),
        moment_frd_nm=(o[O_MOMENT], o[O_MOMENT + 1], o[O_MOMENT + 2]),
        accel_frd_m_s2=(o[O_ACCEL], o[O_ACCEL + 1], o[O_ACCEL + 2]),
        specific_force_frd_m_s2=(o[O_SF], o[O_SF + 1], o[O_SF + 2]),
        rate_accel_frd_rad_s2=(o[O_RATE_ACC], o[O_RATE_ACC + 1], o[O_RATE_ACC + 2]),
    )


def rotor_heights_m(x: list[float] | tuple[float, ...], m: Model) -> tuple[float, ...]:
    """Each rotor hub's height above the ground (m, paper order) at state x
    (`rotors.hub_height`, as the dynamics see it)."""
    hubs = np.array(
        [(xi, yi, zi) for xi, yi, zi in zip(m.rx, m.ry, m.rz, strict=True)], dtype=np.float64
    )
    out = np.zeros(N_ROTORS)
    rotors.hub_heights_into(np.asarray(x, dtype=np.float64), model_const(m), hubs, out)
    return tuple(out.tolist())


def ground_effect(height_m: float, m: Model) -> float:
    """T_IGE / T_OGE of a rotor whose hub is `height_m` above the ground (`rotors.ge_ratio`)."""
    return rotors.ground_effect_ratio(height_m, model_const(m))


def gear_drop_m(x: list[float] | tuple[float, ...], m: Model) -> float:
    """How far the lowest skid end lies below the level-landed gear plane at state x's attitude
    (m; 0 when level), or NaN while the gear is not touching down (`ground.gear_drop`)."""
    return float(ground.contact_drop(np.asarray(x, dtype=np.float64), 0, model_const(m)))
