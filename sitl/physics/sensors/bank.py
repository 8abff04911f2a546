"""`SensorBank`: the sensors' arrays and random streams behind a typed face.

The bank owns the truth, parameter, state and output arrays and the random blocks that
`sitl.physics.sensors.tick.sensors_tick` reads (a compiled caller passes `bank.arrays`), writes
the parameters from `SensorsParams` once, the faults (`Fault`) when they are set, and refills
the blocks between calls. Each sensor reads its own numpy Generator: the blocks are filled from
it in order, and a refill keeps the unread normals (moved to the front), so the numbers a sensor
sees depend only on its seed and how many it has taken, however the ticks are split into calls.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from sitl.errors import ParamError
from sitl.params import SensorsParams
from sitl.physics.airframe import N_ROTORS
from sitl.physics.sensors import layout as L
from sitl.physics.sensors.imu import imu_average, imu_clear
from sitl.physics.sensors.magnetometer import earth_field_ned
from sitl.physics.sensors.noise import gm_coefficients
from sitl.physics.sensors.tick import sensors_run, sensors_tick, ticks_until_refill

Vec3 = tuple[float, float, float]


class Fault(Enum):
    """Runtime fault slots, named after the ArduPilot SITL parameter each stands for (the
    value's unit is in the name; the caller converts ArduPilot's own units)."""

    GNSS_ENABLE = "SIM_GPS1_ENABLE"  # 0: GNSS lost (no fix, position held)
    GNSS_GLITCH_N_M = "SIM_GPS1_GLTCH_X"  # position offsets (ArduPilot's are in degrees)
    GNSS_GLITCH_E_M = "SIM_GPS1_GLTCH_Y"
    GNSS_GLITCH_D_M = "SIM_GPS1_GLTCH_Z"  # down positive (ArduPilot's Z is altitude, up)
    GNSS_NOISE_SCALE = "noise scale"  # multiplies the GNSS errors and accuracies
    GNSS_WANDER_M = "SIM_GPS1_NOISE"  # ArduPilot's circular wander, radius in m
    GNSS_LAG_MS = "SIM_GPS1_LAG_MS"
    GNSS_NUMSATS = "SIM_GPS1_NUMSATS"
    GNSS_RATE_HZ = "SIM_GPS1_HZ"
    GNSS_LOCK_TIME_S = "SIM_GPS1_LCKTIME"
    ACCEL_BIAS_X_M_S2 = "SIM_ACC1_BIAS_X"
    ACCEL_BIAS_Y_M_S2 = "SIM_ACC1_BIAS_Y"
    ACCEL_BIAS_Z_M_S2 = "SIM_ACC1_BIAS_Z"
    GYRO_BIAS_X_RAD_S = "SIM_GYR1_BIAS_X"
    GYRO_BIAS_Y_RAD_S = "SIM_GYR1_BIAS_Y"
    GYRO_BIAS_Z_RAD_S = "SIM_GYR1_BIAS_Z"
    ACCEL_RND_M_S2 = "SIM_ACC1_RND"  # uniform noise amplitude
    GYRO_RND_RAD_S = "SIM_GYR1_RND"  # uniform noise amplitude (ArduPilot's is deg/s)
    VIB_FREQ_X_HZ = "SIM_VIB_FREQ_X"
    VIB_FREQ_Y_HZ = "SIM_VIB_FREQ_Y"
    VIB_FREQ_Z_HZ = "SIM_VIB_FREQ_Z"
    BARO_RND_M = "SIM_BARO_RND"
    BARO_DRIFT_M_S = "SIM_BARO_DRIFT"
    BARO_DISABLE = "SIM_BARO_DISABLE"
    MAG_FAIL = "SIM_MAG1_FAIL"  # a MagFail value


# fault -> (parameter slot, least value, greatest value); the rate, lag, lock time and the
# flags are converted or checked in `set_fault`
_SLOTS: dict[Fault, tuple[int, float, float]] = {
    Fault.GNSS_ENABLE: (L.P_GNSS_ENABLE, 0.0, 1.0),
    Fault.GNSS_GLITCH_N_M: (L.P_GNSS_GLITCH, -1e7, 1e7),
    Fault.GNSS_GLITCH_E_M: (L.P_GNSS_GLITCH + 1, -1e7, 1e7),
    Fault.GNSS_GLITCH_D_M: (L.P_GNSS_GLITCH + 2, -1e7, 1e7),
    Fault.GNSS_NOISE_SCALE: (L.P_GNSS_SCALE, 0.0, 1e3),
    Fault.GNSS_WANDER_M: (L.P_GNSS_WANDER, 0.0, 1e4),
    Fault.GNSS_LAG_MS: (L.P_GNSS_LAG, 0.0, 1e4),
    Fault.GNSS_NUMSATS: (L.P_GNSS_SATS, 0.0, 64.0),
    Fault.GNSS_RATE_HZ: (L.P_GNSS_PERIOD, 1.0, 1e4),
    Fault.GNSS_LOCK_TIME_S: (L.P_GNSS_LOCK_US, 0.0, 1e6),
    Fault.ACCEL_BIAS_X_M_S2: (L.P_A_BIAS_X, -1e3, 1e3),
    Fault.ACCEL_BIAS_Y_M_S2: (L.P_A_BIAS_X + 1, -1e3, 1e3),
    Fault.ACCEL_BIAS_Z_M_S2: (L.P_A_BIAS_X + 2, -1e3, 1e3),
    Fault.GYRO_BIAS_X_RAD_S: (L.P_G_BIAS_X, -1e2, 1e2),
    Fault.GYRO_BIAS_Y_RAD_S: (L.P_G_BIAS_X + 1, -1e2, 1e2),
    Fault.GYRO_BIAS_Z_RAD_S: (L.P_G_BIAS_X + 2, -1e2, 1e2),
    Fault.ACCEL_RND_M_S2: (L.P_A_RND, 0.0, 1e3),
    Fault.GYRO_RND_RAD_S: (L.P_G_RND, 0.0, 1e2),
    Fault.VIB_FREQ_X_HZ: (L.P_VIB_FREQ, 0.0, 1e5),
    Fault.VIB_FREQ_Y_HZ: (L.P_VIB_FREQ + 1, 0.0, 1e5),
    Fault.VIB_FREQ_Z_HZ: (L.P_VIB_FREQ + 2, 0.0, 1e5),
    Fault.BARO_RND_M: (L.P_BARO_RND, 0.0, 1e4),
    Fault.BARO_DRIFT_M_S: (L.P_BARO_DRIFT_RATE, -1e3, 1e3),
    Fault.BARO_DISABLE: (L.P_BARO_DISABLE, 0.0, 1.0),
    Fault.MAG_FAIL: (L.P_MAG_FAIL, 0.0, 2.0),
}


@dataclass(frozen=True, slots=True)
class ImuSample:
    """The latest 1-tick IMU sample."""

    time_us: int
    gyro_frd_rad_s: Vec3
    accel_frd_m_s2: Vec3  # specific force (level at rest: about (0, 0, -g))


@dataclass(frozen=True, slots=True)
class ImuDelta:
    """What the IMU gave since the last `take_imu`: sums and their means."""

    dangle_frd_rad: Vec3  # sum of gyro x dt
    dvel_frd_m_s: Vec3  # sum of accel x dt
    dt_s: float  # time covered
    count: int  # samples summed
    gyro_frd_rad_s: Vec3  # mean rate (dangle / dt)
    accel_frd_m_s2: Vec3  # mean specific force (dvel / dt)


@dataclass(frozen=True, slots=True)
class VibrationSample:
    """The accelerometer's vibration metric now (ArduPilot's, `sitl.physics.sensors.imu`)."""

    vibe_frd_m_s2: Vec3  # RMS of the accel about its 5 Hz floor, low-passed at 2 Hz, per axis
    clips: int  # samples with an axis at the accelerometer's range, since start


@dataclass(frozen=True, slots=True)
class GnssSample:
    time_us: int  # when it arrived (it describes the truth of lag ago)
    fix: L.FixType
    numsats: int
    pos_ned_m: Vec3  # from home
    vel_ned_m_s: Vec3
    hdop: float
    vdop: float
    h_acc_m: float  # 1-sigma horizontal radius
    v_acc_m: float
    s_acc_m_s: float


@dataclass(frozen=True, slots=True)
class BaroSample:
    time_us: int
    pressure_pa: float
    temperature_k: float
    altitude_amsl_m: float  # from the pressure by the inverse ISA


@dataclass(frozen=True, slots=True)
class MagSample:
    time_us: int
    field_frd_mgauss: Vec3


@dataclass(frozen=True, slots=True)
class RangefinderSample:
    time_us: int
    distance_m: float  # along the body's down axis
    status: L.RangefinderStatus


def _period(hz: float, physics_hz: int, key: str) -> int:
    if hz <= 0 or physics_hz % hz or hz > physics_hz:
        raise ParamError("<sensors>", key, hz, f"a rate that divides physics_hz = {physics_hz}")
    return int(physics_hz // hz)


def _lag_ticks(lag_ms: float, physics_hz: int) -> int:
    ticks = round(lag_ms * 1e-3 * physics_hz)
    if not 0 <= ticks < L.RING:
        raise ParamError("<sensors>", "gnss lag_ms", lag_ms, f"fewer than {L.RING} ticks")
    return ticks


def params_array(
    params: SensorsParams,
    physics_hz: int,
    home_alt_m: float,
    cg_frd_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """The PARAMS array for `params` at `physics_hz`, no faults set. The sensors' places are
    given about the airframe's geometric centre; their lever arms are from the CG, which sits
    `cg_frd_m` (m, FRD) from it (`geometry.cg_offset_frd_m`)."""
    p = np.zeros(L.P_SIZE)
    dt = 1.0 / physics_hz
    p[L.P_DT] = dt
    p[L.P_DT_US] = 1_000_000 // physics_hz
    imu = params.imu
    root_fs = math.sqrt(physics_hz)
    p[L.P_IMU_POS : L.P_IMU_POS + 3] = [a - d for a, d in zip(imu.pos_frd_m, cg_frd_m, strict=True)]
    p[L.P_G_WHITE] = imu.gyro_noise_density_rad_s_rt_hz * root_fs
    bias_period = max(1, physics_hz // L.IMU_BIAS_HZ)
    dt_bias = bias_period * dt
    p[L.P_BIAS_PERIOD] = bias_period
    p[L.P_G_PHI], p[L.P_G_DRIVE] = gm_coefficients(
        dt_bias, imu.gyro_bias_tau_s, imu.gyro_bias_walk_rad_s2_rt_hz
    )
    p[L.P_G_SCALE : L.P_G_SCALE + 3] = imu.gyro_scale_error
    p[L.P_G_RANGE] = imu.gyro_range_rad_s
    p[L.P_G_LSB] = imu.gyro_lsb_rad_s
    p[L.P_A_WHITE] = imu.accel_noise_density_m_s2_rt_hz * root_fs
    p[L.P_A_PHI], p[L.P_A_DRIVE] = gm_coefficients(
        dt_bias, imu.accel_bias_tau_s, imu.accel_bias_walk_m_s3_rt_hz
    )
    p[L.P_A_SCALE : L.P_A_SCALE + 3] = imu.accel_scale_error
    p[L.P_A_RANGE] = imu.accel_range_m_s2
    p[L.P_A_LSB] = imu.accel_lsb_m_s2
    for slot, bw in ((L.P_G_LP, imu.gyro_bandwidth_hz), (L.P_A_LP, imu.accel_bandwidth_hz)):
        p[slot] = -math.expm1(-2.0 * math.pi * bw * dt) if bw > 0.0 else 1.0
    p[L.P_VIB_A] = imu.vib_accel_m_s2_per_n
    p[L.P_VIB_G] = imu.vib_gyro_rad_s_per_n
    p[L.P_VIB_AXIAL] = imu.vib_axial_ratio
    p[L.P_IMBALANCE : L.P_IMBALANCE + N_ROTORS] = imu.rotor_imbalance
    g = params.gnss
    p[L.P_GNSS_PERIOD] = _period(g.rate_hz, physics_hz, "sensors.gnss.rate_hz")
    p[L.P_GNSS_LAG] = _lag_ticks(g.lag_ms, physics_hz)
    p[L.P_GNSS_LOCK_US] = g.lock_time_s * 1e6
    p[L.P_GNSS_ENABLE] = 1.0
    p[L.P_GNSS_SCALE] = 1.0
    p[L.P_GNSS_SATS] = g.numsats
    p[L.P_GNSS_SATS_REF] = g.numsats
    p[L.P_GNSS_UERE] = g.uere_m
    p[L.P_GNSS_HDOP] = g.hdop
    p[L.P_GNSS_VDOP] = g.vdop
    p[L.P_GNSS_TAU] = g.drift_tau_s
    p[L.P_GNSS_WHITE_XY] = g.pos_noise_density_xy_m_rt_hz
    p[L.P_GNSS_WHITE_Z] = g.pos_noise_density_z_m_rt_hz
    p[L.P_GNSS_VEL_XY] = g.vel_noise_xy_m_s
    p[L.P_GNSS_VEL_Z] = g.vel_noise_z_m_s
    b = params.baro
    p[L.P_BARO_PERIOD] = _period(b.rate_hz, physics_hz, "sensors.baro.rate_hz")
    p[L.P_BARO_NOISE] = b.noise_pa
    p[L.P_BARO_WALK] = b.drift_m_rt_s
    p[L.P_BARO_T_OFS] = b.temp_offset_k
    p[L.P_BARO_T_SIGMA] = b.temp_sigma_k
    p[L.P_BARO_T_TAU] = b.temp_tau_s
    p[L.P_HOME_ALT] = home_alt_m
    m = params.mag
    p[L.P_MAG_PERIOD] = _period(m.rate_hz, physics_hz, "sensors.mag.rate_hz")
    p[L.P_MAG_FIELD : L.P_MAG_FIELD + 3] = earth_field_ned(
        m.declination_deg, m.inclination_deg, m.intensity_mgauss
    )
    p[L.P_MAG_NOISE] = m.noise_mgauss
    p[L.P_MAG_HARD : L.P_MAG_HARD + 3] = m.hard_iron_mgauss
    p[L.P_MAG_SOFT : L.P_MAG_SOFT + 9] = m.soft_iron
    p[L.P_MAG_PER_A : L.P_MAG_PER_A + 3] = m.current_mgauss_per_a
    r = params.rangefinder
    p[L.P_RNG_PERIOD] = _period(r.rate_hz, physics_hz, "sensors.rangefinder.rate_hz")
    p[L.P_RNG_MIN] = r.min_m
    p[L.P_RNG_MAX] = r.max_m
    p[L.P_RNG_NOISE] = r.noise_m
    p[L.P_RNG_POS : L.P_RNG_POS + 3] = [a - d for a, d in zip(r.pos_frd_m, cg_frd_m, strict=True)]
    # ArduPilot's LowPassFilter gain dt / (dt + 1 / (2 pi f_c)), for the vibration metric
    for slot, hz in ((L.P_VIBE_FLOOR_GAIN, L.VIBE_FLOOR_HZ), (L.P_VIBE_GAIN, L.VIBE_HZ)):
        p[slot] = dt / (dt + 1.0 / (2.0 * math.pi * hz))
    return p


def _vec(a: np.ndarray, at: int) -> Vec3:
    return (float(a[at]), float(a[at + 1]), float(a[at + 2]))


class SensorBank:
    """The five sensors of one vehicle: their arrays, random blocks and typed samples.

    `generators` are the sensors' own streams, in `Sensor` order (five; `from_seed` spawns them
    from one SeedSequence). `block_samples` sets how many of its samples each block holds (the
    IMU's: that many ticks between refills). The IMU's turn-on biases are the first six
    normals of its stream (gyro x, y, z then accel x, y, z, times their sigmas).
    """

    def __init__(
        self,
        params: SensorsParams,
        generators: Sequence[np.random.Generator],
        *,
        physics_hz: int,
        home_alt_m: float,
        block_samples: int = 1024,
        cg_frd_m: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        if len(generators) != L.N_SENSORS:
            raise ValueError(f"{len(generators)} generators: expected one per sensor (5)")
        # the IMU's fault noise and bias streams: children of the IMU's (spawning draws nothing)
        streams = [*generators, *generators[L.Sensor.IMU].spawn(2)]
        if block_samples < 1:
            raise ValueError(f"block_samples {block_samples!r}: expected a whole number >= 1")
        self.physics_hz = int(physics_hz)
        self._rngs = streams
        #: the truth the plant writes before each tick (TRUTH layout)
        self.truth = np.zeros(L.U_SIZE)
        self.truth[L.U_QUAT] = 1.0
        #: parameters and fault slots (PARAMS layout)
        self.p = params_array(params, self.physics_hz, home_alt_m, cg_frd_m)
        #: model state (STATE layout) and outputs (OUTPUT layout)
        self.z = np.zeros(L.Z_SIZE)
        self.y = np.zeros(L.Y_SIZE)
        #: random blocks, one row per sensor, and the next unread index of each
        self.rnd = np.zeros((L.N_STREAMS, max(L.DRAWS) * block_samples))
        self.at = np.zeros(L.N_STREAMS, dtype=np.int64)
        self._drawn = np.zeros(L.N_STREAMS, dtype=np.int64)  # normals taken from each stream
        imu = params.imu
        on = self._rngs[L.Sensor.IMU].standard_normal(6)
        self._drawn[L.Sensor.IMU] += 6
        self.z[L.Z_G_ON : L.Z_G_ON + 3] = on[:3] * imu.gyro_turn_on_sigma_rad_s
        self.z[L.Z_A_ON : L.Z_A_ON + 3] = on[3:] * imu.accel_turn_on_sigma_m_s2
        for s in range(L.N_STREAMS):
            self.at[s] = self._capacity(s)  # empty: the refill fills every row
        self.refill()
        self._faults: dict[Fault, float] = {}

    @classmethod
    def from_seed(
        cls,
        params: SensorsParams,
        seed: np.random.SeedSequence,
        *,
        physics_hz: int,
        home_alt_m: float,
        block_samples: int = 1024,
        cg_frd_m: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> SensorBank:
        """A bank whose five streams are `seed.spawn(5)`'s children, in `Sensor` order; its
        lever arms from a CG `cg_frd_m` (m, FRD) from the geometric centre."""
        gens = [np.random.Generator(np.random.PCG64(c)) for c in seed.spawn(L.N_SENSORS)]
        return cls(
            params,
            gens,
            physics_hz=physics_hz,
            home_alt_m=home_alt_m,
            block_samples=block_samples,
            cg_frd_m=cg_frd_m,
        )

    # --- the compiled caller's side ------------------------------------------------------------
    @property
    def arrays(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(truth, p, z, y, rnd, at): `sensors_tick`'s arguments, in its order."""
        return self.truth, self.p, self.z, self.y, self.rnd, self.at

    @property
    def buffer_size(self) -> int:
        """Floats `place` needs: truth, p, z, y, at (int64 bit patterns), then the blocks."""
        return L.U_SIZE + L.P_SIZE + L.Z_SIZE + L.Y_SIZE + L.N_STREAMS + self.rnd.size

    @property
    def block_width(self) -> int:
        """Normals in each block row (`rnd.shape[1]`)."""
        return int(self.rnd.shape[1])

    def place(self, buf: np.ndarray) -> None:
        """Move the arrays into `buf` (C-contiguous float64, `buffer_size` floats), in the order
        truth, p, z, y, at (as int64 bit patterns), rnd (row-major), keeping their values: a
        compiled caller holding one array (the plant's work array) then finds them there."""
        if buf.dtype != np.float64 or buf.ndim != 1 or buf.size != self.buffer_size:
            raise ValueError(f"buffer of {buf.size} floats: expected {self.buffer_size}")
        at = 0
        views = []
        for a in (self.truth, self.p, self.z, self.y):
            v = buf[at : at + a.size]
            v[:] = a
            views.append(v)
            at += a.size
        ints = buf[at : at + L.N_STREAMS].view(np.int64)
        ints[:] = self.at
        at += L.N_STREAMS
        rnd = buf[at:].reshape(self.rnd.shape)
        rnd[:] = self.rnd
        self.truth, self.p, self.z, self.y = views
        self.at, self.rnd = ints, rnd

    def _capacity(self, s: int) -> int:
        d = L.DRAWS[s]
        return (self.rnd.shape[1] // d) * d

    def ticks_until_refill(self, next_time_us: float) -> int:
        """Ticks (the first ending at `next_time_us`) the blocks cover before a refill."""
        return int(ticks_until_refill(self.p, self.rnd, self.at, float(next_time_us)))

    def refill(self) -> None:
        """Top every block up from its stream, keeping its unread normals first."""
        for s in range(L.N_STREAMS):
            cap = self._capacity(s)
            k = int(self.at[s])
            if k == 0:
                continue
            row = self.rnd[s]
            left = cap - k
            row[:left] = row[k:cap].copy()
            self._rngs[s].standard_normal(out=row[left:cap])
            self._drawn[s] += k
            self.at[s] = 0

    def draws(self) -> tuple[int, ...]:
        """Normals each stream has used so far: the five sensors in `Sensor` order (the IMU's
        turn-on biases included), then the IMU's fault and bias streams."""
        return tuple(
            int(self._drawn[s] - (self._capacity(s) - self.at[s])) for s in range(L.N_STREAMS)
        )

    # --- running (for tests, tools and the plain-Python path) -----------------------------------
    def set_truth(
        self,
        *,
        time_us: int,
        pos_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
        vel_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
        q_body_to_ned: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        rates_frd_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
        sf_frd_m_s2: Sequence[float] = (0.0, 0.0, -9.80665),
        rate_accel_frd_rad_s2: Sequence[float] = (0.0, 0.0, 0.0),
        rotor_speed_rad_s: Sequence[float] | None = None,
        rotor_thrust_n: Sequence[float] | None = None,
        motor_current_a: Sequence[float] | None = None,
        height_agl_m: float = 0.0,
    ) -> None:
        """Write the truth array (units and frames as the names say)."""
        u = self.truth
        u[L.U_TIME] = time_us
        u[L.U_POS : L.U_POS + 3] = pos_ned_m
        u[L.U_VEL : L.U_VEL + 3] = vel_ned_m_s
        u[L.U_QUAT : L.U_QUAT + 4] = q_body_to_ned
        u[L.U_RATES : L.U_RATES + 3] = rates_frd_rad_s
        u[L.U_SF : L.U_SF + 3] = sf_frd_m_s2
        u[L.U_ALPHA : L.U_ALPHA + 3] = rate_accel_frd_rad_s2
        for at, values in (
            (L.U_SPEED, rotor_speed_rad_s),
            (L.U_THRUST, rotor_thrust_n),
            (L.U_CURRENT, motor_current_a),
        ):
            u[at : at + N_ROTORS] = 0.0 if values is None else values
        u[L.U_HAGL] = height_agl_m

    def tick(self) -> int:
        """One tick on the truth as written (refilling first if need be): the mask of the
        sensors that sampled (bit s for Sensor s)."""
        if self.ticks_until_refill(self.truth[L.U_TIME]) < 1:
            self.refill()
        return int(sensors_tick(*self.arrays))

    def run(self, n: int) -> int:
        """`n` ticks on the truth as written, its time advanced one tick before each (in as
        few compiled calls as the blocks allow). The mask of the sensors that sampled."""
        mask = 0
        done = 0
        while done < n:
            k = self.ticks_until_refill(self.truth[L.U_TIME] + self.p[L.P_DT_US])
            if k < 1:
                self.refill()
                continue
            k = min(k, n - done)
            mask |= int(sensors_run(k, *self.arrays))
            done += k
        return mask

    # --- faults ----------------------------------------------------------------------------------
    def set_fault(self, fault: Fault, value: float) -> None:
        """Set a fault slot (takes effect at the next tick). Raises ParamError for a value
        out of range, a rate that does not divide the physics rate or a lag too long."""
        slot, lo, hi = _SLOTS[fault]
        v = float(value)
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ParamError("<faults>", fault.value, value, f"a value in [{lo:g}, {hi:g}]")
        if fault is Fault.GNSS_RATE_HZ:
            stored = float(_period(v, self.physics_hz, fault.value))
        elif fault is Fault.GNSS_LAG_MS:
            stored = float(_lag_ticks(v, self.physics_hz))
        elif fault is Fault.GNSS_LOCK_TIME_S:
            stored = v * 1e6
        elif fault is Fault.MAG_FAIL:
            stored = float(L.MagFail(int(v)))
        else:
            stored = v
        self.p[slot] = stored
        self._faults[fault] = v

    def fault(self, fault: Fault) -> float | None:
        """The value last set for `fault` (None: never set, the parameter file's holds)."""
        return self._faults.get(fault)

    # --- typed samples ---------------------------------------------------------------------------
    def imu(self) -> ImuSample:
        """The latest IMU sample."""
        y = self.y
        return ImuSample(int(y[L.Y_IMU_T]), _vec(y, L.Y_GYRO), _vec(y, L.Y_ACCEL))

    def vibration(self) -> VibrationSample:
        """The vibration metric and the clip count (what VIBRATION carries)."""
        z = self.z
        vibe = tuple(math.sqrt(max(float(z[L.Z_VIBE_SQ + i]), 0.0)) for i in range(3))
        return VibrationSample((vibe[0], vibe[1], vibe[2]), int(self.y[L.Y_CLIPS]))

    def take_imu(self) -> ImuDelta:
        """The IMU's sums since the last call (what a slower autopilot takes as one sample);
        zeroes them."""
        y = self.y
        gx, gy, gz, ax, ay, az, dt = imu_average(y)
        out = ImuDelta(
            _vec(y, L.Y_DANGLE), _vec(y, L.Y_DVEL), float(dt), int(y[L.Y_COUNT + L.Sensor.IMU]),
            (gx, gy, gz), (ax, ay, az),
        )  # fmt: skip
        imu_clear(y)
        return out

    @property
    def earth_field_ned(self) -> Vec3:
        """The Earth's field at home (mgauss, NED) the compass model measures."""
        return _vec(self.p, L.P_MAG_FIELD)

    def imu_bias(self) -> tuple[Vec3, Vec3]:
        """The IMU's true biases now (gyro rad/s, accelerometer m/s^2, FRD): turn-on plus
        Gauss-Markov plus the SIM_*_BIAS faults (for a scenario's estimator reset)."""
        z, p = self.z, self.p
        g = tuple(float(z[L.Z_G_ON + i] + z[L.Z_G_GM + i] + p[L.P_G_BIAS_X + i]) for i in range(3))
        a = tuple(float(z[L.Z_A_ON + i] + z[L.Z_A_GM + i] + p[L.P_A_BIAS_X + i]) for i in range(3))
        return (g[0], g[1], g[2]), (a[0], a[1], a[2])

    def gnss(self) -> GnssSample:
        y = self.y
        return GnssSample(
            int(y[L.Y_GNSS_T]), L.FixType(int(y[L.Y_FIX])), int(y[L.Y_SATS]),
            _vec(y, L.Y_GNSS_POS), _vec(y, L.Y_GNSS_VEL), float(y[L.Y_HDOP]),
            float(y[L.Y_VDOP]), float(y[L.Y_HACC]), float(y[L.Y_VACC]), float(y[L.Y_SACC]),
        )  # fmt: skip

    def baro(self) -> BaroSample:
        y = self.y
        return BaroSample(
            int(y[L.Y_BARO_T]), float(y[L.Y_PRESS]), float(y[L.Y_BARO_TEMP]),
            float(y[L.Y_BARO_ALT]),
        )  # fmt: skip

    def mag(self) -> MagSample:
        return MagSample(int(self.y[L.Y_MAG_T]), _vec(self.y, L.Y_MAG))

    def rangefinder(self) -> RangefinderSample:
        y = self.y
        return RangefinderSample(
            int(y[L.Y_RNG_T]), float(y[L.Y_RNG_DIST]), L.RangefinderStatus(int(y[L.Y_RNG_STATUS]))
        )

    def new(self, sensor: L.Sensor) -> bool:
        """True if `sensor` sampled on the last tick."""
        return bool(self.y[L.Y_NEW + sensor] != 0.0)

    def count(self, sensor: L.Sensor) -> int:
        """Samples of `sensor` since its count was last zeroed (`take_imu` zeroes the IMU's)."""
        return int(self.y[L.Y_COUNT + sensor])

    def clear_count(self, sensor: L.Sensor) -> None:
        self.y[L.Y_COUNT + sensor] = 0.0
