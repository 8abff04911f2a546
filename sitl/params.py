"""Airframe and simulation parameters: typed frozen dataclasses loaded from `params/*.toml`.

Every field declares its unit in its name and its admissible range in its metadata; the loader
checks the file against the dataclasses (unknown, missing, wrongly typed, non-finite or
out-of-range values) and raises `ParamError` naming the file, the key, the value and what was
expected. A file may extend another with a top-level `extends = "base.toml"` (a deep merge: the
child's tables override the base's key by key).
"""

from __future__ import annotations

import math
import tomllib
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from sitl.errors import ParamError

_INF = math.inf


def _num(lo: float = -_INF, hi: float = _INF, *, lo_open: bool = False) -> Any:
    """A numeric field in [lo, hi] (or (lo, hi] with lo_open)."""
    return field(metadata={"lo": lo, "hi": hi, "lo_open": lo_open})


def _choice(*choices: str) -> Any:
    return field(metadata={"choices": choices})


@dataclass(frozen=True, slots=True)
class VehicleParams:
    name: str
    mass_kg: float = _num(0.0, 1e5, lo_open=True)
    hard_landing_speed_m_s: float = _num(0.0, 100.0, lo_open=True)
    # A touchdown beyond any of these (at the instant the gear touches) is a crash, "tipped over"
    tipover_bank_deg: float = _num(0.0, 90.0, lo_open=True)  # |roll| at contact
    tipover_pitch_deg: float = _num(0.0, 90.0, lo_open=True)  # |pitch| at contact
    tipover_side_speed_m_s: float = _num(0.0, 100.0, lo_open=True)  # across the skids


@dataclass(frozen=True, slots=True)
class InertiaParams:
    """Inertia tensor about the CG in body FRD axes (products as +integrals of x y dm)."""

    ixx_kg_m2: float = _num(0.0, 1e6, lo_open=True)
    iyy_kg_m2: float = _num(0.0, 1e6, lo_open=True)
    izz_kg_m2: float = _num(0.0, 1e6, lo_open=True)
    ixy_kg_m2: float = _num(-1e6, 1e6)
    ixz_kg_m2: float = _num(-1e6, 1e6)
    iyz_kg_m2: float = _num(-1e6, 1e6)

    def matrix(self) -> tuple[tuple[float, float, float], ...]:
        """The 3x3 tensor [[Ixx, -Ixy, -Ixz], [-Ixy, Iyy, -Iyz], [-Ixz, -Iyz, Izz]] in kg m^2."""
        return (
            (self.ixx_kg_m2, -self.ixy_kg_m2, -self.ixz_kg_m2),
            (-self.ixy_kg_m2, self.iyy_kg_m2, -self.iyz_kg_m2),
            (-self.ixz_kg_m2, -self.iyz_kg_m2, self.izz_kg_m2),
        )


@dataclass(frozen=True, slots=True)
class GeometryParams:
    """Where the hubs, the gear and the sensors are, about the airframe's geometric centre (the
    nominal CG, the autopilot's), and where the CG really is (`cg_offset_frd_m`)."""

    arm_length_m: float = _num(0.0, 100.0, lo_open=True)
    upper_rotor_z_m: float = _num(-10.0, 10.0)
    lower_rotor_z_m: float = _num(-10.0, 10.0)
    rotor_diameter_m: float = _num(0.0, 20.0, lo_open=True)
    # Landing gear: two skids, their contact lines `gear_height_m` below the centre (body z), at
    # y = +-gear_track_m / 2, from x = -gear_length_m / 2 to +gear_length_m / 2
    gear_height_m: float = _num(0.0, 20.0, lo_open=True)
    gear_track_m: float = _num(0.0, 50.0)
    gear_length_m: float = _num(0.0, 50.0)
    # The CG's offset from the geometric centre (m, body FRD; optional, default 0: the nominal
    # vehicle). The plant places the hubs, the gear and the sensors about the shifted CG; the
    # autopilot keeps the nominal geometry (docs/plant.md, "CG offset").
    cg_offset_frd_m: tuple[float, ...] = field(
        default=(0.0, 0.0, 0.0), metadata={"lo": -1.0, "hi": 1.0, "lo_open": False}
    )
    # The mass (kg) whose move from the centre made the offset: its parallel-axis term
    # m (1 - m / M) (|s|^2 E - s s^T), s = M d / m, is added to the inertia about the CG. 0 (the
    # default): the offset leaves the inertia as given (the file's inertia is about the CG).
    cg_moved_mass_kg: float = field(default=0.0, metadata={"lo": 0.0, "hi": 1e5})


