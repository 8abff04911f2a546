"""The autopilot, compiled (numba): the truth read, the motor monitor, the geofence test, the
50 Hz position loop, the 250 Hz vertical, attitude and rate loops and the allocator.

This is the autopilot's one implementation. Its functions are plain Python under numba's
`NUMBA_DISABLE_JIT=1` (for debugging and coverage; tests/unit/test_autopilot_kernel.py runs them
that way in a subprocess and finds the same flight within 1e-9).

Everything one tick reads or writes lives in one float64 array (`s`, layout `S_*` below): the
loops' state, the flight modes' setpoints, the gains, the allocator's rows, the monitor's timers.
The typed interface over it is `sitl.autopilot.control.Cascade` (setpoints and loop outputs as
properties; `shaping.Reference1` / `Reference2`, `pid.Pid`, `truth.Truth`, `motors.MotorMonitor`
and `allocator.Allocator` are views of its blocks). The vehicle's one compiled entry is
`step(s, x, y, est, cov, op, a, b)` (`STEP`: without the dispatcher; `op` an `Op`, its result a
count plus `StepResult` flags), with an explicit signature, cached on disk. Per autopilot tick
the vehicle calls OP_PRE (the estimator's tick on the sensors' outputs `y`; the loops' view from
the estimate `est` or, with AHRS_EKF_TYPE 10, the plant state `x`; the fence test, the monitor)
and, after its flight-mode logic, OP_POST (the position loop when due, the 250 Hz loops, the
allocator: the 12 commands in S_CMD); in steady GUIDED flight OP_STEADY does the whole tick. The
loop functions (`sqrt_controller`, `ref*_update`, `pid_update`, `allocate`) are also called
directly by the views' methods.

The plant state `x` is read through sitl.physics.layout's names (X_QUAT, ...); frames, angle
wrapping and the ZYX kinematics are sitl.rotations' functions. sitl/autopilot/__init__.py
stamps numba's cache of this file with those two files' sources as well, so that an edit of
either recompiles the kernel.
"""

from __future__ import annotations

import enum
import functools
import math
from typing import Any

import numba
import numpy as np

from sitl.autopilot.estimator_layout import E_POS, E_QUAT, E_RATES_LPF, E_VEL, EkfType
from sitl.autopilot.navigation import estimator_needs_python, estimator_tick
from sitl.jitcache import entry_point
from sitl.physics.layout import X_CHARGE, X_MOTOR, X_POS, X_QUAT, X_RATES, X_VEL
from sitl.rotations import (
    body_rates_to_euler_rates,
    body_to_ned,
    dcm_of,
    euler_of,
    euler_rates_to_body_rates,
    ned_to_heading,
    wrap_pi,
)

N = 12

# --- layout of `s` ----------------------------------------------------------------------------
# Reference1 blocks: x, v, a, p, accel, vmax_up, vmax_dn
R1_X, R1_V, R1_A, R1_P, R1_ACCEL, R1_VUP, R1_VDN = range(7)
R1_SIZE = 7
# Reference2 block: n, e, vn, ve, an, ae, p, accel, speed, jerk, kv
R2_N, R2_E, R2_VN, R2_VE, R2_AN, R2_AE, R2_P, R2_ACCEL, R2_SPEED, R2_JERK, R2_KV = range(11)
R2_SIZE = 11
# Pid blocks: kp, ki, kd, imax, out_max, integ, last_meas, primed
P_KP, P_KI, P_KD, P_IMAX, P_OUT, P_INTEG, P_LAST, P_PRIMED = range(8)
P_SIZE = 8

