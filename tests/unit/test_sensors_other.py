"""GNSS, barometer, magnetometer and rangefinder against their parameters and analytic oracles;
the random streams' determinism and independence; the uncompiled path."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sensor_setup import HOME_ALT_M, bank, default_sensors, sensors_with

from sitl import ParamError
from sitl.physics.sensors import layout as L
from sitl.physics.sensors.bank import Fault, SensorBank
from sitl.physics.sensors.baro import isa_altitude_m, isa_pressure_pa, isa_temperature_k
from sitl.physics.sensors.layout import FixType, MagFail, RangefinderStatus, Sensor
from sitl.physics.sensors.tick import sensors_tick
from sitl.rotations import euler_to_quat


def _quiet_gnss(**changes: object) -> object:
    g = dataclasses.replace(
        default_sensors().gnss,
        uere_m=0.0,
        pos_noise_density_xy_m_rt_hz=0.0,
        pos_noise_density_z_m_rt_hz=0.0,
        vel_noise_xy_m_s=0.0,
        vel_noise_z_m_s=0.0,
    )
    return dataclasses.replace(g, **changes)


def _samples(b: object, sensor: Sensor, n_ticks: int, read: object) -> list:
    """Run n ticks one by one; `read()` of every tick on which `sensor` sampled."""
    out = []
    for _ in range(n_ticks):
        b.run(1)  # type: ignore[attr-defined]
        if b.new(sensor):  # type: ignore[attr-defined]
            out.append(read())  # type: ignore[operator]
    return out


# --- GNSS ---------------------------------------------------------------------------------------


def test_gnss_rate_and_latency() -> None:
    b = bank(sensors_with(gnss=_quiet_gnss()))
    v_n = 3.0
    times, north = [], []
    for k in range(1, 3001):
        t_s = k * 1e-3
        b.set_truth(time_us=k * 1000, pos_ned_m=(v_n * t_s, 0.0, -10.0),
                    vel_ned_m_s=(v_n, 0.0, 0.0))  # fmt: skip
        b.tick()
        if b.new(Sensor.GNSS):
            g = b.gnss()
            times.append(g.time_us)
            north.append(g.pos_ned_m[0])
            assert g.fix is FixType.FIX_3D and g.vel_ned_m_s == (v_n, 0.0, 0.0)
            assert g.pos_ned_m[2] == -10.0
    assert times == [200_000 * i for i in range(1, 16)]  # 5 Hz
    lag_s = default_sensors().gnss.lag_ms * 1e-3
    assert north == pytest.approx([v_n * (t * 1e-6 - lag_s) for t in times], abs=1e-12)


def test_gnss_noise_matches_its_accuracy_budget() -> None:
    gnss = dataclasses.replace(default_sensors().gnss, rate_hz=10, drift_tau_s=1e-3)
    b = bank(sensors_with(gnss=gnss))
    b.set_truth(time_us=0, pos_ned_m=(5.0, -2.0, -30.0), vel_ned_m_s=(1.0, 2.0, -0.5))
    pos, vel = [], []
    for _ in range(4000):
        b.run(100)
        assert b.new(Sensor.GNSS)
        g = b.gnss()
        pos.append(g.pos_ned_m)
        vel.append(g.vel_ned_m_s)
    err = np.array(pos) - (5.0, -2.0, -30.0)
    h_acc = gnss.hdop * gnss.uere_m
    v_acc = gnss.vdop * gnss.uere_m
    assert g.h_acc_m == pytest.approx(h_acc) and g.v_acc_m == pytest.approx(v_acc)
    white_xy = gnss.pos_noise_density_xy_m_rt_hz * math.sqrt(10.0)
    white_z = gnss.pos_noise_density_z_m_rt_hz * math.sqrt(10.0)
    expect = [math.hypot(h_acc / math.sqrt(2), white_xy)] * 2 + [math.hypot(v_acc, white_z)]
    assert err.std(axis=0) == pytest.approx(expect, rel=0.05)
    assert math.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2)) == pytest.approx(h_acc, rel=0.05)
    verr = np.array(vel) - (1.0, 2.0, -0.5)
    expect_v = [gnss.vel_noise_xy_m_s] * 2 + [gnss.vel_noise_z_m_s]
    assert verr.std(axis=0) == pytest.approx(expect_v, rel=0.05)
    assert np.abs(err.mean(axis=0)).max() < 0.05


def test_gnss_drift_is_first_order_gauss_markov() -> None:
    tau = 2.0
    gnss = dataclasses.replace(default_sensors().gnss, rate_hz=10, drift_tau_s=tau,
                               pos_noise_density_xy_m_rt_hz=0.0)  # fmt: skip
    b = bank(sensors_with(gnss=gnss))
    b.set_truth(time_us=0)
    north = []
    for _ in range(30_000):
        b.run(100)
        north.append(b.gnss().pos_ned_m[0])
    x = np.array(north)
    x = x - x.mean()
    for lag, expect in ((1, math.exp(-0.1 / tau)), (20, math.exp(-1.0))):
        r = np.mean(x[lag:] * x[:-lag]) / np.mean(x * x)
        assert r == pytest.approx(expect, abs=0.04)


def test_gnss_faults() -> None:
    b = bank(sensors_with(gnss=_quiet_gnss(lock_time_s=1.0)))
    b.set_truth(time_us=0, pos_ned_m=(1.0, 2.0, 3.0))
    fixes = _samples(b, Sensor.GNSS, 2000, lambda: b.gnss().fix)
    assert fixes == [FixType.NO_FIX] * 4 + [FixType.FIX_3D] * 6  # lock at 1 s
    b.set_fault(Fault.GNSS_GLITCH_N_M, 50.0)
    b.set_fault(Fault.GNSS_GLITCH_D_M, -4.0)
    b.run(200)
    assert b.gnss().pos_ned_m == pytest.approx((51.0, 2.0, -1.0))
    b.set_fault(Fault.GNSS_ENABLE, 0.0)
    b.truth[L.U_POS] = 100.0
    b.run(400)
    g = b.gnss()
    assert g.fix is FixType.NO_FIX and g.pos_ned_m == pytest.approx((51.0, 2.0, -1.0))
    b.set_fault(Fault.GNSS_ENABLE, 1.0)
    b.set_fault(Fault.GNSS_RATE_HZ, 10.0)
    b.set_fault(Fault.GNSS_NUMSATS, 5.0)
    times = _samples(b, Sensor.GNSS, 500, lambda: b.gnss().time_us)
    assert np.diff(times).tolist() == [100_000] * (len(times) - 1) and len(times) == 5
    g = b.gnss()
    assert g.pos_ned_m == pytest.approx((150.0, 2.0, -1.0)) and g.numsats == 5
    hdop = default_sensors().gnss.hdop * math.sqrt(10 / 5)
    assert g.hdop == pytest.approx(hdop)
    b.set_fault(Fault.GNSS_NUMSATS, 3.0)
    b.run(100)
    assert b.gnss().fix is FixType.NO_FIX
    with pytest.raises(ParamError, match="SIM_GPS1_HZ"):
        b.set_fault(Fault.GNSS_RATE_HZ, 7.0)


# --- barometer ----------------------------------------------------------------------------------


def test_isa_against_the_standard_table_and_its_inverse() -> None:
    # ICAO standard atmosphere: 0 m 101325 Pa 288.15 K; 1000 m 89874.6 Pa 281.65 K; 2000 m 79495.2
    assert isa_pressure_pa(0.0) == pytest.approx(101325.0, abs=1e-9)
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, abs=0.1)
    assert isa_pressure_pa(2000.0) == pytest.approx(79495.2, abs=0.1)
    assert isa_temperature_k(1000.0) == pytest.approx(281.65)
    assert isa_altitude_m(89874.6) == pytest.approx(1000.0, abs=0.01)
    assert isa_altitude_m(79495.2) == pytest.approx(2000.0, abs=0.01)
    for h in (-300.0, 0.0, 584.0, 1234.5, 5000.0):
        assert isa_altitude_m(isa_pressure_pa(h)) == pytest.approx(h, abs=1e-6)


def test_baro_rate_noise_and_altitude() -> None:
    baro = dataclasses.replace(default_sensors().baro, drift_m_rt_s=0.0, temp_sigma_k=0.0)
    b = bank(sensors_with(baro=baro))
    b.set_truth(time_us=0, pos_ned_m=(0.0, 0.0, -20.0))
    samples = _samples(b, Sensor.BARO, 100_000, b.baro)
    assert [s.time_us for s in samples[:3]] == [20_000, 40_000, 60_000]  # 50 Hz
    assert len(samples) == 5000
    p = np.array([s.pressure_pa for s in samples])
    p_true = isa_pressure_pa(HOME_ALT_M + 20.0)
    assert p.std() == pytest.approx(baro.noise_pa, rel=0.05)
    assert p.mean() == pytest.approx(p_true, abs=0.1)
    alt = np.array([s.altitude_amsl_m for s in samples])
    assert alt == pytest.approx([isa_altitude_m(x) for x in p], abs=1e-9)
    assert samples[-1].temperature_k == pytest.approx(
        isa_temperature_k(HOME_ALT_M + 20.0) + baro.temp_offset_k
    )


def test_baro_drift_walk_and_faults() -> None:
    baro = dataclasses.replace(default_sensors().baro, noise_pa=0.0, drift_m_rt_s=0.0)
    b = bank(sensors_with(baro=baro))
    b.set_truth(time_us=0)
    b.set_fault(Fault.BARO_DRIFT_M_S, 0.1)
    b.run(10_000)
    assert b.baro().altitude_amsl_m == pytest.approx(HOME_ALT_M + 1.0, abs=1e-6)
    b.set_fault(Fault.BARO_DISABLE, 1.0)
    assert _samples(b, Sensor.BARO, 200, b.baro) == []
    b.set_fault(Fault.BARO_DISABLE, 0.0)
    b.set_fault(Fault.BARO_DRIFT_M_S, 0.0)
    b.set_fault(Fault.BARO_RND_M, 0.5)
    alt = np.array([s.altitude_amsl_m for s in _samples(b, Sensor.BARO, 40_000, b.baro)])
    assert np.abs(alt - (HOME_ALT_M + 1.02)).max() <= 0.5 + 1e-6  # drift ran on while disabled
    assert alt.var() == pytest.approx(0.25 / 3.0, rel=0.1)  # uniform in [-0.5, 0.5] m
    # the random walk: q sqrt(t) over many runs (30 s each; the default q is 0.5 m in 10 min)
    walk = dataclasses.replace(default_sensors().baro, noise_pa=0.0)
    assert walk.drift_m_rt_s * math.sqrt(600.0) == pytest.approx(0.5, rel=0.01)
    ends = []
    for seed in range(60):
        w = bank(sensors_with(baro=walk), seed=seed)
        w.set_truth(time_us=0)
        w.run(30_000)
        ends.append(w.baro().altitude_amsl_m - HOME_ALT_M)
    rms = math.sqrt(np.mean(np.square(ends)))
    assert rms == pytest.approx(walk.drift_m_rt_s * math.sqrt(30.0), rel=0.25)


# --- magnetometer -------------------------------------------------------------------------------


def _quiet_mag(**changes: object) -> object:
    m = dataclasses.replace(
        default_sensors().mag,
        noise_mgauss=0.0,
        hard_iron_mgauss=(0.0, 0.0, 0.0),
        current_mgauss_per_a=(0.0, 0.0, 0.0),
    )
    return dataclasses.replace(m, **changes)


@pytest.mark.physics
def test_mag_field_magnitude_and_direction_equal_the_parameters() -> None:
    mag = default_sensors().mag
    b = bank(sensors_with(mag=_quiet_mag()))
    b.set_truth(time_us=10_000)
    b.tick()
    assert b.new(Sensor.MAG)
    x, y, z = b.mag().field_frd_mgauss
    assert math.sqrt(x * x + y * y + z * z) == pytest.approx(mag.intensity_mgauss, rel=1e-12)
    assert math.degrees(math.atan2(y, x)) == pytest.approx(mag.declination_deg, abs=1e-9)
    assert math.degrees(math.atan2(z, math.hypot(x, y))) == pytest.approx(mag.inclination_deg)
    # facing east: body x is east, body y is south
    b.set_truth(time_us=20_000, q_body_to_ned=euler_to_quat(0.0, 0.0, math.pi / 2))
    b.tick()
    x2, y2, z2 = b.mag().field_frd_mgauss
    assert (x2, y2, z2) == pytest.approx((y, -x, z), abs=1e-9)


def test_mag_iron_interference_and_fail() -> None:
    soft = (1.1, 0.02, 0.0, 0.02, 0.95, 0.0, 0.0, 0.0, 1.0)
    b = bank(sensors_with(mag=_quiet_mag(hard_iron_mgauss=(10.0, -20.0, 5.0), soft_iron=soft,
                                         current_mgauss_per_a=(0.1, 0.0, -0.05))))  # fmt: skip
    mag = default_sensors().mag
    d, i = math.radians(mag.declination_deg), math.radians(mag.inclination_deg)
    f = mag.intensity_mgauss
    field = np.array([f * math.cos(i) * math.cos(d), f * math.cos(i) * math.sin(d),
                      f * math.sin(i)])  # fmt: skip
    b.set_truth(time_us=10_000, motor_current_a=[25.0] * 12)  # 300 A
    b.tick()
    expect = np.reshape(soft, (3, 3)) @ (field + 300.0 * np.array([0.1, 0.0, -0.05]))
    expect += (10.0, -20.0, 5.0)
    assert b.mag().field_frd_mgauss == pytest.approx(tuple(expect), abs=1e-9)
    b.set_fault(Fault.MAG_FAIL, float(MagFail.FROZEN))
    b.set_truth(time_us=20_000, q_body_to_ned=euler_to_quat(0.0, 0.0, 1.0))
    b.tick()
    assert b.new(Sensor.MAG) and b.mag().field_frd_mgauss == pytest.approx(tuple(expect))
    b.set_fault(Fault.MAG_FAIL, float(MagFail.NO_DATA))
    assert _samples(b, Sensor.MAG, 100, b.mag) == []


def test_mag_rate_and_noise() -> None:
    mag = default_sensors().mag
    b = bank(sensors_with(mag=_quiet_mag(noise_mgauss=mag.noise_mgauss)))
    b.set_truth(time_us=0)
    s = _samples(b, Sensor.MAG, 50_000, b.mag)
    assert len(s) == 5000 and s[1].time_us - s[0].time_us == 10_000  # 100 Hz
    sd = np.array([m.field_frd_mgauss for m in s]).std(axis=0)
    assert sd == pytest.approx([mag.noise_mgauss] * 3, rel=0.05)


# --- rangefinder --------------------------------------------------------------------------------


@pytest.mark.physics
def test_rangefinder_tilt_limits_and_status() -> None:
    rng = dataclasses.replace(default_sensors().rangefinder, noise_m=0.0, pos_frd_m=(0.0, 0.0, 0.5))
    b = bank(sensors_with(rangefinder=rng))
    cases = (
        ((0.0, 0.0), 10.0, 9.5, RangefinderStatus.GOOD),
        ((math.radians(30), 0.0), 10.0, (10.0 - 0.5 * math.cos(math.radians(30)))
         / math.cos(math.radians(30)), RangefinderStatus.GOOD),
        ((math.radians(20), math.radians(-15)), 20.0, None, RangefinderStatus.GOOD),
        ((0.0, 0.0), 0.6, 0.1, RangefinderStatus.OUT_OF_RANGE_LOW),
        ((0.0, 0.0), 45.0, 44.5, RangefinderStatus.OUT_OF_RANGE_HIGH),
        ((math.radians(95), 0.0), 10.0, rng.max_m, RangefinderStatus.OUT_OF_RANGE_HIGH),
    )  # fmt: skip
    for k, ((roll, pitch), h, dist, status) in enumerate(cases, start=1):
        b.set_truth(time_us=50_000 * k, q_body_to_ned=euler_to_quat(roll, pitch, 0.3),
                    height_agl_m=h)  # fmt: skip
        b.tick()
        assert b.new(Sensor.RANGEFINDER)
        r = b.rangefinder()
        if dist is None:
            c = math.cos(roll) * math.cos(pitch)
            dist = (h - 0.5 * c) / c
        assert r.distance_m == pytest.approx(dist, abs=1e-9) and r.status is status


def test_rangefinder_rate_and_noise() -> None:
    rng = default_sensors().rangefinder
    b = bank()
    b.set_truth(time_us=0, height_agl_m=12.0)
    s = _samples(b, Sensor.RANGEFINDER, 100_000, b.rangefinder)
    assert len(s) == 2000 and s[1].time_us - s[0].time_us == 50_000  # 20 Hz
    d = np.array([r.distance_m for r in s])
    assert d.std() == pytest.approx(rng.noise_m, rel=0.06)
    assert d.mean() == pytest.approx(12.0 - rng.pos_frd_m[2], abs=0.003)


# --- streams: determinism, independence, the uncompiled path ------------------------------------


def _flying_truth(b: object) -> None:
    b.set_truth(  # type: ignore[attr-defined]
        time_us=0, pos_ned_m=(3.0, -4.0, -25.0), vel_ned_m_s=(1.0, 0.5, -0.2),
        q_body_to_ned=euler_to_quat(0.05, -0.03, 1.2), rates_frd_rad_s=(0.1, -0.05, 0.2),
        rate_accel_frd_rad_s2=(0.3, 0.1, -0.2), rotor_speed_rad_s=[130.0 + j for j in range(12)],
        rotor_thrust_n=[240.0 + j for j in range(12)], motor_current_a=[40.0] * 12,
        height_agl_m=25.0,
    )  # fmt: skip


def test_same_seed_same_outputs_however_the_ticks_are_split() -> None:
    one = bank(block_samples=16)
    many = bank(block_samples=16)
    _flying_truth(one)
    _flying_truth(many)
    one.run(3000)
    rng = np.random.default_rng(5)
    done = 0
    while done < 3000:
        k = int(min(rng.integers(1, 90), 3000 - done))
        if k % 2:
            for _ in range(k):
                many.truth[L.U_TIME] += 1000.0
                many.tick()
        else:
            many.run(k)
        done += k
    assert np.array_equal(one.y, many.y) and np.array_equal(one.z, many.z)
    assert (
        one.draws() == many.draws() == (6 + 6 * 3000, 9 * 15, 4 * 150, 3 * 300, 1 * 60, 0, 6 * 300)
    )


def test_streams_are_independent() -> None:
    a = bank()
    b = bank()
    for x in (a, b):
        _flying_truth(x)
    b.set_fault(Fault.ACCEL_RND_M_S2, 1.0)  # draws from the IMU's fault stream only
    b.set_fault(Fault.GNSS_RATE_HZ, 10.0)  # twice the GNSS draws
    b.set_fault(Fault.BARO_RND_M, 1.0)
    a.run(2000)
    b.run(2000)
    assert a.imu().gyro_frd_rad_s == b.imu().gyro_frd_rad_s  # the IMU's own noise unshifted
    assert a.mag() == b.mag() and a.rangefinder() == b.rangefinder()
    assert a.baro().time_us == b.baro().time_us and a.baro() != b.baro()
    # another seed for the GNSS's stream alone changes the GNSS and nothing else
    gens = [np.random.Generator(np.random.PCG64(k)) for k in np.random.SeedSequence(7).spawn(5)]
    other = [np.random.Generator(np.random.PCG64(k)) for k in np.random.SeedSequence(7).spawn(5)]
    other[Sensor.GNSS] = np.random.Generator(np.random.PCG64(np.random.SeedSequence(99)))
    c = SensorBank(default_sensors(), gens, physics_hz=1000, home_alt_m=HOME_ALT_M)
    d = SensorBank(default_sensors(), other, physics_hz=1000, home_alt_m=HOME_ALT_M)
    for x in (c, d):
        _flying_truth(x)
        x.run(1000)
    assert c.gnss() != d.gnss()
    assert (c.imu(), c.baro(), c.mag(), c.rangefinder()) == (
        d.imu(), d.baro(), d.mag(), d.rangefinder()
    )  # fmt: skip


@pytest.mark.physics
def test_uncompiled_tick_equals_compiled() -> None:
    imu = dataclasses.replace(default_sensors().imu)
    gnss = dataclasses.replace(default_sensors().gnss, rate_hz=20)
    sensors = sensors_with(imu=imu, gnss=gnss)
    runs = []
    for fn in (sensors_tick, getattr(sensors_tick, "py_func", sensors_tick)):
        b = bank(sensors)
        _flying_truth(b)
        b.set_fault(Fault.GYRO_RND_RAD_S, 0.01)
        rows = []
        for _ in range(120):
            b.truth[L.U_TIME] += 1000.0
            mask = fn(*b.arrays)
            rows.append(np.concatenate((b.y.copy(), [mask])))
        runs.append(np.array(rows))
    assert np.allclose(runs[0], runs[1], rtol=0.0, atol=1e-9)


def test_sensor_parameters_are_checked_at_load() -> None:
    from sitl.params import default_params_path, load_params, params_from_dict, params_to_dict

    table = params_to_dict(load_params(default_params_path()))
    for section, key, value, words in (
        ("gnss", "rate_hz", 7, "divides physics_hz"),
        ("mag", "soft_iron", [1.0, 0.0, 0.0], "9 numbers"),
        ("rangefinder", "min_m", 50.0, "less than max_m"),
        ("gnss", "lag_ms", 600.0, "a value in"),
    ):
        bad = {**table, "sensors": {**table["sensors"]}}
        bad["sensors"][section] = {**table["sensors"][section], key: value}
        with pytest.raises(ParamError, match=words):
            params_from_dict(bad, "bad.toml")
