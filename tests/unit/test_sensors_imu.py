"""The IMU model against analytic oracles: Allan deviation (noise density, Gauss-Markov bias),
lever arm, scale factor, saturation, quantisation, sampling filter, vibration, faults and the
autopilot's accumulated samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_setup import G, bank, default_sensors, quiet_imu, sensors_with

from sitl.physics.sensors import layout as L
from sitl.physics.sensors.bank import Fault
from sitl.physics.sensors.imu import imu_run_binned

ALLAN_SECONDS = 100_000  # the 1e5 simulated seconds, at 1 kHz
BIN_TICKS = 100  # 0.1 s averages kept on the fly


def _gm_avar(tau: np.ndarray, t_c: float) -> np.ndarray:
    """Allan variance of a first-order Gauss-Markov process of unit driving density and
    correlation time t_c: (T^2 / tau) [1 - T / (2 tau) (3 - 4 e^{-tau/T} + e^{-2 tau/T})];
    tends to tau / 3 (random walk) for tau << T."""
    x = tau / t_c
    return t_c**2 / tau * (1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / (2.0 * x))


def _overlapping_avar(means: np.ndarray, tau0: float, ms: np.ndarray) -> np.ndarray:
    """Overlapping Allan variance from consecutive averages over tau0 (one column)."""
    theta = np.concatenate(([0.0], np.cumsum(means) * tau0))
    out = []
    for m in ms:
        d = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
        out.append(np.mean(d * d) / (2.0 * (m * tau0) ** 2))
    return np.array(out)


@pytest.mark.slow
def test_allan_deviation_gives_back_noise_density_and_bias_parameters() -> None:
    imu = default_sensors().imu
    # vibration off; saturation, quantisation and the 250 Hz filter stay on (far below the noise)
    sensors = sensors_with(imu=quiet_imu(
        gyro_noise_density_rad_s_rt_hz=imu.gyro_noise_density_rad_s_rt_hz,
        gyro_bias_walk_rad_s2_rt_hz=imu.gyro_bias_walk_rad_s2_rt_hz,
        gyro_turn_on_sigma_rad_s=imu.gyro_turn_on_sigma_rad_s,
        gyro_lsb_rad_s=imu.gyro_lsb_rad_s,
        gyro_bandwidth_hz=imu.gyro_bandwidth_hz,
        accel_noise_density_m_s2_rt_hz=imu.accel_noise_density_m_s2_rt_hz,
        accel_bias_walk_m_s3_rt_hz=imu.accel_bias_walk_m_s3_rt_hz,
        accel_turn_on_sigma_m_s2=imu.accel_turn_on_sigma_m_s2,
        accel_lsb_m_s2=imu.accel_lsb_m_s2,
        accel_bandwidth_hz=imu.accel_bandwidth_hz,
    ))  # fmt: skip
    b = bank(sensors, seed=2026, block_samples=1 << 16)
    b.set_truth(time_us=0)
    n_ticks = ALLAN_SECONDS * 1000
    bins = np.zeros((n_ticks // BIN_TICKS, 6))
    done = 0
    while done < n_ticks:
        k = min(b.ticks_until_refill(b.truth[L.U_TIME] + 1000.0), n_ticks - done)
        assert imu_run_binned(k, done, BIN_TICKS, *b.arrays, bins) == k
        done += k
        b.refill()
    means = bins / BIN_TICKS
    tau0 = BIN_TICKS * 1e-3
    ms = np.unique(np.round(np.logspace(0, math.log10(len(means) // 10), 40)).astype(int))
    tau = ms * tau0
    for cols, n_true, k_true, t_c in (
        ((0, 1, 2), imu.gyro_noise_density_rad_s_rt_hz, imu.gyro_bias_walk_rad_s2_rt_hz,
         imu.gyro_bias_tau_s),
        ((3, 4, 5), imu.accel_noise_density_m_s2_rt_hz, imu.accel_bias_walk_m_s3_rt_hz,
         imu.accel_bias_tau_s),
    ):  # fmt: skip
        avar = np.mean([_overlapping_avar(means[:, c], tau0, ms) for c in cols], axis=0)
        # AVAR = N^2 / tau + K^2 gm(tau): linear in (N^2, K^2), fitted in relative error
        a = np.column_stack((1.0 / tau, _gm_avar(tau, t_c))) / avar[:, None]
        (n2, k2), *_ = np.linalg.lstsq(a, np.ones_like(tau), rcond=None)
        n_fit, k_fit = math.sqrt(n2), math.sqrt(k2)
        assert n_fit == pytest.approx(n_true, rel=0.10), (n_fit, n_true)
        assert k_fit == pytest.approx(k_true, rel=0.10), (k_fit, k_true)
        # and the short-tau slope alone: sigma(tau) = N / sqrt(tau)
        short = tau <= 0.2  # where the bias adds under 2 % (the accel's reaches 8 % at 1 s)
        n_short = np.sqrt(np.mean(avar[short] * tau[short]))
        assert n_short == pytest.approx(n_true, rel=0.10)


def test_white_noise_per_sample_is_density_times_root_rate() -> None:
    imu = default_sensors().imu
    b = bank(sensors_with(imu=quiet_imu(
        gyro_noise_density_rad_s_rt_hz=imu.gyro_noise_density_rad_s_rt_hz,
        accel_noise_density_m_s2_rt_hz=imu.accel_noise_density_m_s2_rt_hz,
    )))  # fmt: skip
    b.set_truth(time_us=0)
    n = 20_000
    bins = np.zeros((n, 6))
    done = 0
    while done < n:
        k = min(b.ticks_until_refill(b.truth[L.U_TIME] + 1000.0), n - done)
        imu_run_binned(k, done, 1, *b.arrays, bins)
        done += k
        b.refill()
    sd = bins.std(axis=0)
    root_fs = math.sqrt(1000.0)
    assert sd[:3] == pytest.approx([imu.gyro_noise_density_rad_s_rt_hz * root_fs] * 3, rel=0.03)
    assert sd[3:] == pytest.approx([imu.accel_noise_density_m_s2_rt_hz * root_fs] * 3, rel=0.03)
    assert bins[:, 5].mean() == pytest.approx(-G, abs=1e-3)


def test_turn_on_bias_is_the_first_draws_of_the_imu_stream() -> None:
    imu = default_sensors().imu
    b = bank(sensors_with(imu=quiet_imu(
        gyro_turn_on_sigma_rad_s=imu.gyro_turn_on_sigma_rad_s,
        accel_turn_on_sigma_m_s2=imu.accel_turn_on_sigma_m_s2,
    )), seed=11)  # fmt: skip
    first = np.random.Generator(np.random.PCG64(np.random.SeedSequence(11).spawn(5)[0]))
    on = first.standard_normal(6)
    b.set_truth(time_us=1000, sf_frd_m_s2=(0.0, 0.0, 0.0))
    b.tick()
    s = b.imu()
    assert s.gyro_frd_rad_s == pytest.approx(on[:3] * imu.gyro_turn_on_sigma_rad_s, abs=1e-15)
    assert s.accel_frd_m_s2 == pytest.approx(on[3:] * imu.accel_turn_on_sigma_m_s2, abs=1e-15)


def test_lever_arm_gives_tangential_and_centripetal_terms() -> None:
    b = bank(sensors_with(imu=quiet_imu(pos_frd_m=(0.1, 0.0, -0.2))))
    b.set_truth(
        time_us=1000, rates_frd_rad_s=(0.0, 0.0, 2.0), rate_accel_frd_rad_s2=(0.0, 0.0, 1.0)
    )
    b.tick()
    # alpha x r = (0, 0.1, 0); omega x (omega x r) = (-omega^2 r_x, 0, 0) = (-0.4, 0, 0)
    assert b.imu().accel_frd_m_s2 == pytest.approx((-0.4, 0.1, -G), abs=1e-12)
    assert b.imu().gyro_frd_rad_s == pytest.approx((0.0, 0.0, 2.0), abs=1e-15)


def test_scale_factor_saturation_and_quantisation() -> None:
    imu = default_sensors().imu
    b = bank(sensors_with(imu=quiet_imu(gyro_scale_error=(0.01, -0.02, 0.0),
                                        accel_scale_error=(0.0, 0.0, 0.005))))  # fmt: skip
    b.set_truth(time_us=1000, rates_frd_rad_s=(1.0, 1.0, 0.0))
    b.tick()
    assert b.imu().gyro_frd_rad_s == pytest.approx((1.01, 0.98, 0.0), abs=1e-12)
    assert b.imu().accel_frd_m_s2[2] == pytest.approx(-G * 1.005, abs=1e-12)
    lsb_g, lsb_a = imu.gyro_lsb_rad_s, imu.accel_lsb_m_s2
    b = bank(sensors_with(imu=quiet_imu(gyro_lsb_rad_s=lsb_g, accel_lsb_m_s2=lsb_a)))
    b.set_truth(time_us=1000, rates_frd_rad_s=(50.0, -50.0, 0.0123456),
                sf_frd_m_s2=(400.0, 0.0, -G))  # fmt: skip
    b.tick()
    g, a = b.imu().gyro_frd_rad_s, b.imu().accel_frd_m_s2
    r_g = math.floor(imu.gyro_range_rad_s / lsb_g + 0.5) * lsb_g
    assert g[0] == pytest.approx(r_g, abs=1e-12) and g[1] == pytest.approx(-r_g, abs=1e-12)
    assert g[2] == pytest.approx(round(0.0123456 / lsb_g) * lsb_g, abs=1e-15)
    assert abs(g[2] - 0.0123456) <= lsb_g / 2
    assert a[0] == pytest.approx(math.floor(imu.accel_range_m_s2 / lsb_a + 0.5) * lsb_a)
    assert a[2] == pytest.approx(round(-G / lsb_a) * lsb_a, abs=1e-12)


def test_sampling_filter_is_an_exact_first_order_lag() -> None:
    bw = 50.0
    b = bank(sensors_with(imu=quiet_imu(gyro_bandwidth_hz=bw)))
    b.set_truth(time_us=1000)
    b.tick()  # starts the filter at rest
    b.truth[L.U_RATES] = 1.0
    b.run(20)
    assert b.imu().gyro_frd_rad_s[0] == pytest.approx(1.0 - math.exp(-2 * math.pi * bw * 0.02))


def test_vibration_is_at_each_rotor_speed_with_amplitude_growing_with_thrust() -> None:
    k_a, k_g = 1e-3, 2e-5
    imbalance = (1.0,) * 6 + (2.0,) + (1.0,) * 5
    b = bank(sensors_with(imu=quiet_imu(vib_accel_m_s2_per_n=k_a, vib_gyro_rad_s_per_n=k_g,
                                        rotor_imbalance=imbalance)))  # fmt: skip
    speed = [0.0] * 12
    thrust = [0.0] * 12
    speed[0], thrust[0] = 2 * math.pi * 40.0, 200.0  # rotor 1 (upper, CW) at 40 Hz
    speed[6], thrust[6] = 2 * math.pi * 25.0, 100.0  # rotor 7 (lower, CCW) at 25 Hz, imbalance 2
    b.set_truth(time_us=0, rotor_speed_rad_s=speed, rotor_thrust_n=thrust,
                sf_frd_m_s2=(0.0, 0.0, 0.0))  # fmt: skip
    n = 1000  # 1 s: whole periods of both
    ax = np.empty(n)
    gy = np.empty(n)
    for i in range(n):
        b.run(1)
        ax[i] = b.imu().accel_frd_m_s2[0]
        gy[i] = b.imu().gyro_frd_rad_s[1]
    spec = np.abs(np.fft.rfft(ax)) * 2.0 / n  # 1 Hz bins: amplitude per frequency
    assert spec[40] == pytest.approx(k_a * 200.0, rel=1e-3)
    assert spec[25] == pytest.approx(k_a * 2.0 * 100.0, rel=1e-3)
    assert np.delete(spec, [25, 40]).max() < 1e-3 * spec[40]
    spec_g = np.abs(np.fft.rfft(gy)) * 2.0 / n
    assert spec_g[40] == pytest.approx(k_g * 200.0, rel=1e-3)
    assert spec_g[25] == pytest.approx(k_g * 2.0 * 100.0, rel=1e-3)


def test_accumulated_sample_for_a_slower_autopilot() -> None:
    imu = default_sensors().imu
    b = bank(sensors_with(imu=quiet_imu(
        gyro_noise_density_rad_s_rt_hz=imu.gyro_noise_density_rad_s_rt_hz)))  # fmt: skip
    b.set_truth(time_us=0, rates_frd_rad_s=(0.1, 0.0, 0.0))
    samples = []
    for _ in range(4):  # one 250 Hz autopilot period
        b.run(1)
        samples.append(b.imu().gyro_frd_rad_s)
    d = b.take_imu()
    assert d.count == 4 and d.dt_s == pytest.approx(0.004)
    assert d.gyro_frd_rad_s == pytest.approx(tuple(np.mean(samples, axis=0)), abs=1e-15)
    assert d.dangle_frd_rad == pytest.approx(tuple(np.sum(samples, axis=0) * 1e-3), abs=1e-15)
    assert d.accel_frd_m_s2 == pytest.approx((0.0, 0.0, -G))
    assert b.take_imu().count == 0


def test_imu_faults_bias_uniform_noise_and_vibration_frequency() -> None:
    b = bank(sensors_with(imu=quiet_imu()))
    b.set_truth(time_us=0)
    b.set_fault(Fault.ACCEL_BIAS_Y_M_S2, 0.5)
    b.set_fault(Fault.GYRO_BIAS_Z_RAD_S, -0.02)
    b.run(1)
    assert b.imu().accel_frd_m_s2 == pytest.approx((0.0, 0.5, -G))
    assert b.imu().gyro_frd_rad_s == pytest.approx((0.0, 0.0, -0.02))
    b.set_fault(Fault.ACCEL_BIAS_Y_M_S2, 0.0)
    b.set_fault(Fault.GYRO_BIAS_Z_RAD_S, 0.0)
    b.set_fault(Fault.ACCEL_RND_M_S2, 2.0)  # ArduPilot: uniform in [-2, 2]
    n = 20_000
    ax = np.empty(n)
    for i in range(n):
        b.run(1)
        ax[i] = b.imu().accel_frd_m_s2[0]
    assert np.abs(ax).max() <= 2.0
    assert ax.var() == pytest.approx(4.0 / 3.0, rel=0.04)  # uniform: a^2 / 3
    hist, _ = np.histogram(ax, bins=8, range=(-2, 2))
    assert hist.min() > 0.85 * n / 8
    b.set_fault(Fault.VIB_FREQ_X_HZ, 30.0)  # the RND amplitude as a 30 Hz sine on x
    for i in range(1000):
        b.run(1)
        ax[i] = b.imu().accel_frd_m_s2[0]
    spec = np.abs(np.fft.rfft(ax[:1000])) * 2.0 / 1000
    assert spec[30] == pytest.approx(2.0, rel=1e-3)