S_REF_Z = 0
S_REF_ROLL = S_REF_Z + R1_SIZE
S_REF_PITCH = S_REF_ROLL + R1_SIZE
S_REF_YAW = S_REF_PITCH + R1_SIZE
S_REF_XY = S_REF_YAW + R1_SIZE
S_PID_VN = S_REF_XY + R2_SIZE
S_PID_VE = S_PID_VN + P_SIZE
S_PID_VZ = S_PID_VE + P_SIZE
S_PID_P = S_PID_VZ + P_SIZE
S_PID_Q = S_PID_P + P_SIZE
S_PID_R = S_PID_Q + P_SIZE
_o = S_PID_R + P_SIZE
S_ANG_I = _o  # 3
S_VZ_TARGET = _o + 3
S_ACCEL_NE = _o + 4  # 2
S_LEAN = _o + 6  # 2
S_THRUST = _o + 8
S_MOMENTS = _o + 9  # 3
S_CMD = _o + 12  # 12
_o = S_CMD + N
S_ROLL_CMD, S_PITCH_CMD, S_YAW_CMD, S_YAW_RATE_CMD = _o, _o + 1, _o + 2, _o + 3
S_THROTTLE_CMD, S_CLIMB_CMD, S_ALT_CMD = _o + 4, _o + 5, _o + 6
S_POS_T = _o + 7  # 2
S_HAS_POS_T = _o + 9  # 1.0: pos_target set
S_VEL_FF = _o + 10  # 2
S_XY_SPEED = _o + 12
S_XY_MODE, S_Z_MODE, S_YAW_MODE = _o + 13, _o + 14, _o + 15  # XyMode, ZMode, YawMode codes
S_PAPER = _o + 16
S_HOVER_N = _o + 17
S_T_MAX_NOMINAL = _o + 18
_o = _o + 19
# allocator outputs
S_SAT_RP, S_SAT_YAW, S_SAT_HI, S_SAT_LO = _o, _o + 1, _o + 2, _o + 3
S_YAW_SCALE, S_RP_SCALE, S_THRUST_OUT = _o + 4, _o + 5, _o + 6
_o = _o + 7
# truth: n e d vn ve vd roll pitch yaw p q r cos_tilt, then the charge used (Ah)
S_TRUTH = _o
T_N, T_E, T_D, T_VN, T_VE, T_VD, T_ROLL, T_PITCH, T_YAW, T_P, T_Q, T_R, T_COS = range(13)
S_CHARGE = S_TRUTH + 13
_o = S_CHARGE + 1
# constants: timing, inertia, gains the loops read from AutopilotParams
S_DT, S_DT_POS, S_G, S_IXX, S_IYY, S_IZZ = _o, _o + 1, _o + 2, _o + 3, _o + 4, _o + 5
S_POSXY_P, S_ANGLE_MAX, S_POSZ_P = _o + 6, _o + 7, _o + 8
S_PILOT_DN, S_PILOT_UP = _o + 9, _o + 10
S_ANG_RLL_P, S_ANG_PIT_P, S_ANG_YAW_P = _o + 11, _o + 12, _o + 13
S_PAPER_K = _o + 14  # 9: PAPER_TABLE1 roll, pitch, yaw (kp, ki, kd)
_o = S_PAPER_K + 9
# allocator rows: per rotor u, roll, pitch, yaw, t_min, t_max, 1/k, alive (1.0) / dead (0.0)
S_A_U = _o
S_A_L = S_A_U + N
S_A_M = S_A_L + N
S_A_N = S_A_M + N
S_A_TMIN = S_A_N + N
S_A_TMAX = S_A_TMIN + N
S_A_INVK = S_A_TMAX + N
S_A_ALIVE = S_A_INVK + N
S_A_WMIN = S_A_ALIVE + N
S_A_WMAX = S_A_WMIN + 1
S_A_BASE = S_A_WMAX + 1  # scratch: base, rp, t (12 each)
S_A_RP = S_A_BASE + N
S_A_T = S_A_RP + N
_o = S_A_T + N
# motor monitor
S_MON_TIMER = _o
S_MON_LAST = S_MON_TIMER + N
S_MON_FLAGS = S_MON_LAST + N
S_MON_NEW = S_MON_FLAGS + N  # 1.0 / -1.0 for a rotor found failed / recovered by the last ap_pre
S_MON_PRIMED = S_MON_NEW + N
S_MON_ERR, S_MON_HOLD = S_MON_PRIMED + 1, S_MON_PRIMED + 2
# geofence: home (NED, m), FENCE_ALT_MAX, FENCE_RADIUS (the vehicle's failsafe check reads the
# breach flag that ap_pre returns)
S_HOME = S_MON_HOLD + 1  # 3
S_FENCE_ALT, S_FENCE_R = S_HOME + 3, S_HOME + 4
# what OP_STEADY needs to know it may run the whole tick (the vehicle keeps these current)
S_BATT_QUIET = S_FENCE_R + 1  # charge used (Ah) below which no battery threshold is reached
S_FENCE_ON = S_BATT_QUIET + 1  # FENCE_ENABLE
S_FENCE_FS = S_FENCE_ON + 1  # 1.0 while the fence failsafe is active
S_WP_RADIUS = S_FENCE_FS + 1  # WPNAV_RADIUS (m), for facing the target
# the vehicle's flight mode number and arming (1.0 / 0.0), kept here by the vehicle for compiled
# readers (a recorder's log tap, sitl.physics.kernel.tick_n_tap); no function here reads them
S_MODE, S_ARMED = S_WP_RADIUS + 1, S_WP_RADIUS + 2
S_EKF_TYPE = S_ARMED + 1  # AHRS_EKF_TYPE (an EkfType): what S_TRUTH is read from
S_BATT_AH = S_EKF_TYPE + 1  # charge used (Ah) at the last tick: its change, COMPASS_MOT's current
S_MOTCT = S_BATT_AH + 1  # COMPASS_MOTCT
S_EST_SEEN = S_MOTCT + 1  # the estimator's word as the vehicle's checks saw it (navigation.py)
S_EKF_WATCH = S_EST_SEEN + 1  # 1.0 while ekf_check counts: the vehicle sees every tick
S_FS_EKF_R2 = S_EKF_WATCH + 1  # FS_EKF_THRESH squared (a test ratio; 0 = off)
S_SIZE = S_FS_EKF_R2 + 1


class XyMode(enum.IntEnum):
    """The horizontal loop's input (its code at S_XY_MODE)."""

    ANGLE = 0  # roll/pitch targets given directly (pilot, or the horizontal loop open)
    POSITION = 1  # position target and/or velocity feed-forward


class ZMode(enum.IntEnum):
    """The vertical loop's input (its code at S_Z_MODE)."""

    THROTTLE = 0  # collective fraction given directly
    CLIMB = 1  # climb rate given (the reference integrates it)
    ALTITUDE = 2  # altitude target


class YawMode(enum.IntEnum):
    """The heading loop's input (its code at S_YAW_MODE)."""

    ANGLE = 0
    RATE = 1


# (The modes are stored in `s` as floats; compiled code compares `int(s[i])` with a member,
# since numba has no float <-> IntEnum cast, and writes a member's `.value`.)


