"""`Estimator`: the typed face of the compiled error-state EKF (`sitl.autopilot.estimator`,
`estimator_fuse`) over its two arrays, the state array `est` and the covariance `cov`.

A compiled caller (the autopilot kernel) passes `est` and `cov` to the compiled functions
itself and reads the estimate at the `E_*` indices (docs/estimator.md, "API"); Python reads it
here, through properties with units in their names, and the EKF_STATUS_REPORT fields through
`status_report()`. `ekf_variance_bad` is ArduCopter's FS_EKF_THRESH rule (ekf_check.cpp).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from sitl.autopilot import estimator as core
from sitl.autopilot import estimator_fuse as fuse
from sitl.autopilot.estimator_layout import (
    CONST,
    D_ATT,
    D_POS,
    D_VEL,
    E_AB,
    E_BARO,
    E_CONST,
    E_GB,
    E_HEALTH,
    E_IN_HGT,
    E_IN_MAG,
    E_IN_POS,
    E_IN_RNG,
    E_IN_VEL,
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
    E_RATES,
    E_RATES_LPF,
    E_STATUS,
    E_T_LAST,
    E_TICK,
    E_VAR_POS,
    E_VAR_VEL,
    E_VEL,
    E_WIND,
    GRAVITY_M_S2,
    H_RNG_IN_USE,
    K_ALIGN_N,
    K_MAG_MOT,
    K_MAG_OFS,
    K_MCOEF,
    K_P0_LEVEL,
    MEAS,
    N_ERR,
    N_EST,
    N_MEAS,
    N_OUT,
    N_TIMERS,
    NEVER,
    ST_UNINITIALIZED,
    EkfStatus,
    EstimatorHealth,
    EstimatorParams,
    constants,
)
from sitl.params import Params
from sitl.rotations import dcm_of

Vec3 = tuple[float, float, float]

#: The error-state sigmas after a teleport (`Estimator.reset_to`): a filter that knows the
#: state it is put in, as one would after a flight with turns (biases separated from the tilt)
#: and calibrated sensors: attitude (rad: tilt, tilt, heading), velocity (m/s), position (m),
#: gyro bias (rad/s), accelerometer bias (m/s^2), baro offset (m), wind (m/s: not known, so
#: that the first drag fusions move the wind, not the attitude and the biases).
RESET_SIGMAS = (
    (1.0e-3, 1.0e-3, 2.0e-3), (0.05, 0.05, 0.05), (0.3, 0.3, 0.1),
    (1.0e-4, 1.0e-4, 1.0e-4), (0.01, 0.01, 0.01), (0.1,), (5.0, 5.0),
)  # fmt: skip


def _v3(a: np.ndarray, at: int) -> Vec3:
    return (float(a[at]), float(a[at + 1]), float(a[at + 2]))


@dataclass(frozen=True, slots=True)
class EkfStatusReport:
    """EKF_STATUS_REPORT's fields as EKF3 fills them: each variance is the square root of a
    test ratio (innovation^2 / (gate^2 * S)), so 1.0 is the edge of its gate."""

    flags: EkfStatus
    velocity_variance: float  # sqrt of the GNSS velocity test ratio
    pos_horiz_variance: float  # sqrt of the GNSS horizontal position test ratio
    pos_vert_variance: float  # sqrt of the height test ratio (baro, or GNSS height)
    compass_variance: float  # sqrt of the heading test ratio
    terrain_alt_variance: float  # sqrt of the rangefinder test ratio while it is in use, else 0


def ekf_variance_bad(report: EkfStatusReport, thresh: float = 0.8) -> bool:
    """ArduCopter's ekf_over_threshold (ekf_check.cpp, FS_EKF_THRESH default 0.8): two of the
    compass and velocity variances over the threshold, or the velocity one over twice it (it
    counts as two), or the position one over it together with one other. The failsafe itself
    (10 checks at 10 Hz in a row) is the autopilot's."""
    if thresh <= 0.0:
        return False
    count = 1 if report.compass_variance >= thresh else 0
    if report.velocity_variance >= 2.0 * thresh:
        count += 2
    elif report.velocity_variance >= thresh:
        count += 1
    return (report.pos_horiz_variance >= thresh and count >= 1) or count >= 2


@dataclass(frozen=True, slots=True)
class Counts:
    """Measurements fused, rejected by their gate (or fault check), and resets to GNSS."""

    gnss_pos_fused: int
    gnss_vel_fused: int
    height_fused: int
    mag_fused: int
    range_fused: int
    gnss_pos_rejected: int
    gnss_vel_rejected: int
    height_rejected: int
    mag_rejected: int
    range_rejected: int
    gnss_pos_resets: int
    gnss_vel_resets: int
    height_resets: int