@dataclass(frozen=True, slots=True)
class RotorParams:
    thrust_coeff_n_per_rad_s2: float = _num(0.0, 100.0, lo_open=True)
    torque_coeff_nm_per_rad_s2: float = _num(0.0, 100.0, lo_open=True)
    max_speed_rad_s: float = _num(0.0, 1e4, lo_open=True)
    inplane_drag_n_per_m_s_rad_s: float = _num(0.0, 100.0)
    inflow_n_per_m_s_rad_s: float = _num(0.0, 100.0)
    ground_effect_max: float = _num(1.0, 2.0)  # cap on T_IGE / T_OGE (1 turns ground effect off)


@dataclass(frozen=True, slots=True)
class CoaxParams:
    thrust_factor: float = _num(0.0, 1.0, lo_open=True)
    torque_factor: float = _num(0.0, 2.0, lo_open=True)
    wake_full_speed_ratio: float = _num(0.0, 1.0, lo_open=True)


@dataclass(frozen=True, slots=True)
class MotorParams:
    torque_constant_nm_per_a: float = _num(0.0, 100.0, lo_open=True)
    resistance_ohm: float = _num(0.0, 100.0, lo_open=True)
    inductance_h: float = _num(0.0, 1.0)
    rotor_inertia_kg_m2: float = _num(0.0, 1e3, lo_open=True)
    viscous_nm_s_per_rad: float = _num(0.0, 100.0)
    current_limit_a: float = _num(0.0, 1e5, lo_open=True)
    # The ESC's power efficiency: the bus draws motor power / esc_efficiency (regeneration
    # returns motor power x esc_efficiency)
    esc_efficiency: float = _num(0.0, 1.0, lo_open=True)
    spin_down: str = _choice("freewheel")


@dataclass(frozen=True, slots=True)
class EscGains:
    """Speed PID of eq. 26: volts per rad/s of error, per rad of integrated error, per rad/s^2."""

    kp_v_per_rad_s: float = _num(0.0, 1e4)
    ki_v_per_rad: float = _num(0.0, 1e6)
    kd_v_s_per_rad: float = _num(0.0, 1e3)


@dataclass(frozen=True, slots=True)
class EscParams:
    gain_set: str
    gains: dict[str, EscGains]

    def active(self) -> EscGains:
        return self.gains[self.gain_set]


@dataclass(frozen=True, slots=True)
class BatteryParams:
    cells_series: int = _num(1, 1000)
    capacity_ah: float = _num(0.0, 1e5, lo_open=True)
    internal_resistance_ohm: float = _num(0.0, 10.0)
    initial_soc: float = _num(0.0, 1.0)
    # no default (the file must say), though mypy reads the _num() fields above as defaults
    unlimited: bool  # type: ignore[misc]
    ocv_soc: tuple[float, ...] = _num(0.0, 1.0)
    ocv_cell_v: tuple[float, ...] = _num(0.0, 10.0, lo_open=True)
    cutoff_v: float = _num(0.0, 10000.0)  # terminal voltage under which the pack disconnects
    cutoff_time_s: float = _num(0.0, 60.0, lo_open=True)  # ... once it stays under for this long


@dataclass(frozen=True, slots=True)
class DragParams:
    cda_x_m2: float = _num(0.0, 1e3)
    cda_y_m2: float = _num(0.0, 1e3)
    cda_z_m2: float = _num(0.0, 1e3)


@dataclass(frozen=True, slots=True)
class EnvironmentParams:
    air_density_kg_m3: float = _num(0.0, 10.0)
    gravity_m_s2: float = _num(0.0, 100.0)


@dataclass(frozen=True, slots=True)
class HomeParams:
    lat_deg: float = _num(-90.0, 90.0)
    lon_deg: float = _num(-180.0, 180.0)
    alt_m: float = _num(-1000.0, 10000.0)
    heading_deg: float = _num(-360.0, 360.0)


@dataclass(frozen=True, slots=True)
class RatesParams:
    physics_hz: int = _num(1, 1_000_000)
    autopilot_hz: int = _num(1, 1_000_000)
    position_hz: int = _num(1, 1_000_000)

    def ticks(self, hz: int) -> int:
        """Physics ticks per period of a loop at `hz` (the loader checks that it divides)."""
        return self.physics_hz // hz

    @property
    def dt_us(self) -> int:
        """Physics step in integer microseconds."""
        return 1_000_000 // self.physics_hz