class Op(enum.IntEnum):
    """What `step` does (one function: a warm start loads one entry; a member is a constant)."""

    PRE = 0  # truth, then the monitor when armed: returns how many rotors failed or recovered
    POST = 1  # integrators held if landed, position loop if due, 250 Hz loops, allocator
    POSITION = 2  # the position loop alone
    STEADY = 4  # a whole GUIDED tick when the vehicle's logic has nothing to do (`step`)
    FACE_TARGET = 5  # face_target alone (the flight modes' heading towards the target)
    TRUTH = 6  # S_TRUTH read now (estimate or plant, by AHRS_EKF_TYPE), the estimator not stepped


class StepResult(enum.IntEnum):
    """Flags added to `step`'s result: below FENCE_OUT, rotors OP_PRE found failed or healthy."""

    COUNT_MASK = 255  # the rotor count's bits
    FENCE_OUT = 256  # the vehicle is outside the geofence
    # OP_STEADY: the tick needs the vehicle's Python (only OP_PRE's part was done)
    NEEDS_PYTHON = 1 << 16


OP_PRE, OP_POST, OP_POSITION = Op.PRE, Op.POST, Op.POSITION
OP_STEADY, OP_FACE_TARGET, OP_TRUTH = Op.STEADY, Op.FACE_TARGET, Op.TRUTH
FENCE_OUT, NEEDS_PYTHON = StepResult.FENCE_OUT, StepResult.NEEDS_PYTHON

_F64 = numba.float64
_ARR = numba.float64[::1]
_MAT = numba.float64[:, ::1]
NO_ARR = np.zeros(1)  # the x, y or est argument of a call that does not read it
NO_COV = np.zeros((1, 1))  # ... and the cov argument
_jit: Any = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")

_DEG = math.pi / 180.0
_YAW_ERR_MAX = 45.0 * _DEG  # YAW_ERR_MAX


@_jit
def sqrt_controller(err: float, p: float, accel: float, dt: float) -> float:
    if accel <= 0.0:
        v = p * err
    elif p <= 0.0:
        v = math.copysign(math.sqrt(2.0 * accel * abs(err)), err)
    else:
        lin = accel / (p * p)
        if err > lin:
            v = math.sqrt(2.0 * accel * (err - 0.5 * lin))
        elif err < -lin:
            v = -math.sqrt(2.0 * accel * (-err - 0.5 * lin))
        else:
            v = p * err
    lim = abs(err) / dt
    return lim if v > lim else (-lim if v < -lim else v)


@_jit
def ref1_update(r: np.ndarray, target: float, dt: float, v_ff: float) -> None:
    """Move the shaped 1-D setpoint block `r` (R1_*: position x, rate v, acceleration a for
    feed-forward) towards `target` with the target rate `v_ff` (a pilot's rate command): the
    closing speed of `sqrt_controller`, limited to [-vmax_dn, vmax_up], reached with at most
    `accel`; it never overshoots the target."""
    vd = v_ff + sqrt_controller(target - r[R1_X], r[R1_P], r[R1_ACCEL], dt)
    if vd > r[R1_VUP]:
        vd = r[R1_VUP]
    elif vd < -r[R1_VDN]:
        vd = -r[R1_VDN]
    dv_max = r[R1_ACCEL] * dt
    dv = vd - r[R1_V]
    if dv > dv_max:
        dv = dv_max
    elif dv < -dv_max:
        dv = -dv_max
    r[R1_A] = dv / dt
    r[R1_V] += dv
    r[R1_X] += r[R1_V] * dt


@_jit
def pid_update(
    c: np.ndarray,
    target: float,
    meas: float,
    dt: float,
    ff: float,
    hold_hi: bool,
    hold_lo: bool,
) -> float:
    """A scalar PID on the block `c` (P_*): output = ff + kp e + integ - kd d(meas)/dt
    (derivative on measurement, none on the first call after a reset), clamped to +-out_max;
    the integrator is clamped to +-imax and does not grow in a direction its actuator is
    saturated (hold_hi / hold_lo: anti-windup)."""
    err = target - meas
    d = 0.0
    kd = c[P_KD]
    if c[P_PRIMED] != 0.0 and kd != 0.0:
        d = -kd * (meas - c[P_LAST]) / dt
    c[P_LAST] = meas
    c[P_PRIMED] = 1.0
    ki = c[P_KI]
    if ki != 0.0:
        step = ki * err * dt
        if not ((step > 0.0 and hold_hi) or (step < 0.0 and hold_lo)):
            i = c[P_INTEG] + step
            lim = c[P_IMAX]
            c[P_INTEG] = lim if i > lim else (-lim if i < -lim else i)
    out = ff + c[P_KP] * err + c[P_INTEG] + d
    lim = c[P_OUT]
    return lim if out > lim else (-lim if out < -lim else out)


