"""Shared set-up of the sensor tests: the default sensors, or quiet ones, in a SensorBank."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from sitl.params import SensorsParams, load_params
from sitl.physics.sensors.bank import SensorBank

G = 9.80665
HOME_ALT_M = 584.0


def default_sensors() -> SensorsParams:
    return load_params().sensors


def quiet_imu(**changes: Any) -> Any:
    """The default IMU with every error off (and the changes given)."""
    imu = default_sensors().imu
    off = dict(
        pos_frd_m=(0.0, 0.0, 0.0),
        gyro_noise_density_rad_s_rt_hz=0.0,
        gyro_bias_walk_rad_s2_rt_hz=0.0,
        gyro_turn_on_sigma_rad_s=0.0,
        gyro_scale_error=(0.0, 0.0, 0.0),
        gyro_lsb_rad_s=0.0,
        gyro_bandwidth_hz=0.0,
        accel_noise_density_m_s2_rt_hz=0.0,
        accel_bias_walk_m_s3_rt_hz=0.0,
        accel_turn_on_sigma_m_s2=0.0,
        accel_scale_error=(0.0, 0.0, 0.0),
        accel_lsb_m_s2=0.0,
        accel_bandwidth_hz=0.0,
        vib_accel_m_s2_per_n=0.0,
        vib_gyro_rad_s_per_n=0.0,
    )
    off.update(changes)
    return dataclasses.replace(imu, **off)


def sensors_with(**sections: Any) -> SensorsParams:
    """The default sensors with some sections replaced (imu=..., gnss=...)."""
    return dataclasses.replace(default_sensors(), **sections)


def bank(
    sensors: SensorsParams | None = None, seed: int = 7, block_samples: int = 1024
) -> SensorBank:
    return SensorBank.from_seed(
        sensors if sensors is not None else default_sensors(),
        np.random.SeedSequence(seed),
        physics_hz=1000,
        home_alt_m=HOME_ALT_M,
        block_samples=block_samples,
    )