@dataclass(frozen=True, slots=True)
class AutopilotParams:
    """The autopilot's tunables. Each field is the ArduCopter parameter of the same name in lower
    case (the MAVLink name is its upper case, <= 16 characters); units are SI or degrees as the
    `[autopilot]` table's comments say, not necessarily ArduPilot's centi-units."""

    gain_set: str = _choice("default", "paper")
    atc_input_tc: float = _num(0.01, 2.0)  # s, attitude input shaping time constant
    atc_ang_rll_p: float = _num(0.0, 50.0)  # (rad/s) per rad
    atc_ang_pit_p: float = _num(0.0, 50.0)
    atc_ang_yaw_p: float = _num(0.0, 50.0)
    atc_rat_rll_p: float = _num(0.0, 500.0)  # (rad/s^2) per (rad/s)
    atc_rat_rll_i: float = _num(0.0, 500.0)  # (rad/s^2) per rad
    atc_rat_rll_d: float = _num(0.0, 50.0)  # (rad/s^2) per (rad/s^2)
    atc_rat_rll_imax: float = _num(0.0, 100.0)  # rad/s^2
    atc_rat_pit_p: float = _num(0.0, 500.0)
    atc_rat_pit_i: float = _num(0.0, 500.0)
    atc_rat_pit_d: float = _num(0.0, 50.0)
    atc_rat_pit_imax: float = _num(0.0, 100.0)
    atc_rat_yaw_p: float = _num(0.0, 500.0)
    atc_rat_yaw_i: float = _num(0.0, 500.0)
    atc_rat_yaw_d: float = _num(0.0, 50.0)
    atc_rat_yaw_imax: float = _num(0.0, 100.0)
    atc_accel_r_max: float = _num(1.0, 10000.0)  # deg/s^2, shaping
    atc_accel_p_max: float = _num(1.0, 10000.0)
    atc_accel_y_max: float = _num(1.0, 10000.0)
    atc_rate_rp_max: float = _num(1.0, 1000.0)  # deg/s
    angle_max: float = _num(1.0, 60.0)  # deg
    pilot_y_rate: float = _num(1.0, 360.0)  # deg/s
    pilot_speed_up: float = _num(0.1, 20.0)  # m/s
    pilot_speed_dn: float = _num(0.1, 20.0)  # m/s
    pilot_accel_z: float = _num(0.1, 20.0)  # m/s^2
    pilot_thr_dz: float = _num(0.0, 0.4)  # fraction of the throttle range about mid stick
    pilot_dz: float = _num(0.0, 0.5)  # fraction of the roll/pitch/yaw stick
    pilot_expo: float = _num(0.0, 1.0)
    psc_posxy_p: float = _num(0.0, 20.0)  # (m/s) per m
    psc_velxy_p: float = _num(0.0, 50.0)  # (m/s^2) per (m/s)
    psc_velxy_i: float = _num(0.0, 50.0)  # (m/s^2) per m
    psc_velxy_d: float = _num(0.0, 10.0)
    psc_velxy_imax: float = _num(0.0, 20.0)  # m/s^2
    psc_posz_p: float = _num(0.0, 20.0)  # (m/s) per m
    psc_velz_p: float = _num(0.0, 50.0)  # (m/s^2) per (m/s)
    psc_velz_i: float = _num(0.0, 50.0)  # (m/s^2) per m
    psc_velz_imax: float = _num(0.0, 20.0)  # m/s^2
    psc_accz_max: float = _num(0.1, 20.0)  # m/s^2, vertical acceleration limit (up and down)
    wpnav_speed: float = _num(0.1, 50.0)  # m/s
    wpnav_speed_up: float = _num(0.1, 20.0)  # m/s
    wpnav_speed_dn: float = _num(0.1, 20.0)  # m/s
    wpnav_accel: float = _num(0.1, 20.0)  # m/s^2
    wpnav_radius: float = _num(0.1, 1000.0)  # m
    loit_speed: float = _num(0.1, 50.0)  # m/s
    land_speed: float = _num(0.1, 5.0)  # m/s, final descent
    land_speed_high: float = _num(0.1, 10.0)  # m/s, descent above land_alt_low
    land_alt_low: float = _num(0.0, 1000.0)  # m
    rtl_alt: float = _num(0.0, 1000.0)  # m above home
    disarm_delay: float = _num(0.0, 127.0)  # s after touchdown before the automatic disarm
    disarm_idle: float = _num(0.0, 127.0)  # s armed on the ground without taking off, then disarm
    mot_thst_hover: float = _num(0.05, 0.95)  # collective thrust for hover, fraction of the maximum
    mot_spin_arm: float = _num(0.0, 0.5)  # fraction of maximum speed when armed, idle
    mot_spin_min: float = _num(0.0, 0.5)  # fraction of maximum speed, least in flight
    mot_spin_max: float = _num(0.5, 1.0)  # fraction of maximum speed, most commanded
    mot_fail_err: float = _num(0.01, 1.0)  # speed shortfall (fraction of command) that counts
    mot_fail_time: float = _num(0.004, 10.0)  # s the shortfall must last without spin-up
    rc_override_time: float = _num(0.1, 120.0)  # s without pilot input = input lost
    fs_thr_enable: int = _num(0, 3)  # 0 off, 1 RTL, 3 LAND on pilot-input loss
    fs_gcs_enable: int = _num(0, 3)  # 0 off (ArduCopter's default), 1 RTL, 3 LAND
    fs_gcs_timeout: float = _num(0.5, 120.0)  # s
    sysid_mygcs: int = _num(1, 255)
    batt_low_mah: float = _num(0.0, 1e8)  # remaining charge that is low (0: off)
    batt_crt_mah: float = _num(0.0, 1e8)  # remaining charge that is critical (0: off)
    batt_fs_low_act: int = _num(0, 3)  # 0 none, 2 RTL, 1 LAND
    batt_fs_crt_act: int = _num(0, 3)
    fence_enable: int = _num(0, 1)
    fence_alt_max: float = _num(1.0, 10000.0)  # m above home
    fence_radius: float = _num(1.0, 100000.0)  # m from home
    fence_action: int = _num(0, 3)  # 0 report only, 1 RTL, 3 LAND
    guid_timeout: float = _num(0.1, 60.0)  # s a GUIDED velocity target is held
    fs_ekf_action: int = _num(1, 3)  # 1 LAND, 2 ALT_HOLD, 3 LAND even in STABILIZE/ALT_HOLD
    fs_ekf_thresh: float = _num(0.0, 1.0)  # EKF variance threshold (sqrt of a test ratio; 0 off)
    # where the loops' attitude, rates, velocity and position come from (sitl.autopilot.kernel
    # EkfType): 3 the estimator (EKF3's number), 10 the plant's true state (ArduPilot's SITL)
    ahrs_ekf_type: int = _num(3, 10)
    # the compass calibration (ArduPilot's AP_Compass, applied before the estimator sees the
    # field): field = raw + COMPASS_OFS + COMPASS_MOT x battery current (COMPASS_MOTCT 2)
    compass_ofs_x: float = _num(-3000.0, 3000.0)  # mGauss, hard-iron offset (added)
    compass_ofs_y: float = _num(-3000.0, 3000.0)
    compass_ofs_z: float = _num(-3000.0, 3000.0)
    compass_motct: int = _num(
        0, 2
    )  # 0 no motor compensation, 2 per battery amp (1 throttle: not modelled)
    compass_mot_x: float = _num(-1000.0, 1000.0)  # mGauss per A of battery current (added)
    compass_mot_y: float = _num(-1000.0, 1000.0)
    compass_mot_z: float = _num(-1000.0, 1000.0)
    # EKF3's drag fusion (docs/estimator.md "Drag fusion"): the rotors' momentum drag per m/s of
    # air speed over the mass, 1/s (EK3_DRAG_MCOEF; 0 turns the drag fusion off)
    ek3_drag_mcoef: float = _num(0.0, 10.0)