@_jit
def ref2_update(
    r: np.ndarray, has_t: bool, tn: float, te: float, dt: float, vn_ff: float, ve_ff: float
) -> None:
    """Move the horizontal reference block `r` (R2_* layout; m, m/s, m/s^2 north and east)
    towards the target (tn, te) when `has_t`, else at the velocity (vn_ff, ve_ff): speed,
    acceleration and jerk limited as vectors. The acceleration follows kv x the velocity
    shortfall (a first-order velocity response, time constant 1/kv) within `accel` and changes
    at most `jerk` per second, so that the lean angle it becomes can be flown (ArduCopter limits
    the jerk the same way: PSC_JERK_XY)."""
    if has_t:
        en, ee = tn - r[R2_N], te - r[R2_E]
        dist = math.hypot(en, ee)
        # decelerate early enough for the jerk-limited acceleration to follow
        sc = sqrt_controller(dist, r[R2_P], 0.5 * r[R2_ACCEL], dt) if dist > 1e-9 else 0.0
        vdn = vn_ff + (sc * en / dist if dist > 1e-9 else 0.0)
        vde = ve_ff + (sc * ee / dist if dist > 1e-9 else 0.0)
    else:
        vdn, vde = vn_ff, ve_ff
    sp = math.hypot(vdn, vde)
    speed = r[R2_SPEED]
    if sp > speed:
        vdn *= speed / sp
        vde *= speed / sp
    kv = r[R2_KV]
    adn, ade = kv * (vdn - r[R2_VN]), kv * (vde - r[R2_VE])
    a = math.hypot(adn, ade)
    accel = r[R2_ACCEL]
    if a > accel:
        adn *= accel / a
        ade *= accel / a
    jn, je = adn - r[R2_AN], ade - r[R2_AE]
    j = math.hypot(jn, je)
    jmax = r[R2_JERK] * dt
    if j > jmax:
        jn *= jmax / j
        je *= jmax / j
    r[R2_AN] += jn
    r[R2_AE] += je
    r[R2_VN] += r[R2_AN] * dt
    r[R2_VE] += r[R2_AE] * dt
    r[R2_N] += r[R2_VN] * dt
    r[R2_E] += r[R2_VE] * dt


@_jit
def read_truth(s: np.ndarray, x: np.ndarray) -> None:
    """The autopilot's view of the vehicle from the plant state `x` (sitl.physics.layout's
    STATE) into S_TRUTH: NED position (m) and velocity (m/s, the body velocity rotated by the
    attitude: `rotations.dcm_of`), ZYX Euler angles (rad, `rotations.euler_of`), FRD body rates
    (rad/s), cos_tilt = R[2][2]; and the charge used (Ah) into S_CHARGE."""
    vu, vv, vw = x[X_VEL], x[X_VEL + 1], x[X_VEL + 2]
    qw, qx, qy, qz = x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3]
    rot = dcm_of(qw, qx, qy, qz)
    roll, pitch, yaw = euler_of(qw, qx, qy, qz)
    t = S_TRUTH
    s[t + T_N], s[t + T_E], s[t + T_D] = x[X_POS], x[X_POS + 1], x[X_POS + 2]
    s[t + T_VN], s[t + T_VE], s[t + T_VD] = body_to_ned(rot, vu, vv, vw)
    s[t + T_ROLL], s[t + T_PITCH], s[t + T_YAW] = roll, pitch, yaw
    s[t + T_P], s[t + T_Q], s[t + T_R] = x[X_RATES], x[X_RATES + 1], x[X_RATES + 2]
    s[t + T_COS] = rot[8]
    s[S_CHARGE] = x[X_CHARGE]


@_jit
def read_estimate(s: np.ndarray, x: np.ndarray, est: np.ndarray) -> None:
    """`read_truth` from the estimate: position, velocity and attitude of the EKF, the rates
    its filtered gyro minus the estimated bias (E_RATES_LPF, as ArduCopter's rate loop reads
    its low-passed gyro); the charge used still from the plant (the battery monitor)."""
    qw, qx, qy, qz = est[E_QUAT], est[E_QUAT + 1], est[E_QUAT + 2], est[E_QUAT + 3]
    roll, pitch, yaw = euler_of(qw, qx, qy, qz)
    t = S_TRUTH
    for i in range(3):
        s[t + T_N + i] = est[E_POS + i]
        s[t + T_VN + i] = est[E_VEL + i]
        s[t + T_P + i] = est[E_RATES_LPF + i]
    s[t + T_ROLL], s[t + T_PITCH], s[t + T_YAW] = roll, pitch, yaw
    s[t + T_COS] = dcm_of(qw, qx, qy, qz)[8]
    s[S_CHARGE] = x[X_CHARGE]


@_jit
def navigate(
    s: np.ndarray, x: np.ndarray, y: np.ndarray, est: np.ndarray, cov: np.ndarray, step: bool
) -> None:
    """S_TRUTH for this tick: with AHRS_EKF_TYPE SITL the plant's state (`read_truth`), else
    the estimate (`read_estimate`), after the estimator's tick on the sensors' outputs `y`
    when `step` (the estimator runs whatever the type, so that switching is seamless)."""
    if step and y.size > 1:
        battery_a = max(0.0, (x[X_CHARGE] - s[S_BATT_AH]) * 3600.0 / s[S_DT])  # set back: 0
        s[S_BATT_AH] = x[X_CHARGE]
        # COMPASS_MOTCT 2: per battery amp; 0 (and 1, throttle: not modelled) no compensation
        estimator_tick(y, est, cov, battery_a if s[S_MOTCT] == 2.0 else 0.0)
    if int(s[S_EKF_TYPE]) == EkfType.SITL or y.size == 1:
        read_truth(s, x)
    else:
        read_estimate(s, x, est)


