"""Frames and rotations, the one place they are defined.

Conventions: the world frame is local NED (x north, y east, z down); the body frame is FRD
(x forward, y right, z down). Attitude is the unit quaternion `q_body_to_ned` = (w, x, y, z),
scalar first, which rotates body vectors into NED: v_ned = R(q) v_frd. Euler angles are ZYX
(yaw psi, then pitch theta, then roll phi), in radians, as in the paper's eq. 1 read correctly
(paper-notes error 1: the printed matrix is R_ned_to_body, the transpose of R(q) here).
Yaw is positive nose-right (clockwise seen from above).

The scalar forms the compiled kernels call (and Python code may call: a numba function is
callable from Python) are `dcm_of`, `euler_of`, `quat_of_euler`, `wrap_pi`, `ned_to_heading` /
`heading_to_ned` (a horizontal vector turned by the heading) and the ZYX kinematics
`body_rates_to_euler_rates` / `euler_rates_to_body_rates`; `quat_to_dcm`, `quat_to_euler` and
`euler_to_quat` are tuple-shaped Python faces, so every caller runs the one implementation.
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


_DCM = numba.types.UniTuple(_F64, 9)


@_jit(numba.types.UniTuple(_F64, 3)(_DCM, _F64, _F64, _F64))
def body_to_ned(r: tuple[float, ...], x: float, y: float, z: float) -> Vec3:
    """R v: the body (FRD) vector (x, y, z) in NED axes, with r = `dcm_of` (row-major)."""
    return (
        r[0] * x + r[1] * y + r[2] * z,
        r[3] * x + r[4] * y + r[5] * z,
        r[6] * x + r[7] * y + r[8] * z,
    )


@_jit(numba.types.UniTuple(_F64, 3)(_DCM, _F64, _F64, _F64))
def ned_to_body(r: tuple[float, ...], n: float, e: float, d: float) -> Vec3:
    """R^T v: the NED vector (n, e, d) in body (FRD) axes, with r = `dcm_of` (row-major)."""
    return (
        r[0] * n + r[3] * e + r[6] * d,
        r[1] * n + r[4] * e + r[7] * d,
        r[2] * n + r[5] * e + r[8] * d,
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


@_jit(numba.types.UniTuple(_F64, 4)(_F64, _F64, _F64))
def quat_of_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """q_body_to_ned (w first) of ZYX Euler angles (rad)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@_jit(_F64(_F64))
def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped into [-pi, pi) (rad)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


@_jit(numba.types.UniTuple(_F64, 2)(_F64, _F64, _F64))
def ned_to_heading(north: float, east: float, yaw_rad: float) -> tuple[float, float]:
    """A horizontal NED vector (north, east) as (forward, right) along the heading `yaw_rad`
    (rad from north, positive nose-right): turned by -yaw about the vertical."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return (north * c + east * s, -north * s + east * c)


@_jit(numba.types.UniTuple(_F64, 2)(_F64, _F64, _F64))
def heading_to_ned(forward: float, right: float, yaw_rad: float) -> tuple[float, float]:
    """(north, east) of a horizontal vector given (forward, right) along the heading `yaw_rad`:
    the inverse of `ned_to_heading`."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return (forward * c - right * s, forward * s + right * c)


# The ZYX kinematics (airframe.md section 6 item 7) take the sines and cosines of roll and pitch,
# which their caller (the attitude loop) has already computed for both directions.
@_jit(numba.types.UniTuple(_F64, 3)(_F64, _F64, _F64, _F64, _F64, _F64, _F64))
def body_rates_to_euler_rates(
    sin_roll: float,
    cos_roll: float,
    sin_pitch: float,
    cos_pitch: float,
    p_rad_s: float,
    q_rad_s: float,
    r_rad_s: float,
) -> Vec3:
    """(roll', pitch', yaw') (rad/s) from the FRD body rates (p, q, r) at that roll and pitch."""
    a = q_rad_s * sin_roll + r_rad_s * cos_roll
    return (
        p_rad_s + a * sin_pitch / cos_pitch,
        q_rad_s * cos_roll - r_rad_s * sin_roll,
        a / cos_pitch,
    )


@_jit(numba.types.UniTuple(_F64, 3)(_F64, _F64, _F64, _F64, _F64, _F64, _F64))
def euler_rates_to_body_rates(
    sin_roll: float,
    cos_roll: float,
    sin_pitch: float,
    cos_pitch: float,
    roll_rate: float,
    pitch_rate: float,
    yaw_rate: float,
) -> Vec3:
    """(p, q, r) from the Euler angle rates (or their derivatives: the map is linear) at that
    roll and pitch: the inverse of `body_rates_to_euler_rates`."""
    return (
        roll_rate - sin_pitch * yaw_rate,
        cos_roll * pitch_rate + sin_roll * cos_pitch * yaw_rate,
        -sin_roll * pitch_rate + cos_roll * cos_pitch * yaw_rate,
    )


def quat_to_dcm(q: Quat) -> Mat3:
    """R_body_to_ned from q_body_to_ned (w first), as three rows (`dcm_of`)."""
    r = dcm_of(q[0], q[1], q[2], q[3])
    return ((r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]))


def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """q_body_to_ned (w first) from ZYX Euler angles (`quat_of_euler`)."""
    return quat_of_euler(roll_rad, pitch_rad, yaw_rad)  # type: ignore[no-any-return]


def quat_to_euler(q: Quat) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) in radians; yaw in (-pi, pi] (`euler_of`)."""
    return euler_of(q[0], q[1], q[2], q[3])  # type: ignore[no-any-return]
