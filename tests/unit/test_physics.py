"""Physics of the plant: equilibrium, free fall, conservation, integration order, signs, ground.

The model is the compiled one; `-m physics` under NUMBA_DISABLE_JIT=1 runs it uncompiled.
"""

import math
from dataclasses import replace

import numba
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.physics import dynamics
from sitl.physics.airframe import rotor_layout
from sitl.physics.integrator import rk4_step
from sitl.physics.model import Model, StepInputs
from sitl.physics.trim import hover_wrench
from sitl.rotations import quat_to_dcm

pytestmark = pytest.mark.physics


def hovering(params, alt=10.0):
    trim = hover_trim(params, alt_m=alt)  # the trim for that height (its ground effect)
    plant = Plant(params)
    plant.reset(
        (0.0, 0.0, -alt), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v
    )
    return plant, trim


def run(plant, cmd, seconds):
    for _ in range(int(round(seconds * plant.params.rates.physics_hz))):
        plant.step(cmd)


def test_trim_gives_weight_and_zero_moments(params):
    trim = hover_trim(params)
    w = hover_wrench(params, trim)
    weight = params.vehicle.mass_kg * params.environment.gravity_m_s2
    assert w[0] == pytest.approx(weight, rel=1e-9)
    scale = weight * params.geometry.arm_length_m
    for moment in w[1:4]:
        assert abs(moment) <= 1e-9 * scale
    for acc in w[4:]:
        assert abs(acc) <= 1e-9 * 100.0  # rotor accelerations, rad/s^2
    # lower rotors turn faster than uppers to balance yaw (eta_Q < 1 with eta_T < 1)
    assert trim.speed_rad_s[6] == pytest.approx(
        trim.speed_rad_s[0] / math.sqrt(params.coax.torque_factor)
    )


def test_trim_held_for_10_s_stays_within_1_mm_and_0_01_deg(params):
    plant, trim = hovering(params)
    for _ in range(10):
        run(plant, trim.speed_rad_s, 1.0)
        s = plant.state()
        assert math.dist(s.pos_ned_m, (0.0, 0.0, -10.0)) < 1e-3
        assert max(abs(math.degrees(a)) for a in s.euler_rad) < 0.01
    assert not s.landed


def test_free_fall_starts_at_g_and_reaches_the_drag_terminal_speed(params):
    # Body drag alone (rotors stopped), from rest: v(t) = v_t tanh(g t / v_t), terminal speed
    # v_t = sqrt(2 m g / (rho CdA_z)), about 40 m/s. The speed is checked against that curve
    # every 5 s (1e-9) and, at 35 s, against v_t (1e-6: the curve is 7e-8 short of it there,
    # within 1e-6 from 30 s on, so a longer fall would check nothing more). The fall covers
    # about 1.3 km: start at 3000 m to stay clear of the ground.
    plant = Plant(params)
    plant.reset((0.0, 0.0, -3000.0))
    plant.set_failures([RotorFailure(FailureKind.STOPPED)] * 12)
    zero = [0.0] * 12
    plant.step(zero)
    g = params.environment.gravity_m_s2
    assert plant.state().accel_ned_m_s2[2] == pytest.approx(g, rel=1e-4)
    m, rho, cda = params.vehicle.mass_kg, params.environment.air_density_kg_m3, params.drag.cda_z_m2
    v_t = math.sqrt(2 * m * g / (rho * cda))
    run(plant, zero, 5.0 - 0.001)
    for k in range(1, 8):
        t_s = 5.0 * k
        s = plant.state()
        assert s.vel_ned_m_s[2] == pytest.approx(v_t * math.tanh(g * t_s / v_t), rel=1e-9), t_s
        if k < 7:
            run(plant, zero, 5.0)
    assert s.vel_ned_m_s[2] == pytest.approx(v_t, rel=1e-6)
    assert abs(s.vel_ned_m_s[0]) < 1e-9 and abs(s.vel_ned_m_s[1]) < 1e-9


def _bare(params):
    """No gravity, no air: only the rigid body's own dynamics remain."""
    return replace(
        params, environment=replace(params.environment, gravity_m_s2=0.0, air_density_kg_m3=0.0)
    )


