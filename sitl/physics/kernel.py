"""The compiled plant kernel: the whole physics tick in one numba call.

The same model as the pure-Python reference, line for line: the ESC speed loops (`esc.py`), the
battery's terminal voltage (`battery.py`), one RK4 step of the dynamics (`dynamics.py`) and the
ground contact of `plant.PythonCore`. tests/unit/test_kernels.py keeps the two within 1e-9 over
10 s of flight; change both or neither.

Everything a tick reads or writes lives in one float64 array (`work`, layout `W_*` below),
followed in the same array by the constants (`const`, layout `C_*`, from W_SIZE on), so a tick
is one call with one array and the 12 speed commands as scalars: unboxing a Python list into
numba costs more than the physics.
The functions are compiled on first import with explicit signatures and cached on disk
(`cache=True`), so only the first run on a machine pays the compilation.

`tick` is one physics tick, `tick_n` up to n of them with the same commands (the loop compiled,
stopping after a tick with events); both fold the state digest of `plant` (its docstring) into
W_DIGEST after every tick, with this file's own copy of the constants, since a numba cache is
invalidated by changes to this file only.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numba
import numpy as np

from sitl.jitcache import entry_point
from sitl.params import Params
from sitl.physics import dynamics
from sitl.physics.airframe import N_ARMS, N_ROTORS
from sitl.physics.battery import cutoff_ticks, terminal_voltage_v
from sitl.physics.dynamics import N_STATE, Model, StepInputs

# --- work array: the state of one plant --------------------------------------------------------
W_X = 0  # the 26 state values, dynamics.X_* layout
W_INTEG = W_X + N_STATE  # ESC integrators (rad)
W_LAST_W = W_INTEG + N_ROTORS  # ESC's last measured speeds (rad/s)
W_VOLTS = W_LAST_W + N_ROTORS  # ESC output voltages of the last tick (V)
W_MODE = W_VOLTS + N_ROTORS  # dynamics.DRIVE / FREEWHEEL / STUCK, as floats
W_SCALE = W_MODE + N_ROTORS  # thrust scale (1 = healthy)
W_STUCK = W_SCALE + N_ROTORS  # speed a STUCK rotor holds (rad/s)
W_WIND = W_STUCK + N_ROTORS  # wind NED (m/s)
W_BUS_V = W_WIND + 3  # battery terminal voltage held over the last tick (V)
W_BUS_A = W_BUS_V + 1  # battery current of the last tick (A)
W_LANDED = W_BUS_A + 1  # 1.0 while held by the ground
W_V_DOWN = W_LANDED + 1  # vertical speed at the last touchdown (m/s, down positive)
W_K1 = W_V_DOWN + 1  # scratch: the four RK4 slopes, the stage state and the new state
W_K2 = W_K1 + N_STATE
W_K3 = W_K2 + N_STATE
W_K4 = W_K3 + N_STATE
W_STAGE = W_K4 + N_STATE
W_NEW = W_STAGE + N_STATE
W_OUT = W_NEW + N_STATE  # outputs of the last `outputs_into`, O_* layout
W_DIGEST = W_OUT + 52  # the running digest: a uint64 bit pattern in a float64 slot
W_TICK = W_DIGEST + 1  # the plant's tick after the last step, as a float (for the digest)
W_SAMPLE = W_TICK + 1  # the last `sample`: PlantState's floats in field order, S_* layout
# battery helper: the pack's cutoff (battery.py) and the ESCs' command factors
W_CUTOFF = W_SAMPLE + 77  # 1.0 once the pack has disconnected (latched until `reset`)
W_UNDER = W_CUTOFF + 1  # consecutive ticks the terminal voltage has been under the cutoff
W_CUTOFF_AT_V = W_UNDER + 1  # the terminal voltage of the tick it disconnected at (V)
W_MODE_REQ = W_CUTOFF_AT_V + 1  # the modes asked for (W_MODE: all FREEWHEEL once cut off)
W_CMD_SCALE = W_MODE_REQ + N_ROTORS  # ESC speed command factor per rotor (1 = healthy)
# plant helper: the last touchdown's contact (plant.Core.contact)
W_TIPPED = W_CMD_SCALE + N_ROTORS  # 1.0 if it tipped over (a crash)
W_ROLL = W_TIPPED + 1  # roll and pitch at contact (rad)
W_PITCH = W_ROLL + 1
W_SIDE = W_PITCH + 1  # speed across the skids at contact (m/s)
W_SIZE = W_SIDE + 1

# --- the digest's constants (splitmix64's increment and finaliser multipliers) -----------------
DIGEST_SEED = 0xCBF29CE484222325  # FNV-1a's offset basis: the digest before the first tick
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # word i is weighted by (2 i + 1) * _GOLDEN (odd)
_GOLDEN_2 = np.uint64((2 * 0x9E3779B97F4A7C15) % 2**64)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)

# --- the outputs region (dynamics.Outputs) ---------------------------------------------------
O_THRUST = 0  # 12 rotor thrusts (N)
O_TORQUE = 12  # 12 drag torques (N m)
O_CURRENT = 24  # 12 motor currents (A)
O_BUS_A = 36
O_FORCE = 37  # body force, moment, acceleration, specific force, rate acceleration (3 each)
O_MOMENT = 40
O_ACCEL = 43
O_SF = 46
O_RATE_ACC = 49

# --- the sample region (plant.PlantState's float fields, in their order) ----------------------
S_POS = 0  # position NED (3)
S_VEL_NED = 3  # velocity NED (3)
S_VEL_FRD = 6  # velocity FRD (3)
S_QUAT = 9  # q body to NED, w first (4)
S_EULER = 13  # roll, pitch, yaw (3)
S_RATES = 16  # body rates (3)
S_ACCEL = 19  # kinematic acceleration NED (3)
S_SF = 22  # specific force FRD (3)
S_SPEED = 25  # motor speeds (12)
S_CURRENT = 37  # motor currents (12)
S_VOLTS = 49  # ESC output voltages (12)
S_THRUST = 61  # rotor thrusts (12)
S_BUS_V = 73  # battery terminal voltage, current, state of charge, charge used
S_BUS_A = 74
S_SOC = 75
S_CHARGE = 76
S_SIZE = 77

# --- const array: the model, the ESC gains and the battery --------------------------------------
C_MASS, C_G, C_CDA = 0, 1, 2  # C_CDA: 3 values, 1/2 rho CdA per body axis
C_I = 5  # inertia, 9 values row-major
C_IINV = 14  # its inverse, 9 values
C_DIAG = 23  # 1.0 if the inertia is diagonal
C_KT, C_KD, C_ETA_T, C_ETA_Q, C_WAKE, C_KH, C_KZ = 24, 25, 26, 27, 28, 29, 30
C_MK, C_MR, C_MB, C_JR, C_ILIM, C_ZU, C_ZL = 31, 32, 33, 34, 35, 36, 37
C_R2 = 38  # x^2 + y^2 of every hub
C_ARMS = 39  # per arm: x, y (2 * N_ARMS values)
# plant helper: ESC efficiency, gear and ground effect (dynamics.Model), tip-over limits
C_ESC_EFF = C_ARMS + 2 * N_ARMS
C_GEAR_H = C_ESC_EFF + 1  # gear height, half length, half track (m)
C_GEAR_A = C_ESC_EFF + 2
C_GEAR_B = C_ESC_EFF + 3
C_R4 = C_ESC_EFF + 4  # ground effect: R/4, knee height (m), value below the knee
C_GE_KNEE = C_ESC_EFF + 5
C_GE_LOW = C_ESC_EFF + 6
C_TIP_BANK = C_ESC_EFF + 7  # tip-over limits: bank, pitch (rad), sideways speed (m/s)
C_TIP_PITCH = C_ESC_EFF + 8
C_TIP_SIDE = C_ESC_EFF + 9
C_KP = C_ESC_EFF + 10  # ESC gains: Kp, Ki, Kd/dt, and dt
C_KI = C_KP + 1
C_KD_DT = C_KP + 2
C_DT = C_KP + 3
C_CELLS = C_KP + 4  # battery: cells in series, capacity (Ah), R (ohm), initial SoC, unlimited
C_CAP = C_CELLS + 1
C_RINT = C_CELLS + 2
C_SOC0 = C_CELLS + 3
C_UNLIMITED = C_CELLS + 4
C_CUTOFF_V = C_CELLS + 5  # the cutoff voltage (V) and the ticks under it that disconnect
C_CUTOFF_TICKS = C_CELLS + 6
C_N_OCV = C_CELLS + 7  # number of OCV table rows, then the SoCs, then the cell voltages
C_OCV = C_CELLS + 8

DRIVE = float(dynamics.DRIVE)
FREEWHEEL = float(dynamics.FREEWHEEL)
STUCK = float(dynamics.STUCK)
LIFTOFF = 1  # event flags, the same as plant.LIFTOFF / plant.TOUCHDOWN / plant.CUTOFF
TOUCHDOWN = 2
CUTOFF = 8
DONE_SHIFT = 4  # tick_n returns ticks_done << DONE_SHIFT | flags (plant.DONE_SHIFT)

_F64 = numba.float64
_ARR = numba.float64[::1]
_jit: Any = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")
# Functions only `tick` calls are compiled into it (and cached with it) without a signature of
# their own, so that a warm start loads two functions from the cache, not four.
_jit_inner: Any = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")


def model_const(m: Model) -> np.ndarray:
    """The dynamics' constants in the C_* layout (ESC and battery entries left at zero)."""
    c = np.zeros(C_OCV)
    c[C_MASS], c[C_G] = m.mass_kg, m.gravity_m_s2
    c[C_CDA : C_CDA + 3] = m.half_rho_cda
    c[C_I : C_I + 9] = [v for row in m.inertia for v in row]
    c[C_IINV : C_IINV + 9] = [v for row in m.inertia_inv for v in row]
    c[C_DIAG] = 1.0 if m.inertia_diagonal else 0.0
    c[C_KT], c[C_KD], c[C_ETA_T], c[C_ETA_Q], c[C_WAKE] = (
        m.k_t,
        m.k_d,
        m.eta_t,
        m.eta_q,
        m.wake_ratio,
    )
    c[C_KH], c[C_KZ] = m.k_h, m.k_z
    c[C_MK], c[C_MR], c[C_MB], c[C_JR], c[C_ILIM] = (
        m.motor_k,
        m.motor_r,
        m.motor_b,
        m.rotor_j,
        m.current_limit_a,
    )
    c[C_ZU], c[C_ZL] = m.z_upper, m.z_lower
    c[C_R2] = m.hub_radius_sq
    for j, k, xj, yj in m.arms:
        if k != j + N_ARMS:
            raise ValueError(f"arm {j + 1}: lower rotor index {k}, expected {j + N_ARMS}")
        c[C_ARMS + 2 * j : C_ARMS + 2 * j + 2] = (xj, yj)
    c[C_ESC_EFF] = m.esc_efficiency
    c[C_GEAR_H], c[C_GEAR_A], c[C_GEAR_B] = (
        m.gear_height_m,
        m.gear_half_length_m,
        m.gear_half_track_m,
    )
    c[C_R4], c[C_GE_KNEE], c[C_GE_LOW] = m.rotor_quarter_radius_m, m.ge_knee_m, m.ge_low
    return c


