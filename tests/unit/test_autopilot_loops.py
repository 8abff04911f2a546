"""The loop building blocks: PID anti-windup and derivative on measurement; shaped setpoints."""

import math

import pytest

from sitl.autopilot.pid import Pid
from sitl.autopilot.shaping import Reference1, Reference2, sqrt_controller

# the autopilot kernel's functions alone: also run uncompiled (NUMBA_DISABLE_JIT=1 -m physics)
pytestmark = pytest.mark.physics


def test_derivative_on_measurement_does_not_kick_on_a_setpoint_step():
    pid = Pid(kp=1.0, ki=0.0, kd=5.0, imax=1.0)
    pid.update(0.0, 0.0, 0.01)
    out = pid.update(1.0, 0.0, 0.01)  # setpoint steps, measurement still
    assert out == pytest.approx(1.0)  # P only: no derivative spike
    out = pid.update(1.0, 0.1, 0.01)  # measurement moves towards it
    assert out == pytest.approx(0.9 - 5.0 * 0.1 / 0.01)


def test_integrator_is_clamped_and_holds_while_saturated():
    pid = Pid(kp=0.0, ki=10.0, kd=0.0, imax=2.0)
    for _ in range(1000):
        pid.update(1.0, 0.0, 0.01)
    assert pid.integ == pytest.approx(2.0)  # IMAX
    pid.reset()
    for _ in range(100):
        pid.update(1.0, 0.0, 0.01, hold_hi=True)  # the actuator is at its upper limit
    assert pid.integ == 0.0
    pid.update(-1.0, 0.0, 0.01, hold_hi=True)  # unwinding is allowed
    assert pid.integ < 0.0


def test_output_limit():
    pid = Pid(kp=100.0, ki=0.0, kd=0.0, imax=0.0, out_max=3.0)
    assert pid.update(1.0, 0.0, 0.01) == 3.0 and pid.update(-1.0, 0.0, 0.01) == -3.0


def test_sqrt_controller_is_linear_near_zero_and_sqrt_beyond():
    assert sqrt_controller(0.01, 2.0, 4.0, 0.001) == pytest.approx(0.02)
    # beyond a/p^2 = 1: sqrt(2 a (e - a / (2 p^2)))
    assert sqrt_controller(3.0, 2.0, 4.0, 0.001) == pytest.approx(math.sqrt(2 * 4.0 * (3.0 - 0.5)))
    assert sqrt_controller(-3.0, 2.0, 4.0, 0.001) == pytest.approx(-math.sqrt(2 * 4.0 * 2.5))


def test_shaped_references_reach_their_targets_without_overshoot_within_limits():
    r = Reference1(p=4.0, accel=2.0, vmax_up=1.5, vmax_dn=1.5)
    dt = 0.004
    xs, vs, accs = [], [], []
    for _ in range(2500):
        r.update(3.0, dt)
        xs.append(r.x)
        vs.append(r.v)
        accs.append(r.a)
    assert max(xs) <= 3.0 + 1e-9 and xs[-1] == pytest.approx(3.0, abs=1e-6)
    assert max(vs) <= 1.5 + 1e-9 and max(abs(a) for a in accs) <= 2.0 + 1e-9
    h = Reference2(p=1.0, accel=2.0, speed=5.0, jerk=5.0)
    for _ in range(int(30 / 0.02)):
        h.update(20.0, -10.0, 0.02)
    assert h.n == pytest.approx(20.0, abs=0.05) and h.e == pytest.approx(-10.0, abs=0.05)