@_jit
def monitor_and_truth(
    s: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    est: np.ndarray,
    cov: np.ndarray,
    armed: bool,
    active: bool,
) -> int:
    """Truth from the plant state and the geofence test (FENCE_OUT); when armed, the motor
    monitor on the last commands (S_CMD) against the speeds in `x`: adds how many rotors it
    newly found failed or recovered (flagged 1.0 / -1.0 in S_MON_NEW).

    A rotor counts as failed when its speed is more than MOT_FAIL_ERR below its command (and at
    least 5 rad/s) and it is not spinning up (less than 20 rad/s^2; a healthy motor at its
    current limit accelerates at 100 rad/s^2 or more on this airframe), continuously for
    MOT_FAIL_TIME. A rotor found failed is still watched on its probe command (MOT_SPIN_MIN):
    healthy again once it holds it within the same band and steady (less than 2 rad/s^2: a
    stopped rotor coasting through the band decelerates at 6 rad/s^2 or more) for
    MOT_FAIL_TIME. No latch: any sequence of failures and recoveries is followed."""
    navigate(s, x, y, est, cov, True)
    t = S_TRUTH
    # the geofence: above FENCE_ALT_MAX or beyond FENCE_RADIUS of home
    out = (-(s[t + T_D] - s[S_HOME + 2]) > s[S_FENCE_ALT]) or math.hypot(
        s[t + T_N] - s[S_HOME], s[t + T_E] - s[S_HOME + 1]
    ) > s[S_FENCE_R]
    new = StepResult.FENCE_OUT.value if out else 0
    if not armed:
        return new
    dt = s[S_DT]
    if active and s[S_MON_PRIMED] != 0.0:
        ef, hold = s[S_MON_ERR], s[S_MON_HOLD]
        for i in range(N):
            c, wi = s[S_CMD + i], x[X_MOTOR + i]
            short = c - wi
            dw = wi - s[S_MON_LAST + i]
            if s[S_MON_FLAGS + i] != 0.0:
                # a failed rotor is watched on its probe command: healthy again once it holds
                # it for the hold time
                band = max(5.0, ef * c)
                if c > 0.0 and -band <= short <= band and -2.0 * dt < dw < 2.0 * dt:
                    s[S_MON_TIMER + i] += dt
                    if s[S_MON_TIMER + i] >= hold:
                        s[S_MON_FLAGS + i] = 0.0
                        s[S_MON_TIMER + i] = 0.0
                        s[S_MON_NEW + i] = -1.0
                        new += 1
                else:
                    s[S_MON_TIMER + i] = 0.0
                continue
            if short > 5.0 and short > ef * c and dw < 20.0 * dt:
                s[S_MON_TIMER + i] += dt
                if s[S_MON_TIMER + i] >= hold:
                    s[S_MON_FLAGS + i] = 1.0
                    s[S_MON_TIMER + i] = 0.0
                    s[S_MON_NEW + i] = 1.0
                    new += 1
            else:
                s[S_MON_TIMER + i] = 0.0
    for i in range(N):
        s[S_MON_LAST + i] = x[X_MOTOR + i]
    s[S_MON_PRIMED] = 1.0
    return new


@_jit
def position_loop(s: np.ndarray) -> None:
    """The 50 Hz part of the cascade. Horizontal (POSITION): the shaped reference moves towards
    the target; velocity target = reference velocity + PSC_POSXY_P x position error;
    acceleration = reference acceleration + PID of the velocity error (PSC_VELXY_*, held while
    the acceleration is at its ANGLE_MAX limit), turned into lean angles about the current
    heading. Vertical (CLIMB / ALTITUDE): the shaped altitude reference; climb-rate target =
    reference rate + PSC_POSZ_P x altitude error, within 1.5 x PILOT_SPEED_UP/DN."""
    dt = s[S_DT_POS]
    t = S_TRUTH
    g = s[S_G]
    if int(s[S_XY_MODE]) == XyMode.POSITION:
        r = S_REF_XY
        has_t = s[S_HAS_POS_T] != 0.0
        ref2_update(
            s[r : r + R2_SIZE], has_t, s[S_POS_T], s[S_POS_T + 1], dt, s[S_VEL_FF], s[S_VEL_FF + 1]
        )
        kp = s[S_POSXY_P]
        vtn = s[r + R2_VN] + kp * (s[r + R2_N] - s[t + T_N])
        vte = s[r + R2_VE] + kp * (s[r + R2_E] - s[t + T_E])
        amax = g * math.tan(s[S_ANGLE_MAX] * _DEG)
        sat = math.hypot(s[S_ACCEL_NE], s[S_ACCEL_NE + 1]) >= amax * 0.999
        an = pid_update(
            s[S_PID_VN : S_PID_VN + P_SIZE], vtn, s[t + T_VN], dt, s[r + R2_AN], sat, sat
        )
        ae = pid_update(
            s[S_PID_VE : S_PID_VE + P_SIZE], vte, s[t + T_VE], dt, s[r + R2_AE], sat, sat
        )
        a = math.hypot(an, ae)
        if a > amax:
            an *= amax / a
            ae *= amax / a
        s[S_ACCEL_NE], s[S_ACCEL_NE + 1] = an, ae
        af, ar = ned_to_heading(an, ae, s[t + T_YAW])  # forward, right
        pitch = -math.atan2(af, g)
        roll = math.atan2(ar * math.cos(pitch), g)
        s[S_LEAN], s[S_LEAN + 1] = roll, pitch
    zm = int(s[S_Z_MODE])
    rz = S_REF_Z
    if zm == ZMode.ALTITUDE:
        ref1_update(s[rz : rz + R1_SIZE], s[S_ALT_CMD], dt, 0.0)
    elif zm == ZMode.CLIMB:
        ref1_update(s[rz : rz + R1_SIZE], s[rz + R1_X], dt, s[S_CLIMB_CMD])
    if zm != ZMode.THROTTLE:
        vz = s[rz + R1_V] + s[S_POSZ_P] * (s[rz + R1_X] - (-s[t + T_D]))
        s[S_VZ_TARGET] = max(-s[S_PILOT_DN] * 1.5, min(s[S_PILOT_UP] * 1.5, vz))