def plant_const(params: Params, m: Model) -> np.ndarray:
    """All the constants of a tick: the model's, the ESC gains and the battery with its table."""
    b = params.battery
    gains = params.esc.active()
    dt_s = params.rates.dt_us * 1e-6
    n = len(b.ocv_soc)
    c = np.zeros(C_OCV + 2 * n)
    c[:C_OCV] = model_const(m)
    c[C_KP], c[C_KI], c[C_KD_DT], c[C_DT] = (
        gains.kp_v_per_rad_s,
        gains.ki_v_per_rad,
        gains.kd_v_s_per_rad / dt_s,
        dt_s,
    )
    c[C_CELLS], c[C_CAP], c[C_RINT], c[C_SOC0] = (
        b.cells_series,
        b.capacity_ah,
        b.internal_resistance_ohm,
        b.initial_soc,
    )
    v = params.vehicle
    c[C_TIP_BANK] = math.radians(v.tipover_bank_deg)
    c[C_TIP_PITCH] = math.radians(v.tipover_pitch_deg)
    c[C_TIP_SIDE] = v.tipover_side_speed_m_s
    c[C_UNLIMITED] = 1.0 if b.unlimited else 0.0
    c[C_CUTOFF_V] = b.cutoff_v
    c[C_CUTOFF_TICKS] = cutoff_ticks(b, dt_s)
    c[C_N_OCV] = n
    c[C_OCV : C_OCV + n] = b.ocv_soc
    c[C_OCV + n : C_OCV + 2 * n] = b.ocv_cell_v
    return c