# --- sensors (docs/sensors.md) ----------------------------------------------------------------
# Vectors are 3 numbers in body FRD axes unless the name says otherwise; densities are per
# root hertz (rt_hz); every rate must divide the physics rate into whole ticks.


@dataclass(frozen=True, slots=True)
class ImuParams:
    """Gyro and accelerometer sampled at the physics rate (sitl/physics/sensors/imu.py)."""

    pos_frd_m: tuple[float, ...] = _num(-20.0, 20.0)  # IMU place relative to the CG (3)
    gyro_noise_density_rad_s_rt_hz: float = _num(0.0, 1.0)  # white noise N
    gyro_bias_walk_rad_s2_rt_hz: float = _num(0.0, 1.0)  # Gauss-Markov driving density
    gyro_bias_tau_s: float = _num(0.0, 1e7, lo_open=True)  # its correlation time
    gyro_turn_on_sigma_rad_s: float = _num(0.0, 1.0)  # bias drawn once at start, per axis
    gyro_scale_error: tuple[float, ...] = _num(-0.5, 0.5)  # per axis, fraction (3)
    gyro_range_rad_s: float = _num(0.0, 1000.0, lo_open=True)  # saturation, +-
    gyro_lsb_rad_s: float = _num(0.0, 1.0)  # quantisation step (0: none)
    gyro_bandwidth_hz: float = _num(0.0, 1e5)  # first-order sampling filter (0: none)
    accel_noise_density_m_s2_rt_hz: float = _num(0.0, 10.0)
    accel_bias_walk_m_s3_rt_hz: float = _num(0.0, 10.0)
    accel_bias_tau_s: float = _num(0.0, 1e7, lo_open=True)
    accel_turn_on_sigma_m_s2: float = _num(0.0, 10.0)
    accel_scale_error: tuple[float, ...] = _num(-0.5, 0.5)  # (3)
    accel_range_m_s2: float = _num(0.0, 10000.0, lo_open=True)
    accel_lsb_m_s2: float = _num(0.0, 10.0)
    accel_bandwidth_hz: float = _num(0.0, 1e5)
    # rotor vibration: amplitude of rotor i = imbalance_i x k x thrust_i (docs/sensors.md)
    vib_accel_m_s2_per_n: float = _num(0.0, 10.0)
    vib_gyro_rad_s_per_n: float = _num(0.0, 1.0)
    vib_axial_ratio: float = _num(0.0, 10.0)  # body-z amplitude / in-plane amplitude
    rotor_imbalance: tuple[float, ...] = _num(0.0, 100.0)  # per rotor, paper order (12)
    # the estimator's level-pad prior (EstimatorParams.boot_level_sigma_rad): the IMU's tilt,
    # 1 sigma, when the vehicle boots standing on its gear (0: no prior); the model ignores it
    level_sigma_deg: float = _num(0.0, 10.0)


