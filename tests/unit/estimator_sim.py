"""Synthetic truth and sensor samples for the estimator's tests (the oracle: an analytic
trajectory, not a twin of the filter).

The trajectory: at rest at home for `rest_s`, then a figure-eight (x = A sin phi, y = A/2 sin
2 phi) with a climb of `climb_m` and the heading turning once per lap, the phase phi(t) ramped
smoothly from rest (phi' = w (1 - exp(-t/tau))^2), so that position, velocity and acceleration
are analytic and continuous. The attitude is the one a multicopter needs: body z along minus
the specific force (a - g), the heading given. The IMU samples are exact integrals over each
tick (delta angle: the rotation vector of R_k^T R_k+1; delta velocity: Simpson's rule over the
body-axis specific force R^T (a - g)), plus the noise densities of airframe.md section 4.6 and
turn-on biases; GNSS at 5 Hz with a lag, baro at 50 Hz, magnetometer at 100 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sitl.autopilot.estimator_layout import MEAS, N_MEAS

G = 9.80665
DT = 0.004


@dataclass(frozen=True)
class Sensors:
    """Sensor errors (section 4.6 defaults) and rates."""

    gyro_noise: float = 3.39e-4  # rad/s/sqrt(Hz)
    gyro_rw: float = 3.88e-5  # rad/s^2/sqrt(Hz)
    gyro_bias_sigma: float = 8.7e-3  # rad/s, turn-on
    accel_noise: float = 4.0e-3  # m/s^2/sqrt(Hz)
    accel_rw: float = 6.0e-3  # m/s^3/sqrt(Hz), Gauss-Markov
    accel_tau_s: float = 300.0
    accel_bias_sigma: float = 0.196  # m/s^2, turn-on
    gnss_every: int = 50  # ticks (5 Hz)
    gnss_first_s: float = 0.3  # first fix
    gnss_lag_ticks: int = 30  # 0.12 s
    gnss_pos_sigma: tuple[float, float, float] = (0.5, 0.5, 0.8)
    gnss_vel_sigma: tuple[float, float, float] = (0.15, 0.15, 0.2)
    baro_every: int = 5  # 50 Hz
    baro_sigma: float = 0.085
    baro_drift_m_s: float = 0.5 / 600.0
    baro_datum_m: float = 120.0
    mag_hz: float = 100.0  # on the tick after each 1/100 s boundary
    mag_sigma: float = 0.003  # field units (gauss class, field 0.5)
    declination_rad: float = np.deg2rad(5.0)
    inclination_rad: float = np.deg2rad(60.0)
    field: float = 0.5


@dataclass
class Flight:
    """The truth and the measurement rows of one synthetic flight."""

    t: np.ndarray  # s, ticks 1..n (after each predict)
    pos: np.ndarray  # NED m
    vel: np.ndarray  # NED m/s
    r: np.ndarray  # (n, 3, 3) body to NED
    gyro_bias: np.ndarray  # (n, 3) rad/s
    accel_bias: np.ndarray  # (n, 3)
    meas: np.ndarray  # (n, N_MEAS)
    extras: dict[str, np.ndarray] = field(default_factory=dict)


def _phase(t: np.ndarray, w: float, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tp = np.maximum(t, 0.0)
    e = np.exp(-tp / tau)
    phi = w * (tp - 2 * tau * (1 - e) + 0.5 * tau * (1 - e * e))
    d1 = w * (1 - e) ** 2
    d2 = 2 * w * (1 - e) * e / tau
    return phi, d1, d2


def kinematics(
    t: np.ndarray, rest_s: float, amp_m: float, speed_m_s: float, climb_m: float, yaw0: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration (NED) and heading at the times t."""
    w = speed_m_s / (amp_m * np.sqrt(2.0)) if amp_m > 0 else 0.0
    phi, p1, p2 = _phase(t - rest_s, w, 10.0)
    s, c = np.sin(phi), np.cos(phi)
    s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
    a, h = amp_m, climb_m / 2.0
    pos = np.stack([a * s, 0.5 * a * s2, -h * (1 - c)], axis=-1)
    vel = np.stack([a * c * p1, a * c2 * p1, -h * s * p1], axis=-1)
    acc = np.stack(
        [
            -a * s * p1**2 + a * c * p2,
            -2 * a * s2 * p1**2 + a * c2 * p2,
            -h * (c * p1**2 + s * p2),
        ],
        axis=-1,
    )
    return pos, vel, acc, yaw0 + phi


def attitude(acc: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R body->NED with body z along -(a - g), the given heading; and the specific force."""
    f = acc - np.array([0.0, 0.0, G])
    zb = -f / np.linalg.norm(f, axis=-1, keepdims=True)
    xc = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=-1, keepdims=True)
    xb = np.cross(yb, zb)
    return np.stack([xb, yb, zb], axis=-1), f


def rotvec(m: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices (small and moderate angles)."""
    skew = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], -1)
    cos = np.clip((np.trace(m, axis1=1, axis2=2) - 1) / 2, -1, 1)
    ang = np.arccos(cos)
    sin = np.sin(ang)
    k = np.where(ang < 1e-6, 0.5 * (1 + ang**2 / 6), ang / (2 * np.where(sin == 0, 1, sin)))
    return skew * k[:, None]