@_jit
def allocate(
    s: np.ndarray, thrust_n: float, roll_nm: float, pitch_nm: float, yaw_nm: float
) -> None:
    """Collective thrust (N) and roll, pitch, yaw moments (N m) -> the 12 speed commands (rad/s)
    into S_CMD, over the allocator rows S_A_* (sitl.autopilot.allocator writes them), in
    priority order: roll and pitch scaled by the largest factor in [0, 1] for which some
    collective fits every rotor in [T_min, T_max]; the collective the nearest to the demand in
    that range (S_SAT_HI / S_SAT_LO when clipped); yaw added scaled by the largest factor in
    [0, 1] that fits (S_SAT_YAW). w_i = sqrt(T_i / k_i) within [w_min, w_max]; rotors believed
    failed get w_min (the monitor's probe)."""
    base, rp, tt = S_A_BASE, S_A_RP, S_A_T
    bad = False
    for i in range(N):
        if s[S_A_ALIVE + i] == 0.0:
            continue
        b = s[S_A_U + i] * thrust_n
        r = s[S_A_L + i] * roll_nm + s[S_A_M + i] * pitch_nm
        s[base + i] = b
        s[rp + i] = r
        v = b + r
        s[tt + i] = v
        if v > s[S_A_TMAX + i] or v < s[S_A_TMIN + i]:
            bad = True
    s[S_SAT_HI] = s[S_SAT_LO] = s[S_SAT_RP] = 0.0
    thrust = thrust_n
    sc = 1.0
    if bad:
        # allocator.Allocator.allocate: roll and pitch first (the largest scale for which some
        # collective fits every rotor), then the collective within that range; r_i / u_i in
        # the base scratch
        for i in range(N):
            if s[S_A_ALIVE + i] == 0.0:
                continue
            u = s[S_A_U + i]
            if u > 0.0:
                s[base + i] = s[rp + i] / u
        for i in range(N):
            if s[S_A_ALIVE + i] == 0.0:
                continue
            u = s[S_A_U + i]
            if u <= 0.0:
                continue
            ri, li = s[base + i], s[S_A_TMIN + i] / u
            for j in range(N):
                if s[S_A_ALIVE + j] == 0.0:
                    continue
                uj = s[S_A_U + j]
                if uj <= 0.0:
                    continue
                coef = s[base + j] - ri
                if coef > 0.0:
                    q = (s[S_A_TMAX + j] / uj - li) / coef
                    sc = q if q < sc else sc
        if sc < 0.0:
            sc = 0.0
        u_lo, u_hi = -math.inf, math.inf
        for i in range(N):
            if s[S_A_ALIVE + i] == 0.0:
                continue
            u = s[S_A_U + i]
            if u > 0.0:
                a = s[S_A_TMIN + i] / u - sc * s[base + i]
                b = s[S_A_TMAX + i] / u - sc * s[base + i]
                u_lo = a if a > u_lo else u_lo
                u_hi = b if b < u_hi else u_hi
        if thrust > u_hi:
            thrust = u_hi
            s[S_SAT_HI] = 1.0
        elif thrust < u_lo:
            thrust = u_lo
            s[S_SAT_LO] = 1.0
        for i in range(N):
            if s[S_A_ALIVE + i] == 0.0:
                continue
            s[tt + i] = s[S_A_U + i] * thrust + sc * s[rp + i]
        s[S_SAT_RP] = 1.0 if sc < 1.0 else 0.0
    s[S_RP_SCALE] = sc
    sy = 1.0
    if yaw_nm != 0.0:
        for i in range(N):
            if s[S_A_ALIVE + i] == 0.0:
                continue
            y = s[S_A_N + i] * yaw_nm
            ti = s[tt + i]
            v = ti + y
            if y > 0.0 and v > s[S_A_TMAX + i]:
                q = (s[S_A_TMAX + i] - ti) / y
                sy = q if q < sy else sy
            elif y < 0.0 and v < s[S_A_TMIN + i]:
                q = (s[S_A_TMIN + i] - ti) / y
                sy = q if q < sy else sy
        if sy < 0.0:
            sy = 0.0
    s[S_YAW_SCALE] = sy
    s[S_SAT_YAW] = 1.0 if sy < 1.0 else 0.0
    s[S_THRUST_OUT] = thrust
    wmax, wmin = s[S_A_WMAX], s[S_A_WMIN]
    ys = sy * yaw_nm
    for i in range(N):
        if s[S_A_ALIVE + i] == 0.0:
            s[S_CMD + i] = wmin  # the monitor's probe
            continue
        ti = s[tt + i] + ys * s[S_A_N + i]
        w = math.sqrt(ti * s[S_A_INVK + i]) if ti > 0.0 else 0.0
        s[S_CMD + i] = wmax if w > wmax else (wmin if w < wmin else w)