@dataclass(frozen=True, slots=True)
class GnssParams:
    """GNSS receiver (sitl/physics/sensors/gnss.py)."""

    rate_hz: int = _num(1, 100)
    lag_ms: float = _num(0.0, 500.0)  # the output is the truth of lag_ms ago
    lock_time_s: float = _num(0.0, 3600.0)  # no fix before this time after boot
    numsats: int = _num(0, 64)
    uere_m: float = _num(0.0, 100.0)  # 1-sigma user equivalent range error
    hdop: float = _num(0.1, 50.0, lo_open=True)  # at `numsats` satellites
    vdop: float = _num(0.1, 50.0, lo_open=True)
    drift_tau_s: float = _num(0.0, 1e5, lo_open=True)  # first-order Gauss-Markov drift
    pos_noise_density_xy_m_rt_hz: float = _num(0.0, 100.0)  # white, per horizontal axis
    pos_noise_density_z_m_rt_hz: float = _num(0.0, 100.0)
    vel_noise_xy_m_s: float = _num(0.0, 100.0)  # white, 1 sigma per sample and axis
    vel_noise_z_m_s: float = _num(0.0, 100.0)


@dataclass(frozen=True, slots=True)
class BaroParams:
    """Barometer on the ISA standard atmosphere (sitl/physics/sensors/baro.py)."""

    rate_hz: int = _num(1, 10000)
    noise_pa: float = _num(0.0, 1e4)  # white, 1 sigma per sample
    drift_m_rt_s: float = _num(0.0, 100.0)  # random walk of the altitude it reads
    temp_offset_k: float = _num(-100.0, 100.0)  # sensor temperature above ISA
    temp_sigma_k: float = _num(0.0, 100.0)  # slow temperature wander (Gauss-Markov)
    temp_tau_s: float = _num(0.0, 1e6, lo_open=True)