def test_torque_free_spin_conserves_momentum_and_energy(params):
    p = _bare(params)
    p = replace(p, inertia=replace(p.inertia, ixy_kg_m2=5.0, ixz_kg_m2=-3.0, iyz_kg_m2=2.0))
    plant = Plant(p)
    plant.reset((0.0, 0.0, -100.0), rates_frd_rad_s=(0.3, -0.5, 0.7))
    plant.set_failures([RotorFailure(FailureKind.STOPPED)] * 12)
    inertia = np.array(p.inertia.matrix())

    def invariants():
        x = plant.x
        w = np.array(x[10:13])
        r = np.array(quat_to_dcm(tuple(x[6:10])))
        h = r @ inertia @ w
        return h, 0.5 * w @ inertia @ w, np.linalg.norm(x[6:10])

    h0, e0, _ = invariants()
    run(plant, [0.0] * 12, 10.0)
    h1, e1, qn = invariants()
    assert np.linalg.norm(h1 - h0) <= 1e-9 * np.linalg.norm(h0)
    assert abs(e1 - e0) <= 1e-9 * e0
    assert abs(qn - 1.0) < 1e-12
    assert np.linalg.norm(np.array(plant.x[10:13]) - [0.3, -0.5, 0.7]) > 1e-3  # it did tumble


def test_with_rotors_stopped_the_derivative_is_newton_euler_written_out(params):
    """An independent oracle of the rigid body (eq. 2) and the kinematics: rotors stopped (no
    thrust, torque or in-plane drag), a full inertia tensor, wind; the derivative against
    numpy's v' = F/m + R^T g - w x v, I w' = -w x I w, p' = R v, q' = q (x) (0, w) / 2."""
    p = replace(
        params, inertia=replace(params.inertia, ixy_kg_m2=5.0, ixz_kg_m2=-3.0, iyz_kg_m2=2.0)
    )
    model = Model.from_params(p)
    q = np.array([0.99, 0.05, -0.1, 0.07])
    q /= np.linalg.norm(q)
    v, w, wind = np.array([3.0, -1.0, 0.5]), np.array([0.1, -0.2, 0.3]), np.array([2.0, 1.0, -0.5])
    x = [0.0, 0.0, -100.0, *v, *q, *w] + [0.0] * 13
    u = StepInputs((0.0,) * 12, (dynamics.FREEWHEEL,) * 12, (1.0,) * 12, tuple(wind), 90.0)
    d = np.array(dynamics.derivative(x, u, model))
    r = np.array(quat_to_dcm(tuple(q)))
    va = v - r.T @ wind
    half_rho = 0.5 * p.environment.air_density_kg_m3
    cda = half_rho * np.array([p.drag.cda_x_m2, p.drag.cda_y_m2, p.drag.cda_z_m2])
    g = np.array([0.0, 0.0, p.environment.gravity_m_s2])
    v_dot = -cda * np.abs(va) * va / p.vehicle.mass_kg + r.T @ g - np.cross(w, v)
    inertia = np.array(p.inertia.matrix())
    w_dot = np.linalg.solve(inertia, -np.cross(w, inertia @ w))
    q_dot = 0.5 * np.array(
        [
            -q[1] * w[0] - q[2] * w[1] - q[3] * w[2],
            q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
            q[0] * w[1] - q[1] * w[2] + q[3] * w[0],
            q[0] * w[2] + q[1] * w[1] - q[2] * w[0],
        ]
    )
    assert d[0:3] == pytest.approx(r @ v, rel=1e-12, abs=1e-12)
    assert d[3:6] == pytest.approx(v_dot, rel=1e-12, abs=1e-12)
    assert d[6:10] == pytest.approx(q_dot, rel=1e-12, abs=1e-12)
    assert d[10:13] == pytest.approx(w_dot, rel=1e-9, abs=1e-12)
    assert np.all(d[13:26] == 0.0)  # stopped rotors stay stopped, nothing drawn
    assert np.max(np.abs(w_dot)) > 1e-4  # the products of inertia did couple the axes