@_jit_inner
def _ge_ratio(h: float, r4_sq: float, knee: float, low: float) -> float:
    """dynamics._ge_ratio: the ground-effect thrust ratio at hub height h (m), r4_sq = (R/4)^2."""
    if h <= knee:
        return low
    h *= h
    return h / (h - r4_sq)


@_jit(_F64(_ARR, _ARR, numba.int64, numba.int64, numba.boolean))
def derivative_into(w: np.ndarray, c: np.ndarray, xo: int, oo: int, keep: bool) -> float:
    """dx/dt of the state at w[xo:xo+26] into w[oo:oo+26], with the inputs held in w (W_*
    layout); returns the bus current (A); with `keep`, also the outputs into W_OUT.
    dynamics._evaluate, operation for operation.

    Offsets into one array rather than array views: each array argument costs a reference
    count round trip, which is a tenth of the whole evaluation."""
    vu, vv, vw = w[xo + 3], w[xo + 4], w[xo + 5]
    qw, qx, qy, qz = w[xo + 6], w[xo + 7], w[xo + 8], w[xo + 9]
    p, q, r = w[xo + 10], w[xo + 11], w[xo + 12]

    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    r00 = 1 - 2 * (yy + zz)
    r01 = 2 * (xy - wz)
    r02 = 2 * (xz + wy)
    r10 = 2 * (xy + wz)
    r11 = 1 - 2 * (xx + zz)
    r12 = 2 * (yz - wx)
    r20 = 2 * (xz - wy)
    r21 = 2 * (yz + wx)
    r22 = 1 - 2 * (xx + yy)

    wn, we, wd = w[W_WIND], w[W_WIND + 1], w[W_WIND + 2]
    if wn != 0.0 or we != 0.0 or wd != 0.0:
        au = vu - (r00 * wn + r10 * we + r20 * wd)
        av = vv - (r01 * wn + r11 * we + r21 * wd)
        aw = vw - (r02 * wn + r12 * we + r22 * wd)
    else:
        au, av, aw = vu, vv, vw

    k_t, k_d, k_z = c[C_KT], c[C_KD], c[C_KZ]
    eta_t_l, eta_q_l, wake_ratio = c[C_ETA_T], c[C_ETA_Q], c[C_WAKE]
    mk, mr, mb, jr, ilim = c[C_MK], c[C_MR], c[C_MB], c[C_JR], c[C_ILIM]
    nlim = -ilim
    eta_esc = c[C_ESC_EFF]
    inv_eta = 1.0 / eta_esc  # (one division an evaluation, not one a rotor)
    r4, ge_knee, ge_low = c[C_R4], c[C_GE_KNEE], c[C_GE_LOW]
    r4_sq = r4 * r4
    zu, zl = c[C_ZU], c[C_ZL]
    g0 = c[C_GEAR_H] - w[xo + 2]  # hub height = gear_h - z_cg - (R r_hub)_z
    g0u = g0 - r22 * zu
    g0l = g0 - r22 * zl

    fz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    power_w = 0.0
    su = sl = sxu = sxl = syu = syl = 0.0
    for j in range(N_ARMS):
        k = j + N_ARMS
        xj, yj = c[C_ARMS + 2 * j], c[C_ARMS + 2 * j + 1]
        wu = w[xo + 13 + j]
        wl = w[xo + 13 + k]
        hw = aw + p * yj - q * xj
        tilt = r20 * xj + r21 * yj
        geu = _ge_ratio(g0u - tilt, r4_sq, ge_knee, ge_low)
        gel = _ge_ratio(g0l - tilt, r4_sq, ge_knee, ge_low)
        tu = wu * (k_t * wu + k_z * hw)
        qu = k_d * wu * wu
        tl = wl * (k_t * wl + k_z * hw)
        ql = k_d * wl * wl
        ref = wake_ratio * wl
        if wu >= ref:
            tl *= eta_t_l
            ql *= eta_q_l
        else:
            s = (wu / ref) * (wu / ref)
            tl *= 1.0 - (1.0 - eta_t_l) * s
            ql *= 1.0 - (1.0 - eta_q_l) * s
        su_j = w[W_SCALE + j]
        sl_k = w[W_SCALE + k]
        tu = 0.0 if tu < 0.0 else tu * geu * su_j
        tl = 0.0 if tl < 0.0 else tl * gel * sl_k
        qu *= su_j
        ql *= sl_k

        mode = w[W_MODE + j]
        if mode == DRIVE:
            vi = w[W_VOLTS + j]
            cu = (vi - mk * wu) / mr
            cu = ilim if cu > ilim else (nlim if cu < nlim else cu)
            tau_u = mk * cu - mb * wu
            pw = vi * cu
        elif mode == FREEWHEEL:
            cu = 0.0
            tau_u = -mb * wu
            pw = 0.0
        else:
            cu = (qu + mb * wu) / mk
            tau_u = qu
            pw = (mk * wu + mr * cu) * cu
        power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
        mode = w[W_MODE + k]
        if mode == DRIVE:
            vi = w[W_VOLTS + k]
            cl = (vi - mk * wl) / mr
            cl = ilim if cl > ilim else (nlim if cl < nlim else cl)
            tau_l = mk * cl - mb * wl
            pw = vi * cl
        elif mode == FREEWHEEL:
            cl = 0.0
            tau_l = -mb * wl
            pw = 0.0
        else:
            cl = (ql + mb * wl) / mk
            tau_l = ql
            pw = (mk * wl + mr * cl) * cl
        power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
        w[oo + 13 + j] = (tau_u - qu) / jr
        w[oo + 13 + k] = (tau_l - ql) / jr
        mz += tau_l - tau_u

        t_arm = tu + tl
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
    h_r = jr * (su - sl)

    s_w = su + sl
    s_wx = sxu + sxl
    s_wy = syu + syl
    s_wrr = c[C_R2] * s_w
    s_wz = zu * su + zl * sl
    s_wzz = zu * zu * su + zl * zl * sl
    s_wxz = zu * sxu + zl * sxl
    s_wyz = zu * syu + zl * syl
    k_h = c[C_KH]
    fx = -k_h * (au * s_w + q * s_wz - r * s_wy)
    fy = -k_h * (av * s_w + r * s_wx - p * s_wz)
    mx += k_h * (av * s_wz + r * s_wxz - p * s_wzz)
    my -= k_h * (au * s_wz + q * s_wzz - r * s_wyz)
    mz -= k_h * (av * s_wx - au * s_wy + r * s_wrr - p * s_wxz - q * s_wyz)

    fx -= c[C_CDA] * abs(au) * au
    fy -= c[C_CDA + 1] * abs(av) * av
    fz -= c[C_CDA + 2] * abs(aw) * aw

    mass = c[C_MASS]
    g = c[C_G]
    du = fx / mass + g * r20 - (q * vw - r * vv)
    dv = fy / mass + g * r21 - (r * vu - p * vw)
    dw = fz / mass + g * r22 - (p * vv - q * vu)

    if c[C_DIAG] != 0.0:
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

    bus_v = w[W_BUS_V]
    bus_current = power_w / bus_v if bus_v > 0.0 else 0.0
    if keep:
        o = W_OUT
        w[o + O_BUS_A] = bus_current
        w[o + O_FORCE], w[o + O_FORCE + 1], w[o + O_FORCE + 2] = fx, fy, fz
        w[o + O_MOMENT], w[o + O_MOMENT + 1], w[o + O_MOMENT + 2] = mx, my, mz
        w[o + O_ACCEL], w[o + O_ACCEL + 1], w[o + O_ACCEL + 2] = du, dv, dw
        w[o + O_SF], w[o + O_SF + 1], w[o + O_SF + 2] = fx / mass, fy / mass, fz / mass
        w[o + O_RATE_ACC], w[o + O_RATE_ACC + 1], w[o + O_RATE_ACC + 2] = dp, dq, dr
    w[oo + 0] = r00 * vu + r01 * vv + r02 * vw
    w[oo + 1] = r10 * vu + r11 * vv + r12 * vw
    w[oo + 2] = r20 * vu + r21 * vv + r22 * vw
    w[oo + 3] = du
    w[oo + 4] = dv
    w[oo + 5] = dw
    w[oo + 6] = 0.5 * (-qx * p - qy * q - qz * r)
    w[oo + 7] = 0.5 * (qw * p + qy * r - qz * q)
    w[oo + 8] = 0.5 * (qw * q - qx * r + qz * p)
    w[oo + 9] = 0.5 * (qw * r + qx * q - qy * p)
    w[oo + 10] = dp
    w[oo + 11] = dq
    w[oo + 12] = dr
    w[oo + 25] = bus_current / 3600.0
    return bus_current