@dataclass(frozen=True, slots=True)
class Innovations:
    """The last innovation (measurement minus prediction) of each fusion and its variance S."""

    gnss_pos_ned_m: Vec3
    gnss_vel_ned_m_s: Vec3
    height_m: float  # baro (measured minus predicted altitude), or GNSS height (down)
    heading_rad: float
    range_m: float
    gnss_pos_var_m2: Vec3
    gnss_vel_var_m2_s2: Vec3


def estimator_params(params: Params) -> EstimatorParams:
    """The tuning for this vehicle's sensors: `EstimatorParams`' defaults with the compass's
    declination, the GNSS lag, the rangefinder's minimum range and landed reading and the
    level-pad prior taken from the sensor models' parameters ([sensors.*]; the reading of a
    rangefinder `pos_frd_m[2]` below the CG when standing level on the gear is
    gear_height_m - pos_frd_m[2]); the drag fusion's EK3_DRAG_MCOEF from [autopilot], its
    EK3_DRAG_BCOEF_X/Y from [drag] and the IMU's lever arm from [sensors.imu]."""
    sp = params.sensors
    ap = params.autopilot
    return dataclasses.replace(
        EstimatorParams(),
        compass_ofs=(ap.compass_ofs_x, ap.compass_ofs_y, ap.compass_ofs_z),
        compass_mot_per_a=(ap.compass_mot_x, ap.compass_mot_y, ap.compass_mot_z),
        mag_declination_rad=math.radians(sp.mag.declination_deg),
        gnss_lag_s=sp.gnss.lag_ms * 1e-3,
        range_min_m=sp.rangefinder.min_m,
        range_use_below_m=0.7 * sp.rangefinder.max_m,  # EK3_RNG_USE_HGT 70 (% of the maximum)
        range_offset_m=params.geometry.gear_height_m - sp.rangefinder.pos_frd_m[2],
        boot_level_sigma_rad=math.radians(sp.imu.level_sigma_deg),
        drag_mcoef_per_s=ap.ek3_drag_mcoef,
        drag_bcoef_kg_m2=(
            _bcoef(params, params.drag.cda_x_m2),
            _bcoef(params, params.drag.cda_y_m2),
        ),
        imu_pos_frd_m=(sp.imu.pos_frd_m[0], sp.imu.pos_frd_m[1], sp.imu.pos_frd_m[2]),
    )


def _bcoef(params: Params, cda_m2: float) -> float:
    """EK3_DRAG_BCOEF_X/Y (kg/m^2) of a body axis: the mass over its CdA ([drag]; 0: none)."""
    return params.vehicle.mass_kg / cda_m2 if cda_m2 > 0.0 else 0.0


def airframe_drag_mcoef(params: Params) -> float:
    """The EK3_DRAG_MCOEF (1/s) the airframe's model gives ([autopilot] sets it, checked
    against this in tests/unit/test_estimator.py): the rotors' in-plane drag per m/s of air speed,
    k_d x the sum of the twelve rotor speeds at hover, over the mass (docs/estimator.md "Drag":
    hover speed sqrt(m g / (6 k_T (1 + eta_T))) with equal upper and lower speeds)."""
    r = params.rotor
    m = params.vehicle.mass_kg
    w = math.sqrt(
        m * GRAVITY_M_S2 / (6.0 * r.thrust_coeff_n_per_rad_s2 * (1.0 + params.coax.thrust_factor))
    )
    return 12.0 * r.inplane_drag_n_per_m_s_rad_s * w / m