def fly(
    seconds: float,
    seed: int,
    sensors: Sensors | None = None,
    rest_s: float = 2.0,
    amp_m: float = 25.0,
    speed_m_s: float = 5.0,
    climb_m: float = 10.0,
    yaw0: float = 0.3,
) -> Flight:
    """Truth and measurement rows for `seconds` of flight (ticks of DT)."""
    s = sensors if sensors is not None else Sensors()
    rng = np.random.default_rng(seed)
    n = int(round(seconds / DT))
    tk = np.arange(n + 1) * DT  # tick boundaries 0..n
    tm = tk[:-1] + DT / 2
    kin = {}
    for name, tt in (("k", tk), ("m", tm)):
        pos, vel, acc, yaw = kinematics(tt, rest_s, amp_m, speed_m_s, climb_m, yaw0)
        r, f = attitude(acc, yaw)
        kin[name] = (pos, vel, r, np.einsum("nji,nj->ni", r, f))
    pos, vel, r, fb = kin["k"]
    fbm = kin["m"][3]
    # the IMU's integrals over each tick: the delta angle is the rotation from the tick's start
    # to its end; the delta velocity integrates the specific force in the moving body axes
    # (Simpson's rule; the filter rotates it to the tick's mid attitude)
    dang = rotvec(np.einsum("nji,njk->nik", r[:-1], r[1:]))
    dvel = DT / 6 * (fb[:-1] + 4 * fbm + fb[1:])
    bg = s.gyro_bias_sigma * rng.standard_normal(3) + np.cumsum(
        s.gyro_rw * np.sqrt(DT) * rng.standard_normal((n, 3)), axis=0
    )
    ba = np.empty((n, 3))
    b = s.accel_bias_sigma * rng.standard_normal(3)
    decay = np.exp(-DT / s.accel_tau_s)
    steps = s.accel_rw * np.sqrt(DT) * rng.standard_normal((n, 3))
    for k in range(n):
        b = b * decay + steps[k]
        ba[k] = b
    meas = np.zeros((n, N_MEAS))
    sl = MEAS.slice
    meas[:, sl("dang")] = dang + bg * DT + s.gyro_noise * np.sqrt(DT) * rng.standard_normal((n, 3))
    meas[:, sl("dvel")] = dvel + ba * DT + s.accel_noise * np.sqrt(DT) * rng.standard_normal((n, 3))
    # rows: row k is the tick ending at tk[k+1]; its samples describe the truth at k+1
    k = np.arange(n)
    first = int(round(s.gnss_first_s / DT))
    gn = (k >= first) & ((k - first) % s.gnss_every == 0)
    src = np.clip(k + 1 - s.gnss_lag_ticks, 0, n)
    meas[:, sl("gnss_new")] = gn[:, None]
    meas[:, sl("gnss_pos")] = pos[src] + np.array(s.gnss_pos_sigma) * rng.standard_normal((n, 3))
    meas[:, sl("gnss_vel")] = vel[src] + np.array(s.gnss_vel_sigma) * rng.standard_normal((n, 3))
    meas[:, sl("baro_new")] = (k % s.baro_every == 0)[:, None]
    meas[:, sl("baro_h")] = (
        -pos[1:, 2:3]
        + s.baro_datum_m
        + s.baro_drift_m_s * tk[1:, None]
        + s.baro_sigma * rng.standard_normal((n, 1))
    )
    bh = s.field * np.cos(s.inclination_rad)
    bned = np.array(
        [
            bh * np.cos(s.declination_rad),
            bh * np.sin(s.declination_rad),
            s.field * np.sin(s.inclination_rad),
        ]
    )
    meas[:, sl("mag_new")] = (np.floor((k + 1) * s.mag_hz * DT) > np.floor(k * s.mag_hz * DT))[
        :, None
    ]
    meas[:, sl("mag")] = np.einsum("nji,j->ni", r[1:], bned) + s.mag_sigma * rng.standard_normal(
        (n, 3)
    )
    return Flight(tk[1:], pos[1:], vel[1:], r[1:], bg, ba, meas)


def dcm_of_quats(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) body->NED of (n, 4) quaternions, w first."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def errors(flight: Flight, out: np.ndarray) -> dict[str, np.ndarray]:
    """Per tick: tilt error (angle between the body z axes), heading error, total attitude
    error (rad); horizontal and vertical position error (m); velocity error norm (m/s)."""
    from sitl.autopilot.estimator_layout import E_POS, E_QUAT, E_VEL

    re = dcm_of_quats(out[:, E_QUAT : E_QUAT + 4])
    rt = flight.r
    zt, ze = rt[:, :, 2], re[:, :, 2]
    tilt = np.arccos(np.clip(np.sum(zt * ze, -1), -1, 1))
    yaw_t = np.arctan2(rt[:, 1, 0], rt[:, 0, 0])
    yaw_e = np.arctan2(re[:, 1, 0], re[:, 0, 0])
    heading = (yaw_e - yaw_t + np.pi) % (2 * np.pi) - np.pi
    rel = np.einsum("nji,njk->nik", rt, re)
    att = np.linalg.norm(rotvec(rel), axis=-1)
    dp = out[:, E_POS : E_POS + 3] - flight.pos
    dv = out[:, E_VEL : E_VEL + 3] - flight.vel
    return {
        "tilt": tilt,
        "heading": heading,
        "att": att,
        "horiz": np.hypot(dp[:, 0], dp[:, 1]),
        "vert": np.abs(dp[:, 2]),
        "vel": np.linalg.norm(dv, axis=-1),
    }


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))