@_jit_inner
def rk4_into(w: np.ndarray, c: np.ndarray, dt_s: float) -> None:
    """One RK4 step of `derivative_into` from the state at W_X into W_NEW (dynamics.rk4_step),
    through the scratch rows W_K1..W_K4 and W_STAGE."""
    h = 0.5 * dt_s
    derivative_into(w, c, W_X, W_K1, False)
    for i in range(N_STATE):
        w[W_STAGE + i] = w[W_X + i] + h * w[W_K1 + i]
    derivative_into(w, c, W_STAGE, W_K2, False)
    for i in range(N_STATE):
        w[W_STAGE + i] = w[W_X + i] + h * w[W_K2 + i]
    derivative_into(w, c, W_STAGE, W_K3, False)
    for i in range(N_STATE):
        w[W_STAGE + i] = w[W_X + i] + dt_s * w[W_K3 + i]
    derivative_into(w, c, W_STAGE, W_K4, False)
    s = dt_s / 6.0
    for i in range(N_STATE):
        w[W_NEW + i] = w[W_X + i] + s * (
            w[W_K1 + i] + 2.0 * (w[W_K2 + i] + w[W_K3 + i]) + w[W_K4 + i]
        )
    qw, qx, qy, qz = w[W_NEW + 6], w[W_NEW + 7], w[W_NEW + 8], w[W_NEW + 9]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w[W_NEW + 6] = qw / n
    w[W_NEW + 7] = qx / n
    w[W_NEW + 8] = qy / n
    w[W_NEW + 9] = qz / n