def _smooth_case(params):
    """Airborne, voltages held a little off trim (no saturation, no ground), light wind."""
    trim = hover_trim(params)
    model = Model.from_params(params)
    volts = tuple(v * (1.0 + 0.004 * math.sin(i + 1)) for i, v in enumerate(trim.voltage_v))
    u = StepInputs(volts, (dynamics.DRIVE,) * 12, (1.0,) * 12, (1.5, -0.5, 0.2), 95.0)
    x0 = [0.0] * dynamics.N_STATE
    x0[2] = -500.0
    x0[3:6] = [1.0, 0.5, -0.2]
    x0[6] = 1.0
    x0[10:13] = [0.05, -0.03, 0.02]
    x0[13:25] = list(trim.speed_rad_s)
    return model, u, x0


def _integrate(model, u, x0, dt, seconds):
    x = list(x0)
    for _ in range(int(round(seconds / dt))):
        x = rk4_step(x, u, model, dt)
    return np.array(x)


def test_rk4_error_shrinks_16x_when_dt_halves(params):
    model, u, x0 = _smooth_case(params)
    t = 2.0
    ref = _integrate(model, u, x0, 0.005 / 16, t)
    errs = [
        np.max(np.abs((_integrate(model, u, x0, dt, t) - ref)[:13])) for dt in (0.02, 0.01, 0.005)
    ]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    for r in ratios:
        assert 12.0 < r < 20.0, (errs, ratios)


def test_rk4_agrees_with_solve_ivp_over_10_s(params):
    model, u, x0 = _smooth_case(params)
    # The oracle's own error must sit well under the tolerances below: at rtol = atol = 1e-10
    # DOP853 (scipy 1.17) is itself 1.9e-6 m off at 489 m after 10 s; at 1e-12 it is 2e-9 m off.
    sol = solve_ivp(
        lambda t, x: dynamics.derivative(list(x), u, model),
        (0.0, 10.0),
        x0,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
    )
    ref = sol.y[:, -1]
    ours = _integrate(model, u, x0, 0.001, 10.0)
    # Stated tolerance: 1e-6 m in position, 1e-7 m/s, 1e-8 in the quaternion, 1e-6 rad/s in speed.
    assert np.max(np.abs(ours[0:3] - ref[0:3])) < 1e-6
    assert np.max(np.abs(ours[3:6] - ref[3:6])) < 1e-7
    assert (
        np.max(
            np.abs(ours[6:10] / np.linalg.norm(ours[6:10]) - ref[6:10] / np.linalg.norm(ref[6:10]))
        )
        < 1e-8
    )
    assert np.max(np.abs(ours[13:25] - ref[13:25])) < 1e-6
    assert math.dist(ours[0:3], x0[0:3]) > 5.0  # it went somewhere


@pytest.mark.parametrize(
    "rotors, axis, name",
    [
        ((4, 5, 6, 10, 11, 12), 0, "left rotors faster roll right (+p)"),
        ((1, 6, 7, 12), 1, "front rotors faster pitch up (+q)"),
        ((7, 8, 9, 10, 11, 12), 2, "CCW (lower) rotors faster yaw right (+r)"),
    ],
)
def test_signs(params, rotors, axis, name):
    plant, trim = hovering(params)
    cmd = list(trim.speed_rad_s)
    for k in rotors:
        cmd[k - 1] *= 1.03
    run(plant, cmd, 0.3)
    rates = plant.state().rates_frd_rad_s
    assert rates[axis] > 1e-3, name
    others = [abs(rates[a]) for a in range(3) if a != axis]
    assert max(others) < 0.05 * rates[axis], name


