"""The allocator: wrench -> 12 speeds (coaxial factors), saturation priorities, reconfiguration."""

import math

import numpy as np
import pytest

from sitl.autopilot.allocator import Allocator
from sitl.physics.airframe import effectiveness_matrix, thrust_gain_per_speed2
from sitl.physics.trim import hover_trim

# the autopilot kernel's allocator alone: also run uncompiled (NUMBA_DISABLE_JIT=1 -m physics)
pytestmark = pytest.mark.physics


def thrusts(params, speeds, failed=()):
    k = list(thrust_gain_per_speed2(params))
    for i in failed:
        if i < 6:
            k[i + 6] = params.rotor.thrust_coeff_n_per_rad_s2
    return np.array([k[i] * w * w for i, w in enumerate(speeds)])


def wrench(params, speeds, failed=()):
    b = effectiveness_matrix(params)
    for i in failed:
        if i < 6:
            # the lower (CCW, spin -1) rotor in free air: yaw factor -spin k_D / k_T
            r = params.rotor
            b[3, i + 6] = r.torque_coeff_nm_per_rad_s2 / r.thrust_coeff_n_per_rad_s2
        b[:, i] = 0.0  # a failed rotor gives nothing, whatever it is commanded (the probe)
    return b @ thrusts(params, speeds, failed)


def test_hover_demand_gives_the_trim(params):
    a = Allocator(params, 0.15, 0.98)
    out = [0.0] * 12
    mg = params.vehicle.mass_kg * params.environment.gravity_m_s2
    a.allocate(mg, 0.0, 0.0, 0.0, out)
    np.testing.assert_allclose(out, hover_trim(params).speed_rad_s, rtol=1e-9)


@pytest.mark.parametrize(
    "demand",
    [
        (3000.0, 500.0, 0.0, 0.0),
        (3000.0, 0.0, -400.0, 0.0),
        (2500.0, 0.0, 0.0, 100.0),
        (3200.0, -300.0, 200.0, -80.0),
    ],
)
def test_feasible_wrench_is_met_exactly(params, demand):
    a = Allocator(params, 0.15, 0.98)
    out = [0.0] * 12
    a.allocate(*demand, out)
    assert not (a.sat_rp or a.sat_yaw or a.sat_hi or a.sat_lo)
    np.testing.assert_allclose(wrench(params, out), demand, atol=1e-6)


def test_yaw_gives_way_first(params):
    a = Allocator(params, 0.15, 0.98)
    out = [0.0] * 12
    mg = params.vehicle.mass_kg * params.environment.gravity_m_s2
    a.allocate(mg, 1500.0, 0.0, 5000.0, out)  # far more yaw than the rotors have
    got = wrench(params, out)
    assert a.sat_yaw and not a.sat_rp
    assert got[0] == pytest.approx(mg, rel=1e-9) and got[1] == pytest.approx(1500.0, rel=1e-9)
    assert 0.0 < got[3] < 5000.0  # as much yaw as fits, same sign
    assert max(out) <= 0.98 * params.rotor.max_speed_rad_s + 1e-9


def test_reconfigured_for_a_failed_upper_rotor(params):
    a = Allocator(params, 0.15, 0.98)
    a.set_failed(frozenset({1}))  # rotor 2 (upper, arm 2)
    out = [0.0] * 12
    mg = params.vehicle.mass_kg * params.environment.gravity_m_s2
    a.allocate(mg, 0.0, 0.0, 0.0, out)
    assert out[1] == 0.15 * params.rotor.max_speed_rad_s  # the monitor's probe (MOT_SPIN_MIN)
    np.testing.assert_allclose(wrench(params, out, failed=(1,)), (mg, 0.0, 0.0, 0.0), atol=1e-6)
    assert all(math.isfinite(w) and w > 0.0 for i, w in enumerate(out) if i != 1)