def new_arrays(params: EstimatorParams, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A fresh state array and covariance for `params` at the autopilot tick `dt_s` (s): not
    aligned, every timer at 'never', the constants written."""
    est = np.zeros(N_EST)
    est[E_QUAT] = 1.0
    est[E_T_LAST : E_T_LAST + N_TIMERS] = NEVER
    est[E_STATUS] = float(ST_UNINITIALIZED)
    est[E_CONST : E_CONST + CONST.size] = constants(params, dt_s)
    return est, np.zeros((N_ERR, N_ERR))


class Estimator:
    """The error-state EKF of one vehicle. Per autopilot tick: `predict` with the tick's IMU
    sample, then the `fuse_*` of whatever arrived this tick (or `step` with a MEAS row)."""

    def __init__(self, params: EstimatorParams | None = None, dt_s: float = 0.004) -> None:
        self.params = params if params is not None else EstimatorParams()
        self.dt_s = dt_s
        self.est, self.cov = new_arrays(self.params, dt_s)

    # --- stepping ------------------------------------------------------------------------------
    def predict(self, dang_frd_rad: Vec3, dvel_frd_m_s: Vec3) -> None:
        """The tick's IMU sample: delta angle (rad) and delta velocity (m/s), FRD."""
        core.predict(self.est, self.cov, *dang_frd_rad, *dvel_frd_m_s)

    def fuse_gnss(self, pos_ned_m: Vec3, vel_ned_m_s: Vec3) -> None:
        """A GNSS fix arrived this tick (NED from home, valid gnss_lag_s ago)."""
        fuse.fuse_gnss(self.est, self.cov, *pos_ned_m, *vel_ned_m_s)

    def fuse_baro(self, alt_m: float) -> None:
        """A baro altitude (m, up, any datum) arrived this tick."""
        fuse.fuse_baro(self.est, self.cov, alt_m)

    def fuse_mag(self, mag_frd: Vec3) -> None:
        """A magnetometer sample (body FRD, any unit) arrived this tick."""
        fuse.fuse_mag(self.est, self.cov, *mag_frd)

    def fuse_range(self, range_m: float) -> None:
        """A downward range (m) arrived this tick."""
        fuse.fuse_range(self.est, self.cov, range_m)

    def set_compass_calibration(self, ofs: Vec3, mot_per_a: Vec3) -> None:
        """COMPASS_OFS (added to the raw field, its unit) and COMPASS_MOT (added per battery
        amp), FRD: applied by the autopilot's tick (`navigation`) before the heading fusion."""
        self.params = dataclasses.replace(self.params, compass_ofs=ofs, compass_mot_per_a=mot_per_a)
        self.est[K_MAG_OFS : K_MAG_OFS + 3] = ofs
        self.est[K_MAG_MOT : K_MAG_MOT + 3] = mot_per_a

    def set_drag_mcoef(self, mcoef_per_s: float) -> None:
        """EK3_DRAG_MCOEF (1/s): the drag fusion's momentum coefficient, 0 turns it off."""
        self.params = dataclasses.replace(self.params, drag_mcoef_per_s=mcoef_per_s)
        self.est[K_MCOEF] = mcoef_per_s

    def reset_to(
        self,
        q_body_to_ned: tuple[float, float, float, float],
        vel_ned_m_s: Vec3,
        pos_ned_m: Vec3,
        field_ned: Vec3,
        gyro_bias_rad_s: Vec3 = (0.0, 0.0, 0.0),
        accel_bias_m_s2: Vec3 = (0.0, 0.0, 0.0),
    ) -> None:
        """Start again, aligned to a given state (a scenario's teleport, `Vehicle.start_hover`):
        in place (the compiled caller keeps its arrays), from fresh arrays, one compass sample
        of the field `field_ned` (NED, any unit) seen at that attitude and `align_s` of IMU
        samples at rest at it (exact: no noise), so that the alignment gives the attitude; then
        the velocity, the position and the IMU biases (FRD; what a boot gyro calibration and an
        accelerometer calibration would have found). The GNSS, baro and compass take over at
        their next samples."""
        est, cov = new_arrays(self.params, self.dt_s)
        self.est[:] = est
        self.cov[:] = cov
        r = dcm_of(*q_body_to_ned)  # body -> NED, row-major
        fn, fe, fd = field_ned
        mag = tuple(r[i] * fn + r[3 + i] * fe + r[6 + i] * fd for i in range(3))
        fuse.fuse_mag(self.est, self.cov, *mag)
        g_dt = GRAVITY_M_S2 * self.dt_s
        dvel = (-r[6] * g_dt, -r[7] * g_dt, -r[8] * g_dt)  # the specific force at rest, x dt
        level = self.est[K_P0_LEVEL]
        self.est[K_P0_LEVEL] = 0.0  # the attitude is given: no level-pad prior
        for _ in range(int(self.est[K_ALIGN_N]) + 1):
            if self.health & EstimatorHealth.ALIGNED:
                break
            core.predict(self.est, self.cov, 0.0, 0.0, 0.0, *dvel)
        self.est[K_P0_LEVEL] = level
        self.est[E_VEL : E_VEL + 3] = vel_ned_m_s
        self.est[E_POS : E_POS + 3] = pos_ned_m
        self.est[E_GB : E_GB + 3] = gyro_bias_rad_s
        self.est[E_AB : E_AB + 3] = accel_bias_m_s2
        # the alignment's covariance is that of a filter just levelled at boot (the tilt and the
        # horizontal accelerometer bias entangled): this one knows its state (RESET_SIGMAS)
        self.cov[:] = np.diag(np.concatenate([np.square(b) for b in RESET_SIGMAS]))

    def step(self, meas: np.ndarray) -> None:
        """One tick from a MEAS row (`estimator_layout.MEAS`)."""
        fuse.step(self.est, self.cov, np.ascontiguousarray(meas, dtype=np.float64))

    def run(self, meas: np.ndarray) -> np.ndarray:
        """`step` over the rows of `meas` (ticks x MEAS); returns est[:N_OUT] after each tick
        (ticks x N_OUT: the E_* indices below E_TICK + 1)."""
        m = np.ascontiguousarray(meas, dtype=np.float64)
        if m.ndim != 2 or m.shape[1] != N_MEAS:
            raise ValueError(f"meas must be (ticks, {N_MEAS}), got {m.shape}")
        out = np.empty((m.shape[0], N_OUT))
        fuse.run(self.est, self.cov, m, out)
        return out

    # --- the estimate --------------------------------------------------------------------------
    @property
    def tick(self) -> int:
        """Predictions done."""
        return int(self.est[E_TICK])

    @property
    def q_body_to_ned(self) -> tuple[float, float, float, float]:
        """Attitude quaternion, w first, body (FRD) to NED."""
        e = self.est
        return (float(e[E_QUAT]), float(e[E_QUAT + 1]), float(e[E_QUAT + 2]), float(e[E_QUAT + 3]))

    @property
    def euler_rad(self) -> Vec3:
        """ZYX roll, pitch, yaw (rad), yaw in (-pi, pi]."""
        r, p, y = core.euler(self.est)
        return (float(r), float(p), float(y))

    @property
    def vel_ned_m_s(self) -> Vec3:
        return _v3(self.est, E_VEL)

    @property
    def pos_ned_m(self) -> Vec3:
        """Position from home (m), NED."""
        return _v3(self.est, E_POS)

    @property
    def gyro_bias_rad_s(self) -> Vec3:
        """Gyro bias (rad/s, FRD): what the gyro reads at rest."""
        return _v3(self.est, E_GB)

    @property
    def accel_bias_m_s2(self) -> Vec3:
        """Accelerometer bias (m/s^2, FRD)."""
        return _v3(self.est, E_AB)

    @property
    def baro_offset_m(self) -> float:
        """Baro altitude minus the height above home (m)."""
        return float(self.est[E_BARO])

    @property
    def wind_ne_m_s(self) -> tuple[float, float]:
        """The wind (the air's velocity over the ground, m/s, north and east) the drag fusion
        estimates (0, 0 while it is off)."""
        return (float(self.est[E_WIND]), float(self.est[E_WIND + 1]))

    @property
    def rates_frd_rad_s(self) -> Vec3:
        """Gyro minus the estimated bias over the last tick (rad/s)."""
        return _v3(self.est, E_RATES)

    @property
    def rates_lpf_frd_rad_s(self) -> Vec3:
        """The same, low-passed at gyro_lpf_hz."""
        return _v3(self.est, E_RATES_LPF)

    # --- health --------------------------------------------------------------------------------
    @property
    def status(self) -> EkfStatus:
        """EKF_STATUS_REPORT.flags."""
        return EkfStatus(int(self.est[E_STATUS]))

    @property
    def health(self) -> EstimatorHealth:
        return EstimatorHealth(int(self.est[E_HEALTH]))

    @property
    def ready(self) -> bool:
        """Attitude, horizontal position and vertical position all good (arming-ready)."""
        need = EkfStatus.ATTITUDE | EkfStatus.POS_HORIZ_ABS | EkfStatus.POS_VERT_ABS
        return (self.status & need) == need

    @property
    def sigmas(self) -> dict[str, float]:
        """One-sigma uncertainties: tilt and heading (rad), horizontal and vertical velocity
        (m/s) and position (m)."""
        c = self.cov
        return {
            "tilt_rad": math.sqrt(c[D_ATT, D_ATT] + c[D_ATT + 1, D_ATT + 1]),
            "heading_rad": math.sqrt(c[D_ATT + 2, D_ATT + 2]),
            "vel_horiz_m_s": math.sqrt(c[D_VEL, D_VEL] + c[D_VEL + 1, D_VEL + 1]),
            "vel_vert_m_s": math.sqrt(c[D_VEL + 2, D_VEL + 2]),
            "pos_horiz_m": math.sqrt(c[D_POS, D_POS] + c[D_POS + 1, D_POS + 1]),
            "pos_vert_m": math.sqrt(c[D_POS + 2, D_POS + 2]),
        }

    @property
    def test_ratios(self) -> dict[str, float]:
        """The last test ratio innovation^2 / (gate^2 * S) of each fusion (>= 1: rejected)."""
        e = self.est
        return {
            "gnss_pos": float(e[E_R_POS]),
            "gnss_vel": float(e[E_R_VEL]),
            "height": float(e[E_R_HGT]),
            "mag": float(e[E_R_MAG]),
            "range": float(e[E_R_RNG]),
        }

    @property
    def innovations(self) -> Innovations:
        e = self.est
        return Innovations(
            gnss_pos_ned_m=_v3(e, E_IN_POS),
            gnss_vel_ned_m_s=_v3(e, E_IN_VEL),
            height_m=float(e[E_IN_HGT]),
            heading_rad=float(e[E_IN_MAG]),
            range_m=float(e[E_IN_RNG]),
            gnss_pos_var_m2=_v3(e, E_VAR_POS),
            gnss_vel_var_m2_s2=_v3(e, E_VAR_VEL),
        )

    @property
    def counts(self) -> Counts:
        n = [int(x) for x in self.est[E_N_FUSED : E_N_FUSED + 5]]
        r = [int(x) for x in self.est[E_N_REJ : E_N_REJ + 5]]
        s = [int(x) for x in self.est[E_N_RESET : E_N_RESET + 3]]
        return Counts(*n, *r, *s)

    def status_report(self) -> EkfStatusReport:
        """What EKF_STATUS_REPORT carries (EKF3's NavEKF3_core::send_status_report)."""
        e = self.est
        rng_used = bool(int(e[E_HEALTH]) & H_RNG_IN_USE)
        return EkfStatusReport(
            flags=self.status,
            velocity_variance=math.sqrt(e[E_R_VEL]),
            pos_horiz_variance=math.sqrt(e[E_R_POS]),
            pos_vert_variance=math.sqrt(e[E_R_HGT]),
            compass_variance=math.sqrt(e[E_R_MAG]),
            terrain_alt_variance=math.sqrt(e[E_R_RNG]) if rng_used else 0.0,
        )


_BENCH_PARAMS = EstimatorParams(
    drag_mcoef_per_s=0.102, drag_bcoef_kg_m2=(231.0, 231.0), drag_min_height_m=0.0
)


def measure_us_per_tick(seconds: float = 20.0, repeats: int = 5) -> float:
    """Compiled cost of the estimator (µs per autopilot tick, median of `repeats`): `run` over
    `seconds` of a hovering vehicle's samples with GNSS at 5 Hz, baro at 50 Hz, magnetometer at
    100 Hz and rangefinder at 20 Hz, as the flight loop would feed it (for `bench`), with the
    default airframe's drag fusion on (EK3_DRAG_MCOEF 0.102, BCOEF 231; fused from the ground,
    as this hover is at home height)."""
    dt = 0.004
    n = int(seconds / dt)
    rng = np.random.default_rng(1)
    meas = np.zeros((n, N_MEAS))
    sl = MEAS.slice
    meas[:, sl("dang")] = 3.4e-4 * math.sqrt(dt) * rng.standard_normal((n, 3))
    meas[:, sl("dvel")] = 4e-3 * math.sqrt(dt) * rng.standard_normal((n, 3))
    meas[:, sl("dvel").start + 2] -= 9.80665 * dt
    k = np.arange(n)
    meas[:, sl("gnss_new")] = (k % 50 == 0)[:, None]
    meas[:, sl("gnss_pos")] = 0.3 * rng.standard_normal((n, 3))
    meas[:, sl("baro_new")] = (k % 5 == 0)[:, None]
    meas[:, sl("baro_h")] = 0.085 * rng.standard_normal((n, 1))
    meas[:, sl("mag_new")] = (k % 10 == 0)[:, None]
    meas[:, sl("mag")] = (0.2, 0.01, 0.4)
    meas[:, sl("rng_new")] = (k % 50 == 25)[:, None]
    meas[:, sl("rng")] = 0.3
    times = []
    for _ in range(repeats):
        est = Estimator(_BENCH_PARAMS, dt_s=dt)
        t0 = time.perf_counter()
        est.run(meas)
        times.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(times))