@_jit
def attitude_loop(s: np.ndarray) -> None:
    """The 250 Hz part of the cascade (commands into S_CMD). Collective: THROTTLE x the nominal
    maximum, or hover thrust x (1 + a_up / g) with a_up the vertical PID (PSC_VELZ_*), over
    cos(tilt). Attitude: each Euler target shaped (ATC_INPUT_TC, ATC_ACCEL_*_MAX); Euler-rate
    demand = shaped rate + ATC_ANG_*_P x error (or the paper's Table 1 PID), into body rates by
    the ZYX kinematics; the heading error held within YAW_ERR_MAX by dragging the reference.
    Body rates: angular acceleration = feed-forward + PID (ATC_RAT_*), times the inertia = the
    moment demand, then `allocate`."""
    dt = s[S_DT]
    t = S_TRUTH
    ct_ = s[t + T_COS]
    cos_tilt = ct_ if ct_ > 0.5 else 0.5
    if int(s[S_Z_MODE]) == ZMode.THROTTLE:
        thrust = s[S_THROTTLE_CMD] * s[S_T_MAX_NOMINAL] / cos_tilt
        s[S_PID_VZ + P_INTEG] = 0.0
        s[S_PID_VZ + P_PRIMED] = 0.0
    else:
        a_up = pid_update(
            s[S_PID_VZ : S_PID_VZ + P_SIZE],
            s[S_VZ_TARGET],
            -s[t + T_VD],
            dt,
            s[S_REF_Z + R1_A],
            s[S_SAT_HI] != 0.0,
            s[S_SAT_LO] != 0.0,
        )
        thrust = s[S_HOVER_N] * (1.0 + a_up / s[S_G]) / cos_tilt
    s[S_THRUST] = thrust
    if int(s[S_XY_MODE]) == XyMode.POSITION:
        roll_t, pitch_t = s[S_LEAN], s[S_LEAN + 1]
    else:
        roll_t, pitch_t = s[S_ROLL_CMD], s[S_PITCH_CMD]
    rr, rp, ry = S_REF_ROLL, S_REF_PITCH, S_REF_YAW
    ref1_update(s[rr : rr + R1_SIZE], roll_t, dt, 0.0)
    ref1_update(s[rp : rp + R1_SIZE], pitch_t, dt, 0.0)
    if int(s[S_YAW_MODE]) == YawMode.ANGLE:
        ref1_update(
            s[ry : ry + R1_SIZE], s[ry + R1_X] + wrap_pi(s[S_YAW_CMD] - s[ry + R1_X]), dt, 0.0
        )
    else:
        ref1_update(s[ry : ry + R1_SIZE], s[ry + R1_X], dt, s[S_YAW_RATE_CMD])
    roll, pitch = s[t + T_ROLL], s[t + T_PITCH]
    p, q, r = s[t + T_P], s[t + T_Q], s[t + T_R]
    e_r = s[rr + R1_X] - roll
    e_p = s[rp + R1_X] - pitch
    e_y = wrap_pi(s[ry + R1_X] - s[t + T_YAW])
    if e_y > _YAW_ERR_MAX:  # YAW_ERR_MAX: the reference dragged along
        s[ry + R1_X] -= e_y - _YAW_ERR_MAX
        e_y = _YAW_ERR_MAX
    elif e_y < -_YAW_ERR_MAX:
        s[ry + R1_X] -= e_y + _YAW_ERR_MAX
        e_y = -_YAW_ERR_MAX
    sr, cr = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    if s[S_PAPER] != 0.0:
        k = S_PAPER_K
        s[S_ANG_I] += e_r * dt
        s[S_ANG_I + 1] += e_p * dt
        s[S_ANG_I + 2] += e_y * dt
        dr_m, dp_m, dy_m = body_rates_to_euler_rates(sr, cr, st, ct, p, q, r)
        der = s[rr + R1_V] + s[k] * e_r + s[k + 1] * s[S_ANG_I] - s[k + 2] * dr_m
        dep = s[rp + R1_V] + s[k + 3] * e_p + s[k + 4] * s[S_ANG_I + 1] - s[k + 5] * dp_m
        dey = s[ry + R1_V] + s[k + 6] * e_y + s[k + 7] * s[S_ANG_I + 2] - s[k + 8] * dy_m
    else:
        der = s[rr + R1_V] + s[S_ANG_RLL_P] * e_r
        dep = s[rp + R1_V] + s[S_ANG_PIT_P] * e_p
        dey = s[ry + R1_V] + s[S_ANG_YAW_P] * e_y
    # the Euler-rate demand and the shaped accelerations (fed forward) as body rates
    p_d, q_d, r_d = euler_rates_to_body_rates(sr, cr, st, ct, der, dep, dey)
    pa, qa, ra = euler_rates_to_body_rates(sr, cr, st, ct, s[rr + R1_A], s[rp + R1_A], s[ry + R1_A])
    sat_rp, sat_y = s[S_SAT_RP] != 0.0, s[S_SAT_YAW] != 0.0
    a_p = pid_update(s[S_PID_P : S_PID_P + P_SIZE], p_d, p, dt, pa, sat_rp, sat_rp)
    a_q = pid_update(s[S_PID_Q : S_PID_Q + P_SIZE], q_d, q, dt, qa, sat_rp, sat_rp)
    a_r = pid_update(s[S_PID_R : S_PID_R + P_SIZE], r_d, r, dt, ra, sat_y, sat_y)
    mx, my, mz = s[S_IXX] * a_p, s[S_IYY] * a_q, s[S_IZZ] * a_r
    s[S_MOMENTS], s[S_MOMENTS + 1], s[S_MOMENTS + 2] = mx, my, mz
    allocate(s, thrust, mx, my, mz)


