"""The autopilot's view of the vehicle (on truth): what the kernel read from the plant's state
at the last autopilot tick (`kernel.read_truth`, the OP_PRE part of `kernel.step`).

Frames: NED world, FRD body; Euler angles ZYX in radians.
"""

from __future__ import annotations

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.views import BlockView, field


class Truth(BlockView):
    """One reading, a view of the kernel's state array `s`: pos/vel in NED (m, m/s);
    roll/pitch/yaw ZYX (rad); p/q/r body rates (rad/s); cos_tilt = R[2][2] = cos(roll)
    cos(pitch), the body z axis against the vertical."""

    FIELDS = ("n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "p", "q", "r", "cos_tilt")
    SIZE = 13
    n = field(k.T_N)
    e = field(k.T_E)
    d = field(k.T_D)
    vn = field(k.T_VN)
    ve = field(k.T_VE)
    vd = field(k.T_VD)
    roll = field(k.T_ROLL)
    pitch = field(k.T_PITCH)
    yaw = field(k.T_YAW)
    p = field(k.T_P)
    q = field(k.T_Q)
    r = field(k.T_R)
    cos_tilt = field(k.T_COS)

    def __init__(self, s: np.ndarray) -> None:
        super().__init__(s, k.S_TRUTH)
