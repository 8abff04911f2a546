"""Ground contact: a constraint, not a spring, at the landing gear.

The NED origin is the CG of the vehicle standing level on its gear at home, so a landed vehicle
reads z = 0, and the flat ground is the plane z_ned = `geometry.gear_height_m` below it. The
gear is two skids (`gear_track_m` apart, `gear_length_m` long); it touches when its lowest skid
end reaches the ground, z_cg + d(q) > 0 (`contact_drop`: with z_cg > 0 when level; while
z_cg <= 0 only if the CG is moving down, so a vehicle tilting as it lifts off does not bounce
back on a skid edge). On the ground the vehicle is held (no sinking, bouncing or sliding) until
the forces would lift it (`lifts`). A touchdown (`touch_down`) stops it and keeps the vertical
speed; then either it settles on both skids, levelled about its heading at z = 0, or, beyond
the tip-over limits of bank, pitch or speed across the skids at contact, it tips over: held
where its gear hit, at the attitude it hit with (its lowest skid end on the ground); the roll
over itself is not modelled.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.physics.jit import hot, inner
from sitl.physics.layout import (
    C_CG,
    C_GEAR_A,
    C_GEAR_B,
    C_GEAR_H,
    C_TIP_BANK,
    C_TIP_PITCH,
    C_TIP_SIDE,
    W_K1,
    W_LANDED,
    W_PITCH,
    W_ROLL,
    W_SIDE,
    W_TIPPED,
    W_V_DOWN,
    W_X,
    X_POS,
    X_QUAT,
    X_RATES,
    X_VEL,
)
from sitl.rotations import body_to_ned, dcm_of, euler_of, ned_to_heading, quat_of_euler


@hot
def contact_drop(x: np.ndarray, xo: int, c: np.ndarray) -> float:
    """How far the lowest skid end lies below the level-landed gear plane at the attitude of the
    state at x[xo:] (m; 0 when level) if the gear touches down there (module docstring), else
    NaN. The skids are centred at -d from the CG (the CG offset d, `Model`): their ends at
    (+-a - d_x, +-b - d_y, h), the lowest at z_cg + |r20| a + |r21| b - (r20 d_x + r21 d_y) + r22 h."""
    r = dcm_of(x[xo + X_QUAT], x[xo + X_QUAT + 1], x[xo + X_QUAT + 2], x[xo + X_QUAT + 3])
    r20, r21, r22 = r[6], r[7], r[8]
    drop = (
        abs(r20) * c[C_GEAR_A]
        + abs(r21) * c[C_GEAR_B]
        - (r20 * c[C_CG] + r21 * c[C_CG + 1])
        - (1.0 - r22) * c[C_GEAR_H]
    )
    z = x[xo + X_POS + 2]
    if z + drop > 0.0 and (
        z > 0.0 or r20 * x[xo + X_VEL] + r21 * x[xo + X_VEL + 1] + r22 * x[xo + X_VEL + 2] > 0.0
    ):
        return drop  # type: ignore[no-any-return]
    return math.nan


@hot
def lifts(w: np.ndarray) -> bool:
    """Whether the forces would lift a landed vehicle: the slope at W_K1 (the state's derivative)
    accelerates its CG upwards (NED down component of R v' < 0)."""
    r = dcm_of(w[W_X + X_QUAT], w[W_X + X_QUAT + 1], w[W_X + X_QUAT + 2], w[W_X + X_QUAT + 3])
    a_down = r[6] * w[W_K1 + X_VEL] + r[7] * w[W_K1 + X_VEL + 1] + r[8] * w[W_K1 + X_VEL + 2]
    return a_down < 0.0  # type: ignore[no-any-return]


@inner
def touch_down(w: np.ndarray, c: np.ndarray, new: np.ndarray, drop: float) -> None:
    """Stop the vehicle of state `new` on its gear: settled level about its heading or, beyond
    a tip-over limit, held tipped at the attitude it hit with. Keeps the contact's vertical
    speed (m/s, down positive), roll, pitch (rad), speed across the skids (m/s) and whether it
    tipped in the work array; sets the landed flag."""
    vu, vv, vw = new[X_VEL], new[X_VEL + 1], new[X_VEL + 2]
    qw, qx, qy, qz = new[X_QUAT], new[X_QUAT + 1], new[X_QUAT + 2], new[X_QUAT + 3]
    r = dcm_of(qw, qx, qy, qz)
    v_n, v_e, w[W_V_DOWN] = body_to_ned(r, vu, vv, vw)
    roll, pitch, yaw = euler_of(qw, qx, qy, qz)
    side = ned_to_heading(v_n, v_e, yaw)[1]  # across the skids (to the right)
    tipped = abs(roll) > c[C_TIP_BANK] or abs(pitch) > c[C_TIP_PITCH] or abs(side) > c[C_TIP_SIDE]
    w[W_TIPPED] = 1.0 if tipped else 0.0
    w[W_ROLL] = roll
    w[W_PITCH] = pitch
    w[W_SIDE] = side
    for i in range(X_VEL, X_VEL + 3):
        new[i] = 0.0
    for i in range(X_RATES, X_RATES + 3):
        new[i] = 0.0
    if tipped:
        new[X_POS + 2] = -drop  # held where its lowest skid end hit
    else:
        new[X_POS + 2] = 0.0
        new[X_QUAT], new[X_QUAT + 1], new[X_QUAT + 2], new[X_QUAT + 3] = quat_of_euler(
            0.0, 0.0, yaw
        )
    w[W_LANDED] = 1.0
