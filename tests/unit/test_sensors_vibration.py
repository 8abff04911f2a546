"""The IMU's vibration metric and clip count (ArduPilot's AP_InertialSensor, what VIBRATION
carries), from `SensorBank.vibration()`, against the analytic response of its two filters to a
known sine (SIM_ACC1_RND with SIM_VIB_FREQ_X: ArduPilot's own way of shaking the IMU)."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from sensor_setup import G, bank, quiet_imu, sensors_with  # tests/unit is on sys.path

from sitl.physics.sensors import layout as L
from sitl.physics.sensors.bank import Fault
from sitl.physics.sensors.layout import VIBE_FLOOR_HZ

DT_S = 1e-3


def _floor_rejection(freq_hz: float) -> float:
    """|1 - H(e^jwT)| of the floor filter y += g (x - y), g = dt / (dt + 1 / (2 pi f_c)): the
    part of a sine at `freq_hz` that is left once its 5 Hz floor is taken off."""
    g = DT_S / (DT_S + 1.0 / (2.0 * math.pi * VIBE_FLOOR_HZ))
    z1 = cmath.exp(-1j * 2.0 * math.pi * freq_hz * DT_S)
    return abs(1.0 - g / (1.0 - (1.0 - g) * z1))


@pytest.mark.parametrize(("amp_m_s2", "freq_hz"), [(3.0, 40.0), (0.5, 120.0)])
def test_a_known_sine_gives_back_its_rms(amp_m_s2: float, freq_hz: float) -> None:
    """A sine of amplitude A on x alone reads A / sqrt(2) (times the floor filter's rejection
    at its frequency) within 3 %: the 2 Hz smoothing of the square leaves a ripple of
    about f_c / 2f (1.3 % of the RMS at 40 Hz); y and z stay at zero."""
    b = bank(sensors_with(imu=quiet_imu()))
    b.set_fault(Fault.ACCEL_RND_M_S2, amp_m_s2)
    b.set_fault(Fault.VIB_FREQ_X_HZ, freq_hz)
    b.set_fault(Fault.VIB_FREQ_Y_HZ, 1e-6)  # y, z: a sine too slow to move in 5 s (~0)
    b.set_fault(Fault.VIB_FREQ_Z_HZ, 1e-6)
    b.set_truth(time_us=0)
    b.run(5000)  # 5 s: ten time constants of the 2 Hz filter
    vibe = b.vibration()
    expected = amp_m_s2 / math.sqrt(2.0) * _floor_rejection(freq_hz)
    assert vibe.vibe_frd_m_s2[0] == pytest.approx(expected, rel=0.03)
    assert vibe.vibe_frd_m_s2[1] < 1e-3 and vibe.vibe_frd_m_s2[2] < 1e-3
    assert vibe.clips == 0


def test_a_still_quiet_imu_reads_no_vibration_and_the_default_noise_its_sigma() -> None:
    b = bank(sensors_with(imu=quiet_imu()))
    b.set_truth(time_us=0)
    b.run(3000)
    assert max(b.vibration().vibe_frd_m_s2) < 1e-9
    # the default IMU at rest: white noise N sqrt(fs) through the 250 Hz first-order sampling
    # filter (variance x g / (2 - g)), nearly all of it above the 5 Hz floor
    d = bank()
    d.set_truth(time_us=0)
    d.run(5000)
    g = d.p[L.P_A_LP]  # the coefficients the bank derived from the parameters
    sigma = d.p[L.P_A_WHITE] * math.sqrt(g / (2.0 - g))
    for v in d.vibration().vibe_frd_m_s2:
        assert v == pytest.approx(sigma, rel=0.15)


def test_clips_count_the_samples_at_the_range_limit() -> None:
    imu = quiet_imu()
    limit = imu.accel_range_m_s2
    b = bank(sensors_with(imu=imu))
    b.set_truth(time_us=0, sf_frd_m_s2=(0.0, 0.0, -G))
    b.run(500)
    assert b.vibration().clips == 0
    b.set_truth(time_us=500_000, sf_frd_m_s2=(0.0, 0.0, -20.0 * G))  # beyond +-16 g: every one
    b.run(400)
    assert b.vibration().clips == 400
    assert b.imu().accel_frd_m_s2[2] == pytest.approx(-limit, abs=imu.accel_lsb_m_s2 + 1e-9)
    # a sine of 170 m/s^2 at 10 Hz on x over +-156.9: the samples where |A sin| reaches it
    c = bank(sensors_with(imu=imu))
    c.set_fault(Fault.ACCEL_RND_M_S2, 170.0)
    c.set_fault(Fault.VIB_FREQ_X_HZ, 10.0)
    c.set_fault(Fault.VIB_FREQ_Y_HZ, 1e-6)
    c.set_fault(Fault.VIB_FREQ_Z_HZ, 1e-6)
    c.set_truth(time_us=0, sf_frd_m_s2=(0.0, 0.0, 0.0))
    n = 1000
    c.run(n)
    t_s = np.arange(1, n + 1) * DT_S
    expected = int(np.count_nonzero(np.abs(170.0 * np.sin(2.0 * np.pi * 10.0 * t_s)) >= limit))
    assert expected > 50
    assert c.vibration().clips == expected