@_jit
def face_target(s: np.ndarray) -> None:
    """Head for the position target (GUIDED, AUTO): the heading target becomes the target's
    bearing (rad from north) while it is more than 2 WPNAV_RADIUS away (nearer, the bearing
    swings with every metre and the heading is left as it is)."""
    if s[S_HAS_POS_T] != 0.0:
        t = S_TRUTH
        dn, de = s[S_POS_T] - s[t + T_N], s[S_POS_T + 1] - s[t + T_E]
        if math.hypot(dn, de) > 2.0 * s[S_WP_RADIUS]:
            s[S_YAW_CMD] = math.atan2(de, dn)


@_jit
def telemetry_targets_into(s: np.ndarray, armed: bool, out: np.ndarray) -> None:
    """The targets shown to a ground station and the log, from the state array `s`:
    out[0:3] the position controller's target, NED (m): the last commanded position if any,
    else the shaped horizontal reference, at the altitude target in ZMode.ALTITUDE, else at the
    shaped vertical reference; NaN while the horizontal loop is off or `armed` is False.
    out[3:6] the shaped roll, pitch and yaw targets (rad)."""
    if armed and int(s[S_XY_MODE]) == XyMode.POSITION:
        if s[S_HAS_POS_T] != 0.0:
            out[0], out[1] = s[S_POS_T], s[S_POS_T + 1]
        else:
            out[0], out[1] = s[S_REF_XY + R2_N], s[S_REF_XY + R2_E]
        up = s[S_ALT_CMD] if int(s[S_Z_MODE]) == ZMode.ALTITUDE else s[S_REF_Z + R1_X]
        out[2] = -up
    else:
        out[0] = out[1] = out[2] = math.nan
    out[3] = s[S_REF_ROLL + R1_X]
    out[4] = s[S_REF_PITCH + R1_X]
    out[5] = s[S_REF_YAW + R1_X]


@_jit
def telemetry_rows_into(rows: np.ndarray, armed: np.ndarray, out: np.ndarray) -> None:
    """`telemetry_targets_into` for many samples: row i of `rows` (the first floats of a state
    array), armed[i], into row i of `out` (n x 6)."""
    for i in range(rows.shape[0]):
        telemetry_targets_into(rows[i], armed[i], out[i])


@_jit(numba.int64(_ARR, _ARR, _ARR, _ARR, _MAT, numba.int64, numba.boolean, numba.boolean))
def step(
    s: np.ndarray, x: np.ndarray, y: np.ndarray, est: np.ndarray, cov: np.ndarray, op: int,
    a: bool, b: bool,
) -> int:  # fmt: skip
    """OP_PRE: a = armed, b = flying (monitor active); OP_POST: a = position due, b = landed;
    OP_STEADY: a = position due, b = face the target; OP_TRUTH: S_TRUTH now.

    `x` is the plant's state vector, `y` the sensors' outputs (a view of the plant's work
    array), `est` and `cov` the estimator's arrays: OP_PRE and OP_STEADY step the estimator on
    what the sensors gave since the last tick (`navigation.estimator_tick`) and read S_TRUTH
    from the estimate or the plant (`navigate`, by AHRS_EKF_TYPE). Calls that read none of them
    pass `NO_ARR` (and `NO_COV`).

    OP_STEADY is one autopilot tick of steady GUIDED flight (armed, flying, no timers, takeoff
    or pilot input pending: see sitl.vehicle.stepping) in one call: OP_PRE, then, unless a
    rotor was found failed, a battery threshold may be near or the fence test changed
    (NEEDS_PYTHON: the vehicle goes on from OP_PRE's result), GUIDED's setpoint logic
    (sitl.vehicle.flightmodes.run_mode: the horizontal loop on unless the collective is
    direct; facing the target) and OP_POST. (One function with one call of each part: numba
    compiles each part once.)"""
    if op == Op.POSITION:
        position_loop(s)
        return 0
    if op == Op.FACE_TARGET:
        face_target(s)
        return 0
    if op == Op.TRUTH:
        navigate(s, x, y, est, cov, False)
        return 0
    r = 0
    pos_due, landed = a, b
    if op != Op.POST:
        steady = op == Op.STEADY
        r = monitor_and_truth(s, x, y, est, cov, a or steady, b or steady)
        if not steady:
            return r
        if r & StepResult.COUNT_MASK or not s[S_CHARGE] < s[S_BATT_QUIET]:
            return r | StepResult.NEEDS_PYTHON
        if s[S_FENCE_ON] != 0.0 and (r >= StepResult.FENCE_OUT) != (s[S_FENCE_FS] != 0.0):
            return r | StepResult.NEEDS_PYTHON
        seen, watch, r2 = s[S_EST_SEEN], s[S_EKF_WATCH], s[S_FS_EKF_R2]
        if int(s[S_EKF_TYPE]) != EkfType.SITL and estimator_needs_python(est, seen, watch, r2):
            return r | StepResult.NEEDS_PYTHON
        if int(s[S_Z_MODE]) != ZMode.THROTTLE:
            s[S_XY_MODE] = XyMode.POSITION.value
        if b:
            face_target(s)
        landed = not steady  # False
    # the cascade after the flight-mode logic (sitl.vehicle.stepping.autopilot_tick): integrators
    # held on the ground, the position loop when due, the 250 Hz loops and the allocator
    if landed:
        for o in (S_PID_VN, S_PID_VE, S_PID_VZ, S_PID_P, S_PID_Q, S_PID_R):
            s[o + P_INTEG] = 0.0
            s[o + P_PRIMED] = 0.0
        s[S_ANG_I] = s[S_ANG_I + 1] = s[S_ANG_I + 2] = 0.0
    if pos_due:
        position_loop(s)
    attitude_loop(s)
    return r


STEP = entry_point(step)
