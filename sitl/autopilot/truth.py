"""The autopilot's view of the vehicle, read cheaply from the plant's state vector (on truth).

`plant.state()` evaluates the dynamics; at 250 Hz the autopilot needs only positions, velocities,
attitude and rates, which are read straight from `plant.x` with the index map of
`sitl.physics.layout`. Frames: NED world, FRD body; Euler angles ZYX in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.physics.layout import X_MOTOR


@dataclass(slots=True)
class Truth:
    """One reading. pos/vel in NED (m, m/s); roll/pitch/yaw ZYX (rad); p/q/r body rates (rad/s)."""

    n: float = 0.0
    e: float = 0.0
    d: float = 0.0
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    cos_tilt: float = 1.0  # R[2][2]: cos(roll) cos(pitch), the body z axis against the vertical


def read_truth(x: list[float], out: Truth) -> Truth:
    """Fill `out` from the plant state `x` (no allocation) and return it."""
    vu, vv, vw, qw, qx, qy, qz = x[3], x[4], x[5], x[6], x[7], x[8], x[9]
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    r00 = 1.0 - 2.0 * (yy + zz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (xx + zz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (xx + yy)
    out.n, out.e, out.d = x[0], x[1], x[2]
    out.vn = r00 * vu + r01 * vv + r02 * vw
    out.ve = r10 * vu + r11 * vv + r12 * vw
    out.vd = r20 * vu + r21 * vv + r22 * vw
    out.roll = math.atan2(r21, r22)
    out.pitch = math.asin(-r20 if -1.0 < -r20 < 1.0 else (1.0 if r20 < 0 else -1.0))
    out.yaw = math.atan2(r10, r00)
    out.p, out.q, out.r = x[10], x[11], x[12]
    out.cos_tilt = r22
    return out


def motor_speeds(x: list[float]) -> list[float]:
    return x[X_MOTOR : X_MOTOR + 12]
