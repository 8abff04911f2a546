"""sitl/rotations.py, the one home of frames and rotations, against independent oracles: the
matrix product Rz(yaw) Ry(pitch) Rx(roll), the quaternion exponential (for the ZYX kinematics),
and the inverse of each pair."""

import math
import random

import numpy as np
import pytest

from sitl.rotations import (
    body_rates_to_euler_rates,
    dcm_of,
    euler_of,
    euler_rates_to_body_rates,
    heading_to_ned,
    ned_to_heading,
    quat_of_euler,
    wrap_pi,
)

pytestmark = pytest.mark.physics  # plain functions: also run uncompiled

RNG = random.Random(14)
ANGLES = [
    (RNG.uniform(-3.0, 3.0), RNG.uniform(-1.4, 1.4), RNG.uniform(-3.1, 3.1)) for _ in range(50)
]


def _rz_ry_rx(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def test_the_quaternion_of_euler_angles_is_the_zyx_matrix_and_back():
    for roll, pitch, yaw in ANGLES:
        q = quat_of_euler(roll, pitch, yaw)
        r = np.array(dcm_of(*q)).reshape(3, 3)
        np.testing.assert_allclose(r, _rz_ry_rx(roll, pitch, yaw), atol=1e-12)
        back = euler_of(*q)
        assert back == pytest.approx((wrap_pi(roll), pitch, wrap_pi(yaw)), abs=1e-9)


def test_heading_turns_are_the_yaw_matrix_and_inverse():
    for _, _, yaw in ANGLES:
        f, r = RNG.uniform(-5, 5), RNG.uniform(-5, 5)
        n, e = heading_to_ned(f, r, yaw)
        expect = _rz_ry_rx(0.0, 0.0, yaw) @ np.array([f, r, 0.0])
        assert (n, e) == pytest.approx(tuple(expect[:2]), abs=1e-12)
        assert ned_to_heading(n, e, yaw) == pytest.approx((f, r), abs=1e-12)
    # a nose-right heading of 90 degrees: forward is east, right is south
    assert heading_to_ned(1.0, 0.0, math.pi / 2) == pytest.approx((0.0, 1.0), abs=1e-15)
    assert heading_to_ned(0.0, 1.0, math.pi / 2) == pytest.approx((-1.0, 0.0), abs=1e-15)


def test_euler_rates_are_the_derivative_of_the_angles_under_body_rates():
    """Under constant body rates w, q(t) = q0 (x) exp(w t / 2); the Euler angles' central
    difference over +-h is the kinematics' Euler rates; the inverse gives w back."""
    h = 1e-5
    for roll, pitch, yaw in ANGLES:
        w = (RNG.uniform(-1, 1), RNG.uniform(-1, 1), RNG.uniform(-1, 1))
        q0 = quat_of_euler(roll, pitch, yaw)
        norm = math.sqrt(sum(v * v for v in w))

        def at(t, q0=q0, w=w, norm=norm):
            half = 0.5 * norm * t
            s = math.sin(half) / norm
            return _quat_mul(q0, (math.cos(half), w[0] * s, w[1] * s, w[2] * s))

        a, b = euler_of(*at(h)), euler_of(*at(-h))
        numeric = [wrap_pi(x - y) / (2 * h) for x, y in zip(a, b, strict=True)]
        sr, cr, sp, cp = math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch)
        rates = body_rates_to_euler_rates(sr, cr, sp, cp, *w)
        assert rates == pytest.approx(numeric, rel=1e-6, abs=1e-6)
        assert euler_rates_to_body_rates(sr, cr, sp, cp, *rates) == pytest.approx(w, abs=1e-12)


def test_wrap_pi_lands_in_minus_pi_to_pi():
    for a in (-10.0, -math.pi, -1.0, 0.0, 1.0, math.pi, 7.0, 100.0):
        w = wrap_pi(a)
        assert -math.pi <= w < math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)
