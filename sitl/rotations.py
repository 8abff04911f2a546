"""Frames and rotations, the one place they are defined.

Conventions: the world frame is local NED (x north, y east, z down); the body frame is FRD
(x forward, y right, z down). Attitude is the unit quaternion `q_body_to_ned` = (w, x, y, z),
scalar first, which rotates body vectors into NED: v_ned = R(q) v_frd. Euler angles are ZYX
(yaw psi, then pitch theta, then roll phi), in radians, as in the paper's eq. 1 read correctly
(paper-notes error 1: the printed matrix is R_ned_to_body, the transpose of R(q) here).
Yaw is positive nose-right (clockwise seen from above).

The scalar forms the compiled kernels call (and Python code may call: a numba function is
callable from Python) are `dcm_of`, `euler_of` and `wrap_pi`; `quat_to_dcm` and `quat_to_euler`
are their tuple-shaped Python faces, so every caller runs the one implementation.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numba

_F64 = numba.float64
_jit: Any = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


@_jit(numba.types.UniTuple(_F64, 9)(_F64, _F64, _F64, _F64))
def dcm_of(qw: float, qx: float, qy: float, qz: float) -> tuple[float, ...]:
    """R_body_to_ned of the unit quaternion (qw, qx, qy, qz), row-major: (r00, r01, ..., r22).
    Row 2 (r20, r21, r22) is the body axes' down components: z_ned of a body vector."""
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


@_jit(numba.types.UniTuple(_F64, 3)(_F64, _F64, _F64, _F64))
def euler_of(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw; rad, yaw in (-pi, pi]) of a unit quaternion; the
    pitch's sine is clamped to [-1, 1] against rounding."""
    roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    sp = 2 * (qw * qy - qz * qx)
    sp = sp if sp < 1.0 else 1.0
    sp = sp if sp > -1.0 else -1.0
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return (roll, math.asin(sp), yaw)


@_jit(_F64(_F64))
def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped into [-pi, pi) (rad)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def quat_to_dcm(q: Quat) -> Mat3:
    """R_body_to_ned from q_body_to_ned (w first), as three rows (`dcm_of`)."""
    r = dcm_of(q[0], q[1], q[2], q[3])
    return ((r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]))


def euler_to_dcm(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Mat3:
    """R_body_to_ned = Rz(psi) Ry(theta) Rx(phi) (airframe.md section 6 item 1)."""
    cf, sf = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )


def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """q_body_to_ned (w first) from ZYX Euler angles."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(q: Quat) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) in radians; yaw in (-pi, pi] (`euler_of`)."""
    return euler_of(q[0], q[1], q[2], q[3])  # type: ignore[no-any-return]


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b (w first)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_normalize(q: Quat) -> Quat:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def body_to_ned(q: Quat, v: Vec3) -> Vec3:
    r = quat_to_dcm(q)
    return (
        r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
        r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
        r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2],
    )


def ned_to_body(q: Quat, v: Vec3) -> Vec3:
    r = quat_to_dcm(q)
    return (
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    )


def body_rates_to_euler_rates(roll_rad: float, pitch_rad: float, rates_frd_rad_s: Vec3) -> Vec3:
    """(phi', theta', psi') from body rates (p, q, r) (airframe.md section 6 item 7)."""
    p, q, r = rates_frd_rad_s
    sf, cf = math.sin(roll_rad), math.cos(roll_rad)
    ct, tt = math.cos(pitch_rad), math.tan(pitch_rad)
    return (p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct)


def euler_rates_to_body_rates(roll_rad: float, pitch_rad: float, euler_rates: Vec3) -> Vec3:
    """(p, q, r) from (phi', theta', psi'): the inverse of `body_rates_to_euler_rates`."""
    dphi, dtheta, dpsi = euler_rates
    sf, cf = math.sin(roll_rad), math.cos(roll_rad)
    st, ct = math.sin(pitch_rad), math.cos(pitch_rad)
    return (dphi - dpsi * st, dtheta * cf + dpsi * sf * ct, -dtheta * sf + dpsi * cf * ct)