@pytest.mark.parametrize("rotor", range(1, 13))
def test_one_stopped_rotor_gives_the_moment_its_place_and_spin_predict(params, rotor):
    trim = hover_trim(params)
    lay = rotor_layout(params)
    model = Model.from_params(params)
    i = rotor - 1
    x = [0.0] * dynamics.N_STATE
    x[6] = 1.0
    x[13:25] = list(trim.speed_rad_s)
    healthy = StepInputs(trim.voltage_v, (dynamics.DRIVE,) * 12, (1.0,) * 12, (0.0, 0.0, 0.0), 95.0)
    before = dynamics.outputs(x, healthy, model)
    t_i, q_i = before.thrust_n[i], before.torque_nm[i]
    x[13 + i] = 0.0  # stopped
    modes = [dynamics.DRIVE] * 12
    modes[i] = dynamics.FREEWHEEL
    after = dynamics.outputs(x, replace(healthy, mode=tuple(modes)), model)
    d = [a - b for a, b in zip(after.moment_frd_nm, before.moment_frd_nm, strict=True)]
    # The stopped rotor's thrust is lost at (x_i, y_i) and its drag reaction -s Q is gone. An
    # upper rotor's stop also frees the lower rotor of its arm from the wake: it gets its
    # isolated thrust and torque back (factors eta_T, eta_Q -> 1).
    d_thrust = -t_i
    d_yaw = lay.spin[i] * q_i
    if rotor <= 6:
        j = i + 6
        t_l, q_l = before.thrust_n[j], before.torque_nm[j]
        d_thrust += t_l * (1.0 / params.coax.thrust_factor - 1.0)
        # its extra drag first slows it (the body feels the motor's torque, K i - b w, which the
        # held voltage keeps): no instant change in the yaw reaction of the lower rotor
        assert after.torque_nm[j] == pytest.approx(q_l / params.coax.torque_factor, rel=1e-12)
        assert after.thrust_n[j] == pytest.approx(t_l / params.coax.thrust_factor, rel=1e-12)
    assert d[0] == pytest.approx(-lay.y_m[i] * d_thrust, rel=1e-9, abs=1e-9)  # L = -sum(y T)
    assert d[1] == pytest.approx(lay.x_m[i] * d_thrust, rel=1e-9, abs=1e-9)  # M = +sum(x T)
    assert d[2] == pytest.approx(d_yaw, rel=1e-9)
    assert math.copysign(1.0, d[2]) == lay.spin[i]  # a CW rotor stopping yaws the body right
    # And in the plant, as it spins down: the body turns the way that moment says.
    plant, _ = hovering(params)
    failures = [RotorFailure()] * 12
    failures[i] = RotorFailure(FailureKind.STOPPED)
    plant.set_failures(failures)
    run(plant, trim.speed_rad_s, 0.5)
    s = plant.state()
    assert s.motor_speed_rad_s[i] < 0.8 * trim.speed_rad_s[i]
    assert math.copysign(1.0, s.rates_frd_rad_s[2]) == lay.spin[i]
    if abs(lay.y_m[i]) > 0.1:
        assert math.copysign(1.0, s.rates_frd_rad_s[0]) == math.copysign(1.0, lay.y_m[i])


def test_on_the_ground_with_motors_off_nothing_moves(params):
    # The tick is a function of the words the plant carries (`state_words`) and the commands
    # alone (sitl.physics.step reads no clock): once those words repeat bit for bit, nothing
    # moves for ever. So: every word the same at 1 s and at 2 s (a fixed point, stricter than
    # the position and velocity at one time), then the 60 s flight when compiled (uncompiled,
    # 60 s take half a minute and check nothing the fixed point has not).
    plant = Plant(params)
    run(plant, [0.0] * 12, 1.0)
    held = plant.state_words().copy()
    run(plant, [0.0] * 12, 1.0)
    assert np.array_equal(plant.state_words().view(np.uint64), held.view(np.uint64))
    if not numba.config.DISABLE_JIT:
        run(plant, [0.0] * 12, 58.0)
    s = plant.state()
    assert s.pos_ned_m == (0.0, 0.0, 0.0)
    assert s.vel_ned_m_s == (0.0, 0.0, 0.0)
    assert s.landed and plant.drain_events() == []


def test_touchdown_speed_reported_and_hard_landing_flagged(params):
    for v_down, hard in ((1.0, False), (4.0, True)):
        plant = Plant(params)
        plant.reset((0.0, 0.0, -0.1), vel_frd_m_s=(0.0, 0.0, v_down))
        plant.set_failures([RotorFailure(FailureKind.STOPPED)] * 12)
        run(plant, [0.0] * 12, 1.0)
        events = plant.drain_events()
        kinds = [e.kind for e in events]
        touch = next(e for e in events if e.kind == "touchdown")
        assert touch.value == pytest.approx(math.sqrt(v_down**2 + 2 * 9.80665 * 0.1), rel=0.02)
        assert ("hard_landing" in kinds) == hard
        s = plant.state()
        assert s.landed and s.pos_ned_m[2] == 0.0 and s.vel_ned_m_s == (0.0, 0.0, 0.0)