@dataclass(frozen=True, slots=True)
class MagParams:
    """Magnetometer (sitl/physics/sensors/magnetometer.py)."""

    rate_hz: int = _num(1, 10000)
    declination_deg: float = _num(-180.0, 180.0)  # at home, east positive
    inclination_deg: float = _num(-90.0, 90.0)  # at home, down positive
    intensity_mgauss: float = _num(0.0, 1e4)  # total field at home
    noise_mgauss: float = _num(0.0, 1e4)  # white, 1 sigma per sample and axis
    hard_iron_mgauss: tuple[float, ...] = _num(-1e4, 1e4)  # offset (3)
    soft_iron: tuple[float, ...] = _num(-10.0, 10.0)  # 3x3 row-major (9)
    current_mgauss_per_a: tuple[float, ...] = _num(-100.0, 100.0)  # per A of total (3)


@dataclass(frozen=True, slots=True)
class RangefinderParams:
    """Downward rangefinder (sitl/physics/sensors/rangefinder.py)."""

    rate_hz: int = _num(1, 10000)
    min_m: float = _num(0.0, 1000.0)
    max_m: float = _num(0.0, 10000.0, lo_open=True)
    noise_m: float = _num(0.0, 100.0)  # white, 1 sigma per sample
    pos_frd_m: tuple[float, ...] = _num(-20.0, 20.0)  # its place relative to the CG (3)


@dataclass(frozen=True, slots=True)
class SensorsParams:
    imu: ImuParams
    gnss: GnssParams
    baro: BaroParams
    mag: MagParams
    rangefinder: RangefinderParams


@dataclass(frozen=True, slots=True)
class Params:
    """All the parameters of one airframe; `source` is the file it was loaded from."""

    vehicle: VehicleParams
    inertia: InertiaParams
    geometry: GeometryParams
    rotor: RotorParams
    coax: CoaxParams
    motor: MotorParams
    esc: EscParams
    battery: BatteryParams
    drag: DragParams
    environment: EnvironmentParams
    home: HomeParams
    rates: RatesParams
    autopilot: AutopilotParams
    sensors: SensorsParams
    source: str = ""


def default_params_path() -> Path:
    """The default airframe, `params/dodeca_pav.toml`, wherever the package is installed."""
    return default_params_dir() / "dodeca_pav.toml"


def default_params_dir() -> Path:
    here = Path(__file__).resolve().parent
    for candidate in (here / "_params", here.parent / "params"):
        if (candidate / "dodeca_pav.toml").is_file():
            return candidate
    raise ParamError(str(here / "_params"), "<file>", None, "the packaged default airframe")


def load_params(path: str | Path | None = None) -> Params:
    """Load and validate a parameter file (default: the packaged `dodeca_pav.toml`)."""
    file = Path(path) if path is not None else default_params_path()
    table = _read_with_extends(file, ())
    table.pop("extends", None)
    params = _build(Params, table, str(file), "", skip={"source"})
    params = _replace_source(params, str(file))
    _check_cross(params, str(file))
    return params


def params_to_dict(params: Params) -> dict[str, Any]:
    """The parameter set as nested plain data (TOML- and JSON-friendly), `source` left out."""

    def conv(obj: Any) -> Any:
        if is_dataclass(obj):
            return {f.name: conv(getattr(obj, f.name)) for f in fields(obj) if f.name != "source"}
        if isinstance(obj, dict):
            return {k: conv(v) for k, v in obj.items()}
        if isinstance(obj, tuple):
            return [conv(v) for v in obj]
        return obj

    return conv(params)  # type: ignore[no-any-return]


def params_from_dict(table: dict[str, Any], source: str = "<dict>") -> Params:
    """Inverse of `params_to_dict`, with the same validation as `load_params`."""
    params = _build(Params, dict(table), source, "", skip={"source"})
    params = _replace_source(params, source)
    _check_cross(params, source)
    return params


# --- loading -------------------------------------------------------------------------------