@_jit_inner
def _dcm(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """rotations.quat_to_dcm, row-major: the body-to-NED rotation of a w-first unit quaternion."""
    return (
        1 - 2 * (qy * qy + qz * qz),
        2 * (qx * qy - qw * qz),
        2 * (qx * qz + qw * qy),
        2 * (qx * qy + qw * qz),
        1 - 2 * (qx * qx + qz * qz),
        2 * (qy * qz - qw * qx),
        2 * (qx * qz - qw * qy),
        2 * (qy * qz + qw * qx),
        1 - 2 * (qx * qx + qy * qy),
    )


@_jit(numba.int64(_ARR, _F64))
def sample(w: np.ndarray, landed: float) -> int:
    """Every float of a plant.PlantState into W_SAMPLE (S_* layout), with `landed` (1.0 / 0.0)
    the plant's landed flag: plant.Plant._snapshot_reference's formulas, operation for
    operation (tests/unit/test_state_sample.py checks the two bit for bit). Returns 0."""
    c = w[W_SIZE:]
    derivative_into(w, c, W_X, W_K1, True)
    s = W_SAMPLE
    o = W_OUT
    vu, vv, vw = w[W_X + 3], w[W_X + 4], w[W_X + 5]
    qw, qx, qy, qz = w[W_X + 6], w[W_X + 7], w[W_X + 8], w[W_X + 9]
    p, q, r = w[W_X + 10], w[W_X + 11], w[W_X + 12]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _dcm(qw, qx, qy, qz)
    for i in range(3):
        w[s + S_POS + i] = w[W_X + i]
        w[s + S_VEL_FRD + i] = w[W_X + 3 + i]
        w[s + S_RATES + i] = w[W_X + 10 + i]
    for i in range(4):
        w[s + S_QUAT + i] = w[W_X + 6 + i]
    w[s + S_VEL_NED] = r00 * vu + r01 * vv + r02 * vw
    w[s + S_VEL_NED + 1] = r10 * vu + r11 * vv + r12 * vw
    w[s + S_VEL_NED + 2] = r20 * vu + r21 * vv + r22 * vw
    if landed != 0.0:
        g = c[C_G]
        w[s + S_ACCEL] = 0.0
        w[s + S_ACCEL + 1] = 0.0
        w[s + S_ACCEL + 2] = 0.0
        w[s + S_SF] = -g * r20
        w[s + S_SF + 1] = -g * r21
        w[s + S_SF + 2] = -g * r22
    else:
        a0 = w[o + O_ACCEL] + q * vw - r * vv
        a1 = w[o + O_ACCEL + 1] + r * vu - p * vw
        a2 = w[o + O_ACCEL + 2] + p * vv - q * vu
        w[s + S_ACCEL] = r00 * a0 + r01 * a1 + r02 * a2
        w[s + S_ACCEL + 1] = r10 * a0 + r11 * a1 + r12 * a2
        w[s + S_ACCEL + 2] = r20 * a0 + r21 * a1 + r22 * a2
        for i in range(3):
            w[s + S_SF + i] = w[o + O_SF + i]
    # rotations.quat_to_euler (min / max written out as Python's: the first of equals wins)
    w[s + S_EULER] = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    sp = 2 * (qw * qy - qz * qx)
    sp = sp if sp < 1.0 else 1.0
    sp = sp if sp > -1.0 else -1.0
    w[s + S_EULER + 1] = math.asin(sp)
    w[s + S_EULER + 2] = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    for i in range(N_ROTORS):
        w[s + S_SPEED + i] = w[W_X + 13 + i]
        w[s + S_CURRENT + i] = w[o + O_CURRENT + i]
        w[s + S_VOLTS + i] = w[W_VOLTS + i]
        w[s + S_THRUST + i] = w[o + O_THRUST + i]
    w[s + S_BUS_V] = w[W_BUS_V]
    w[s + S_BUS_A] = w[W_BUS_A]
    charge = w[W_X + 25]
    # battery.state_of_charge
    if c[C_UNLIMITED] != 0.0:
        soc = c[C_SOC0]
    else:
        soc = c[C_SOC0] - charge / c[C_CAP]
        soc = soc if soc > 0.0 else 0.0
    w[s + S_SOC] = soc
    w[s + S_CHARGE] = charge
    return 0


@_jit(
    numba.int64(_ARR, _F64, _ARR, numba.int64, numba.float64[:, ::1], numba.int64, _F64, _F64, _F64)
)
def log_row(
    w: np.ndarray,
    landed: float,
    src: np.ndarray,
    n_src: int,
    out: np.ndarray,
    k: int,
    a: float,
    b: float,
    c: float,
) -> int:
    """A recorder's sample in one call: `sample` (the S_* floats), copied to out[k, :S_SIZE],
    then src[:n_src] (the compiled autopilot's state array: setpoints, commands), then a, b, c
    (the caller's: time, mode, arming) and `landed`. Returns 0."""
    sample(w, landed)
    for i in range(S_SIZE):
        out[k, i] = w[W_SAMPLE + i]
    for i in range(n_src):
        out[k, S_SIZE + i] = src[i]
    j = S_SIZE + n_src
    out[k, j] = a
    out[k, j + 1] = b
    out[k, j + 2] = c
    out[k, j + 3] = landed
    return 0


@_jit_inner
def terminal_voltage(c: np.ndarray, charge_used_ah: float, current_a: float) -> float:
    """Battery terminal voltage (V): battery.state_of_charge, cell_ocv_v, terminal_voltage_v."""
    soc0 = c[C_SOC0]
    if c[C_UNLIMITED] != 0.0:
        soc = soc0
    else:
        soc = max(0.0, soc0 - charge_used_ah / c[C_CAP])
    n = int(c[C_N_OCV])
    xs = c[C_OCV : C_OCV + n]
    ys = c[C_OCV + n : C_OCV + 2 * n]
    if soc < xs[0]:  # below the table: linear to 0 V at SoC 0
        ocv = ys[0] * soc / xs[0] if soc > 0.0 else 0.0
    elif soc >= xs[n - 1]:
        ocv = ys[n - 1]
    else:
        k = 1
        while xs[k] <= soc:  # bisect_right
            k += 1
        x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
        ocv = y0 + (y1 - y0) * (soc - x0) / (x1 - x0)
    return max(0.0, c[C_CELLS] * ocv - current_a * c[C_RINT])


@_jit_inner
def _tick_once(w: np.ndarray, c: np.ndarray, cmd: tuple[float, ...]) -> int:
    """One physics tick of the plant held in `w` with the 12 speed commands (rad/s, already
    checked); returns LIFTOFF | TOUCHDOWN | CUTOFF flags. plant.PythonCore.step, step for step."""
    x = w[W_X : W_X + N_STATE]
    new = w[W_NEW : W_NEW + N_STATE]
    events = 0
    dt = c[C_DT]

    # The battery and its cutoff (plant.PythonCore.step).
    if w[W_CUTOFF] != 0.0:
        bus_v = 0.0
    else:
        bus_v = terminal_voltage(c, x[25], w[W_BUS_A])
        if bus_v < c[C_CUTOFF_V]:
            w[W_UNDER] += 1.0
            if w[W_UNDER] > c[C_CUTOFF_TICKS]:  # held under for C_CUTOFF_TICKS ticks
                w[W_CUTOFF] = 1.0
                w[W_CUTOFF_AT_V] = bus_v
                for i in range(N_ROTORS):
                    w[W_MODE + i] = FREEWHEEL
                bus_v = 0.0
                events = CUTOFF
        else:
            w[W_UNDER] = 0.0
    w[W_BUS_V] = bus_v

    # ESC speed loops (esc.EscBank.update), nothing to drive with once cut off.
    kp, ki, kd_dt = c[C_KP], c[C_KI], c[C_KD_DT]
    mk, ri = c[C_MK], c[C_MR] * c[C_ILIM]
    cut = w[W_CUTOFF] != 0.0
    for i in range(N_ROTORS):
        wi = x[13 + i]
        if cut:
            w[W_VOLTS + i] = 0.0
            w[W_LAST_W + i] = wi
            continue
        acc = w[W_INTEG + i]
        e = cmd[i] * w[W_CMD_SCALE + i] - wi
        v = kp * e + ki * acc - kd_dt * (wi - w[W_LAST_W + i])
        kw = mk * wi
        hi = kw + ri
        if hi > bus_v:
            hi = bus_v
        lo = kw - ri
        if v > hi:
            v = hi
            if e < 0.0:
                w[W_INTEG + i] = acc + e * dt
        elif v < lo or v < 0.0:
            v = lo if lo > 0.0 else 0.0
            if e > 0.0:
                w[W_INTEG + i] = acc + e * dt
        else:
            w[W_INTEG + i] = acc + e * dt
        w[W_VOLTS + i] = v
        w[W_LAST_W + i] = wi

    # RK4 and the ground (plant.PythonCore.step).
    lift = True
    if w[W_LANDED] != 0.0:
        d = w[W_K1 : W_K1 + N_STATE]
        derivative_into(w, c, W_X, W_K1, False)
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        a_down = (
            2 * (qx * qz - qw * qy) * d[3]
            + 2 * (qy * qz + qw * qx) * d[4]
            + (1 - 2 * (qx * qx + qy * qy)) * d[5]
        )
        lift = a_down < 0.0
    if not lift:
        rk4_into(w, c, dt)
        for i in range(13):
            new[i] = x[i]
    else:
        if w[W_LANDED] != 0.0:
            w[W_LANDED] = 0.0
            events |= LIFTOFF
        rk4_into(w, c, dt)
        qw, qx, qy, qz = new[6], new[7], new[8], new[9]
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        # dynamics.gear_drop_m: the lowest skid end below the level-landed gear plane
        drop = abs(r20) * c[C_GEAR_A] + abs(r21) * c[C_GEAR_B] - (1.0 - r22) * c[C_GEAR_H]
        if new[2] + drop > 0.0 and (
            new[2] > 0.0 or r20 * new[3] + r21 * new[4] + r22 * new[5] > 0.0
        ):
            _touch_down(w, c, new, drop)
            events |= TOUCHDOWN
    for i in range(N_ROTORS):
        if w[W_MODE + i] == STUCK:
            new[13 + i] = w[W_STUCK + i]
        elif new[13 + i] < 0.0:
            new[13 + i] = 0.0
    w[W_BUS_A] = (new[25] - x[25]) * 3600.0 / dt
    for i in range(N_STATE):
        x[i] = new[i]
    return events


@_jit_inner
def _touch_down(w: np.ndarray, c: np.ndarray, new: np.ndarray, drop: float) -> None:
    """plant.PythonCore._touch_down: stop the vehicle on its gear, settled level about its
    heading or, beyond a tip-over limit, held tipped at the attitude it hit with."""
    vu, vv, vw = new[3], new[4], new[5]
    qw, qx, qy, qz = new[6], new[7], new[8], new[9]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _dcm(qw, qx, qy, qz)
    w[W_V_DOWN] = r20 * vu + r21 * vv + r22 * vw
    v_n = r00 * vu + r01 * vv + r02 * vw
    v_e = r10 * vu + r11 * vv + r12 * vw
    # rotations.quat_to_euler
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    sp = 2 * (qw * qy - qz * qx)
    sp = sp if sp < 1.0 else 1.0
    sp = sp if sp > -1.0 else -1.0
    pitch = math.asin(sp)
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    side = math.cos(yaw) * v_e - math.sin(yaw) * v_n
    tipped = abs(roll) > c[C_TIP_BANK] or abs(pitch) > c[C_TIP_PITCH] or abs(side) > c[C_TIP_SIDE]
    w[W_TIPPED] = 1.0 if tipped else 0.0
    w[W_ROLL] = roll
    w[W_PITCH] = pitch
    w[W_SIDE] = side
    for i in range(3, 6):
        new[i] = 0.0
    for i in range(10, 13):
        new[i] = 0.0
    if tipped:
        new[2] = -drop
    else:
        new[2] = 0.0
        new[6] = math.cos(yaw / 2)
        new[7] = 0.0
        new[8] = 0.0
        new[9] = math.sin(yaw / 2)
    w[W_LANDED] = 1.0


@_jit_inner
def _fold_digest(w: np.ndarray) -> None:
    """Count the tick and fold the plant's state into the running digest (module docstring):
    the 50 words x, ESC integrators and last speeds (contiguous from W_X), the battery
    current, the landed flag, the tick, the cutoff latch and the ticks under the cutoff
    voltage, each as its float64 bit pattern."""
    w[W_TICK] += 1.0
    u = w.view(np.uint64)
    acc = np.uint64(0)
    k = _GOLDEN
    for i in range(W_X, W_LAST_W + N_ROTORS):
        acc += u[i] * k
        k += _GOLDEN_2
    acc += u[W_BUS_A] * k
    k += _GOLDEN_2
    acc += u[W_LANDED] * k
    k += _GOLDEN_2
    acc += u[W_TICK] * k
    k += _GOLDEN_2
    acc += u[W_CUTOFF] * k
    k += _GOLDEN_2
    acc += u[W_UNDER] * k
    z = u[W_DIGEST] ^ acc
    z = (z ^ (z >> np.uint64(30))) * _MIX_1
    z = (z ^ (z >> np.uint64(27))) * _MIX_2
    u[W_DIGEST] = z ^ (z >> np.uint64(31))


@_jit(numba.int64(_ARR, *([_F64] * N_ROTORS)))
def tick(
    w: np.ndarray,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    c9: float,
    c10: float,
    c11: float,
) -> int:
    """One physics tick with the 12 speed commands (rad/s, already checked), digest folded;
    returns LIFTOFF | TOUCHDOWN | CUTOFF flags. The constants are the tail of `w` (from W_SIZE): one
    array argument less to unbox a call (60 ns of a 1.8 us step)."""
    c = w[W_SIZE:]
    events = _tick_once(w, c, (c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11))
    _fold_digest(w)
    return events


@_jit(numba.int64(_ARR, numba.int64, *([_F64] * N_ROTORS)))
def tick_n(
    w: np.ndarray,
    n: int,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    c9: float,
    c10: float,
    c11: float,
) -> int:
    """Up to n ticks of `tick` with the same commands, stopping after the first tick that has
    events (so that each event is reported at its own tick); returns ticks_done << DONE_SHIFT |
    flags (bit 2, TAP_FULL, is `tick_n_tap`'s only)."""
    c = w[W_SIZE:]
    cmd = (c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11)
    for i in range(n):
        events = _tick_once(w, c, cmd)
        _fold_digest(w)
        if events:
            return ((i + 1) << DONE_SHIFT) | events
    return n << DONE_SHIFT


# --- the log tap: a recorder's state samples, written by the compiled tick loop ----------------
# A tap is one float64 array: a header (T_*), then T_CAP rows of T_WIDTH floats. After every tick
# whose number is a multiple of T_PERIOD, `tick_n_tap` writes a row: the S_* sample, then
# src[:T_NSRC] (the compiled autopilot's state array), then the time (us), src[T_MODE],
# src[T_MODE + 1] (the vehicle's mode and arming), the landed flag and the running digest (its
# uint64 bit pattern). The reader empties the tap by setting T_COUNT back to 0.
T_COUNT = 0  # rows written
T_CAP = 1  # rows the tap holds
T_PERIOD = 2  # ticks between rows
T_WIDTH = 3  # floats a row
T_NSRC = 4
T_MODE = 5
T_DT_US = 6  # the tick's length (us)
T_LAST_MODE = 7  # the mode of the last row written
T_MODE_ROW = 8  # the first row whose mode differs from the row before it, since the reader last
# set this back to -1 (-1: none)
T_ROWS = 10  # where the first row starts
TAP_FULL = 4  # in tick_n_tap's result: the tap is full (the reader must empty it)


@_jit_inner
def _tap_write(w: np.ndarray, tap: np.ndarray, src: np.ndarray) -> bool:
    """One row (see above) at the end of the tap; True once the tap is full (a full tap takes
    no row: nothing is written past its end)."""
    k = int(tap[T_COUNT])
    if k >= int(tap[T_CAP]):
        return True
    landed = w[W_LANDED]
    sample(w, landed)
    o = T_ROWS + k * int(tap[T_WIDTH])
    for i in range(S_SIZE):
        tap[o + i] = w[W_SAMPLE + i]
    o += S_SIZE
    n = int(tap[T_NSRC])
    for i in range(n):
        tap[o + i] = src[i]
    o += n
    m = int(tap[T_MODE])
    tap[o] = w[W_TICK] * tap[T_DT_US]
    if src[m] != tap[T_LAST_MODE]:
        tap[T_LAST_MODE] = src[m]
        if tap[T_MODE_ROW] < 0.0:
            tap[T_MODE_ROW] = k
    tap[o + 1] = src[m]
    tap[o + 2] = src[m + 1]
    tap[o + 3] = landed
    tap[o + 4] = w[W_DIGEST]  # the bit pattern as it lies (a float64 view of the uint64)
    tap[T_COUNT] = k + 1
    return k + 1 >= int(tap[T_CAP])


@_jit(numba.int64(_ARR, _ARR, _ARR, numba.int64, *([_F64] * N_ROTORS)))
def tick_n_tap(
    w: np.ndarray,
    tap: np.ndarray,
    src: np.ndarray,
    n: int,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    c9: float,
    c10: float,
    c11: float,
) -> int:
    """`tick_n` that also writes the tap's rows where due; it stops after a tick with events
    or after the row that fills the tap. Returns ticks_done << DONE_SHIFT | TAP_FULL | flags."""
    c = w[W_SIZE:]
    cmd = (c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11)
    period = tap[T_PERIOD]
    for i in range(n):
        events = _tick_once(w, c, cmd)
        _fold_digest(w)
        if w[W_TICK] % period == 0.0 and _tap_write(w, tap, src):
            events |= TAP_FULL
        if events:
            return ((i + 1) << DONE_SHIFT) | events
    return n << DONE_SHIFT


class NumbaCore:
    """A plant's state in one work array, stepped by the compiled `tick` (see plant.Core)."""

    def __init__(self, params: Params, model: Model) -> None:
        const = plant_const(params, model)
        self.work = np.zeros(W_SIZE + const.size)  # the state, then the constants
        self.work[W_SIZE:] = const
        self.const = self.work[W_SIZE:]
        self.work[W_X + dynamics.X_QUAT] = 1.0
        self.work[W_SCALE : W_SCALE + N_ROTORS] = 1.0
        self.work[W_CMD_SCALE : W_CMD_SCALE + N_ROTORS] = 1.0
        self.work[W_LANDED] = 1.0
        b = params.battery
        self.work[W_BUS_V] = terminal_voltage_v(b, b.initial_soc, 0.0)
        self.work.view(np.uint64)[W_DIGEST] = DIGEST_SEED
        self._ki = params.esc.active().ki_v_per_rad
        self.step = functools.partial(entry_point(tick), self.work)
        self.step_n = functools.partial(entry_point(tick_n), self.work)
        self._sample = functools.partial(entry_point(sample), self.work)
        # (landed, src, n_src, out, k, a, b, c): the kernel function log_row on this plant
        self.log_row = functools.partial(entry_point(log_row), self.work)
        self._sample_row = self.work[W_SAMPLE : W_SAMPLE + S_SIZE]  # a view, made once
        self._bits = self.work.view(np.uint64)  # the digest's slot as its bit pattern

    def attach_tap(self, tap: np.ndarray | None, src: np.ndarray | None = None) -> None:
        """Step with `tick_n_tap` on `tap` and `src` from now on (see T_*); None: without."""
        self.step_n_tap = (
            None if tap is None else functools.partial(entry_point(tick_n_tap), self.work, tap, src)
        )

    step_n_tap: Any = None  # (n, *cmd) -> ticks_done << DONE_SHIFT | TAP_FULL | flags (a tap)

    @property
    def tick_float(self) -> float:
        """The tick the digest counts (the tap's rows are due at its multiples)."""
        return float(self.work[W_TICK])

    def sample(self, landed: float) -> list[float]:
        """PlantState's floats in field order (S_* layout) from one compiled call; `landed`
        is the plant's landed flag as 1.0 / 0.0."""
        self._sample(landed)
        return self._sample_row.tolist()  # type: ignore[no-any-return]

    track_digest = True  # folded in every compiled tick (about 30 ns): never off

    @property
    def digest(self) -> int:
        return int(self._bits[W_DIGEST])

    def digest_reader(self) -> Any:
        """A function of no arguments that returns `digest` (~0.1 us a call)."""
        return functools.partial(self._bits.item, W_DIGEST)

    def restart_digest(self, tick: int) -> None:
        self.work.view(np.uint64)[W_DIGEST] = DIGEST_SEED
        self.work[W_TICK] = float(tick)

    @property
    def x(self) -> list[float]:
        return self.work[W_X : W_X + N_STATE].tolist()  # type: ignore[no-any-return]

    @x.setter
    def x(self, value: list[float]) -> None:
        self.work[W_X : W_X + N_STATE] = value

    @property
    def landed(self) -> bool:
        return bool(self.work[W_LANDED])

    @property
    def bus_v(self) -> float:
        return float(self.work[W_BUS_V])

    @property
    def bus_current_a(self) -> float:
        return float(self.work[W_BUS_A])

    @property
    def last_volts(self) -> list[float]:
        return self.work[W_VOLTS : W_VOLTS + N_ROTORS].tolist()  # type: ignore[no-any-return]

    @property
    def v_down(self) -> float:
        return float(self.work[W_V_DOWN])

    @property
    def cut_off(self) -> bool:
        return bool(self.work[W_CUTOFF])

    @property
    def cutoff_at_v(self) -> float:
        return float(self.work[W_CUTOFF_AT_V])

    @property
    def contact(self) -> tuple[bool, float, float, float]:
        w = self.work
        return bool(w[W_TIPPED]), float(w[W_ROLL]), float(w[W_PITCH]), float(w[W_SIDE])

    def set_failures(
        self,
        modes: tuple[int, ...],
        scales: tuple[float, ...],
        stuck_speed: list[float],
        cmd_scales: tuple[float, ...],
    ) -> None:
        w = self.work
        w[W_MODE_REQ : W_MODE_REQ + N_ROTORS] = modes
        if not w[W_CUTOFF]:  # unpowered: every motor freewheels whatever failed
            w[W_MODE : W_MODE + N_ROTORS] = modes
        w[W_SCALE : W_SCALE + N_ROTORS] = scales
        w[W_STUCK : W_STUCK + N_ROTORS] = stuck_speed
        w[W_CMD_SCALE : W_CMD_SCALE + N_ROTORS] = cmd_scales

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        self.work[W_WIND : W_WIND + 3] = wind_ned_m_s

    def reset(self, x: list[float], landed: bool, speeds: list[float], volts: list[float]) -> None:
        w = self.work
        w[W_X : W_X + N_STATE] = x
        w[W_LANDED] = 1.0 if landed else 0.0
        w[W_LAST_W : W_LAST_W + N_ROTORS] = speeds
        w[W_INTEG : W_INTEG + N_ROTORS] = [v / self._ki if self._ki > 0 else 0.0 for v in volts]
        w[W_BUS_A] = 0.0
        w[W_UNDER] = 0.0
        if w[W_CUTOFF]:  # a fresh pack (the charge used restarts at 0): connected again
            w[W_CUTOFF] = 0.0
            w[W_MODE : W_MODE + N_ROTORS] = w[W_MODE_REQ : W_MODE_REQ + N_ROTORS]

    def esc_state(self) -> tuple[list[float], list[float]]:
        w = self.work
        return w[W_INTEG : W_INTEG + N_ROTORS].tolist(), w[W_LAST_W : W_LAST_W + N_ROTORS].tolist()

    def outputs(self) -> dynamics.Outputs:
        w = self.work
        derivative_into(w, self.const, W_X, W_K1, True)
        o = w[W_OUT : W_OUT + 52].tolist()
        return dynamics.Outputs(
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


class NumbaKernel:
    """The compiled kernel: `make_core` gives the plant its whole tick in one numba call;
    `rk4_step` is one RK4 step of the same dynamics on a state list (for tests and analysis)."""

    name = "numba"

    def make_core(self, params: Params, model: Model) -> NumbaCore:
        return NumbaCore(params, model)

    def rk4_step(self, x: list[float], u: StepInputs, m: Model, dt_s: float) -> list[float]:
        w = _work_for(x, u)
        rk4_into(w, model_const(m), dt_s)
        return w[W_NEW : W_NEW + N_STATE].tolist()  # type: ignore[no-any-return]

    def derivative(self, x: list[float], u: StepInputs, m: Model) -> list[float]:
        w = _work_for(x, u)
        derivative_into(w, model_const(m), W_X, W_K1, False)
        return w[W_K1 : W_K1 + N_STATE].tolist()  # type: ignore[no-any-return]


def _work_for(x: list[float], u: StepInputs) -> np.ndarray:
    """A work array holding state x and inputs u."""
    w = np.zeros(W_SIZE)
    w[W_X : W_X + N_STATE] = x
    w[W_VOLTS : W_VOLTS + N_ROTORS] = u.motor_v
    w[W_MODE : W_MODE + N_ROTORS] = u.mode
    w[W_SCALE : W_SCALE + N_ROTORS] = u.thrust_scale
    w[W_WIND : W_WIND + 3] = u.wind_ned_m_s
    w[W_BUS_V] = u.bus_v
    return w