def _read_with_extends(file: Path, chain: tuple[Path, ...]) -> dict[str, Any]:
    name = str(file)
    try:
        with open(file, "rb") as fh:
            table = tomllib.load(fh)
    except FileNotFoundError:
        raise ParamError(name, "<file>", name, "an existing parameter file") from None
    except IsADirectoryError:
        raise ParamError(name, "<file>", name, "a file, not a directory") from None
    except OSError as exc:
        raise ParamError(name, "<file>", name, f"a readable file ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParamError(name, "<toml>", str(exc), "valid TOML") from None
    base_name = table.get("extends")
    if base_name is None:
        return table
    if not isinstance(base_name, str) or not base_name:
        raise ParamError(name, "extends", base_name, "the name of a base parameter file")
    base_file = (file.parent / base_name).resolve()
    if base_file in chain or base_file == file.resolve():
        raise ParamError(name, "extends", base_name, "a base file that does not extend itself")
    base = _read_with_extends(base_file, chain + (file.resolve(),))
    base.pop("extends", None)
    return _deep_merge(base, table)


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _replace_source(params: Params, source: str) -> Params:
    values = {f.name: getattr(params, f.name) for f in fields(params)}
    values["source"] = source
    return Params(**values)


def _build(
    cls: type, table: Any, file: str, prefix: str, skip: frozenset[str] | set[str] = frozenset()
) -> Any:
    where = prefix.rstrip(".") or "<top level>"
    if not isinstance(table, dict):
        raise ParamError(file, where, table, f"a table of {cls.__name__} keys")
    hints = typing.get_type_hints(cls)
    flds = [f for f in fields(cls) if f.name not in skip]
    known = {f.name for f in flds}
    for key, value in table.items():
        if key not in known:
            raise ParamError(file, prefix + key, value, f"one of the known keys {sorted(known)}")
    values: dict[str, Any] = {}
    for f in flds:
        key = prefix + f.name
        if f.name not in table:
            if f.default is not MISSING:
                values[f.name] = f.default
                continue
            raise ParamError(file, key, None, "a value (the key is missing)")
        values[f.name] = _convert(hints[f.name], table[f.name], f.metadata, file, key)
    return cls(**values)


def _convert(typ: Any, value: Any, meta: Any, file: str, key: str) -> Any:
    origin = typing.get_origin(typ)
    if is_dataclass(typ):
        return _build(typing.cast(type, typ), value, file, key + ".")
    if origin is dict:
        _, inner = typing.get_args(typ)
        if not isinstance(value, dict) or not value:
            raise ParamError(file, key, value, "a table of named sub-tables")
        return {
            name: _convert(inner, sub, {}, file, f"{key}.{name}") for name, sub in value.items()
        }
    if origin is tuple:
        (inner, _) = typing.get_args(typ)
        if not isinstance(value, list) or not value:
            raise ParamError(file, key, value, "a non-empty array of numbers")
        return tuple(_convert(inner, v, meta, file, f"{key}[{i}]") for i, v in enumerate(value))
    if typ is bool:
        if not isinstance(value, bool):
            raise ParamError(file, key, value, "true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ParamError(file, key, value, "a string")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ParamError(file, key, value, f"one of {list(choices)}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamError(file, key, value, "an integer")
        if abs(value) > 2**53:
            raise ParamError(file, key, value, "an integer of a sensible size")
        _check_range(float(value), meta, file, key, value)
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(file, key, value, "a number")
        try:
            number = float(value)
        except OverflowError:
            raise ParamError(file, key, value, "a finite number") from None
        if not math.isfinite(number):
            raise ParamError(file, key, value, "a finite number")
        _check_range(number, meta, file, key, value)
        return number
    raise TypeError(f"unsupported parameter type {typ!r} for {key}")  # a programming error


def _check_range(number: float, meta: Any, file: str, key: str, value: Any) -> None:
    lo = meta.get("lo", -_INF)
    hi = meta.get("hi", _INF)
    lo_open = meta.get("lo_open", False)
    below = number <= lo if lo_open else number < lo
    if below or number > hi:
        left = "(" if lo_open else "["
        raise ParamError(file, key, value, f"a value in {left}{lo:g}, {hi:g}]")


def _check_cross(p: Params, file: str) -> None:
    """Checks that involve more than one key."""
    inertia = p.inertia.matrix()
    if not _positive_definite(inertia):
        raise ParamError(file, "inertia", inertia, "a positive definite inertia tensor")
    rates = p.rates
    for name in ("autopilot_hz", "position_hz"):
        hz = getattr(rates, name)
        if hz > rates.physics_hz or rates.physics_hz % hz:
            raise ParamError(
                file,
                f"rates.{name}",
                hz,
                f"a rate that divides physics_hz = {rates.physics_hz} into whole ticks",
            )
    if rates.autopilot_hz % rates.position_hz:
        raise ParamError(
            file,
            "rates.position_hz",
            rates.position_hz,
            f"a rate that divides autopilot_hz = {rates.autopilot_hz}",
        )
    if 1_000_000 % rates.physics_hz:
        raise ParamError(
            file,
            "rates.physics_hz",
            rates.physics_hz,
            "a rate that divides 1 s into whole microseconds",
        )
    g = p.geometry
    if len(g.cg_offset_frd_m) != 3:
        raise ParamError(file, "geometry.cg_offset_frd_m", list(g.cg_offset_frd_m), "3 numbers")
    if g.cg_moved_mass_kg > p.vehicle.mass_kg:
        raise ParamError(
            file,
            "geometry.cg_moved_mass_kg",
            g.cg_moved_mass_kg,
            f"at most the vehicle's mass, {p.vehicle.mass_kg:g} kg",
        )
    low_rotor_z = max(g.upper_rotor_z_m, g.lower_rotor_z_m)
    if g.gear_height_m <= low_rotor_z:
        raise ParamError(
            file,
            "geometry.gear_height_m",
            g.gear_height_m,
            f"more than the lowest rotor's {low_rotor_z:g} m below the CG (rotors off the ground)",
        )
    b = p.battery
    if len(b.ocv_soc) != len(b.ocv_cell_v) or len(b.ocv_soc) < 2:
        raise ParamError(
            file,
            "battery.ocv_cell_v",
            list(b.ocv_cell_v),
            f"{len(b.ocv_soc)} voltages, one per ocv_soc entry",
        )
    if any(b2 <= b1 for b1, b2 in zip(b.ocv_soc, b.ocv_soc[1:], strict=False)):
        raise ParamError(
            file, "battery.ocv_soc", list(b.ocv_soc), "strictly ascending states of charge"
        )
    if any(v2 < v1 for v1, v2 in zip(b.ocv_cell_v, b.ocv_cell_v[1:], strict=False)):
        raise ParamError(
            file,
            "battery.ocv_cell_v",
            list(b.ocv_cell_v),
            "voltages that do not fall as charge rises",
        )
    full_v = b.cells_series * b.ocv_cell_v[-1]
    if b.cutoff_v >= full_v:
        raise ParamError(
            file, "battery.cutoff_v", b.cutoff_v, f"a voltage below the full pack's {full_v:g} V"
        )
    _check_sensors(p, file)
    if p.esc.gain_set not in p.esc.gains:
        raise ParamError(
            file, "esc.gain_set", p.esc.gain_set, f"one of the gain sets {sorted(p.esc.gains)}"
        )


def _check_sensors(p: Params, file: str) -> None:
    """Sensor rates that divide the physics rate; vectors of the right length."""
    s = p.sensors
    for name in ("gnss", "baro", "mag", "rangefinder"):
        hz = getattr(s, name).rate_hz
        if hz > p.rates.physics_hz or p.rates.physics_hz % hz:
            raise ParamError(
                file,
                f"sensors.{name}.rate_hz",
                hz,
                f"a rate that divides physics_hz = {p.rates.physics_hz} into whole ticks",
            )
    sizes = (
        ("imu.pos_frd_m", s.imu.pos_frd_m, 3),
        ("imu.gyro_scale_error", s.imu.gyro_scale_error, 3),
        ("imu.accel_scale_error", s.imu.accel_scale_error, 3),
        ("imu.rotor_imbalance", s.imu.rotor_imbalance, 12),
        ("mag.hard_iron_mgauss", s.mag.hard_iron_mgauss, 3),
        ("mag.soft_iron", s.mag.soft_iron, 9),
        ("mag.current_mgauss_per_a", s.mag.current_mgauss_per_a, 3),
        ("rangefinder.pos_frd_m", s.rangefinder.pos_frd_m, 3),
    )
    for key, value, n in sizes:
        if len(value) != n:
            raise ParamError(file, f"sensors.{key}", list(value), f"{n} numbers")
    if s.rangefinder.min_m >= s.rangefinder.max_m:
        raise ParamError(file, "sensors.rangefinder.min_m", s.rangefinder.min_m, "less than max_m")
    lag_ticks = round(s.gnss.lag_ms * 1e-3 * p.rates.physics_hz)
    if lag_ticks >= 512:  # the GNSS ring buffer's length (sitl/physics/sensors/layout.py)
        raise ParamError(
            file, "sensors.gnss.lag_ms", s.gnss.lag_ms, "a lag of fewer than 512 physics ticks"
        )


def _positive_definite(m: tuple[tuple[float, float, float], ...]) -> bool:
    # Sylvester's criterion on the symmetric 3x3 tensor.
    a, b, c = m[0]
    _, e, f = m[1]
    i = m[2][2]
    d1 = a
    d2 = a * e - b * b
    d3 = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
    return d1 > 0 and d2 > 0 and d3 > 0
