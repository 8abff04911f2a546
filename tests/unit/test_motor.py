"""Motors, ESC speed loop, failure modes and battery, on the test stand and in the plant."""

import math

import pytest

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.physics.battery import terminal_voltage_v
from sitl.vehicle.teststand import motor_step, with_esc_gains


@pytest.mark.physics
@pytest.mark.parametrize("rotor", [1, 7])
def test_default_gains_settle_a_10_percent_step_within_0_3_s(params, rotor):
    f = motor_step(params, rotor=rotor, step_fraction=0.10).figures
    assert f.settling_s < 0.3
    assert f.overshoot_pct <= 1.0
    assert abs(f.steady_state_error_pct) < 1.0


@pytest.mark.physics
def test_default_gains_meet_the_papers_motor_requirement_from_rest(params):
    # The paper's criterion (settling < 2 s, overshoot <= 1 %, steady-state error < 1 %), on a
    # spin-up from rest to hover speed: the large step runs into the current limit.
    from sitl.vehicle.stepinfo import step_figures

    trim = hover_trim(params)
    plant = Plant(params)
    cmd = [0.0] * 12
    cmd[0] = trim.speed_rad_s[0]
    ts, ws = [0.0], [0.0]
    for k in range(6000):
        plant.step(cmd)
        ts.append((k + 1) * 1e-3)
        ws.append(plant.x[13])
    f = step_figures(ts, ws, 0.0, cmd[0])
    assert f.meets(2.0, 1.0, 1.0), f
    assert max(plant.state().motor_current_a) <= params.motor.current_limit_a


def test_paper_gains_are_a_selectable_set_and_are_too_slow_here(params):
    f = motor_step(with_esc_gains(params, "paper"), step_fraction=0.10).figures
    assert f.steady_state_error_pct > 10.0  # far from the setpoint after 6 s


@pytest.mark.physics
def test_stopped_rotor_spins_down_on_its_own_drag(params):
    trim = hover_trim(params)
    plant = Plant(params)
    plant.reset((0, 0, -50), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    failures = [RotorFailure()] * 12
    failures[2] = RotorFailure(FailureKind.STOPPED)
    plant.set_failures(failures)
    w0 = trim.speed_rad_s[2]
    # J w' = -k_D w^2 (- b w): w(t) ~ w0 / (1 + k_D w0 t / J); half speed after J/(k_D w0) ~ 0.66 s
    t_half = params.motor.rotor_inertia_kg_m2 / (params.rotor.torque_coeff_nm_per_rad_s2 * w0)
    for _ in range(int(t_half * 1000)):
        plant.step(trim.speed_rad_s)
    w = plant.state().motor_speed_rad_s[2]
    assert 0.45 * w0 < w < 0.5 * w0
    assert plant.state().motor_current_a[2] == 0.0


@pytest.mark.physics
def test_stuck_and_thrust_loss(params):
    trim = hover_trim(params)
    plant = Plant(params)
    plant.reset((0, 0, -50), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    failures = [RotorFailure()] * 12
    failures[0] = RotorFailure(FailureKind.STUCK)
    failures[1] = RotorFailure(FailureKind.THRUST_LOSS, 0.5)
    plant.set_failures(failures)
    before = plant.state()
    cmd = [w * 1.1 for w in trim.speed_rad_s]
    for _ in range(300):
        plant.step(cmd)
    s = plant.state()
    assert s.motor_speed_rad_s[0] == trim.speed_rad_s[0]  # stuck: ignores the command
    assert s.motor_speed_rad_s[3] == pytest.approx(cmd[3], rel=0.01)
    k_t = params.rotor.thrust_coeff_n_per_rad_s2
    assert s.rotor_thrust_n[1] == pytest.approx(0.5 * k_t * s.motor_speed_rad_s[1] ** 2, rel=0.02)
    assert before.rotor_thrust_n[1] > 0


@pytest.mark.physics
def test_battery_sags_with_current_and_drains_with_use(params):
    b = params.battery
    full_open = terminal_voltage_v(b, 1.0, 0.0)
    assert full_open == pytest.approx(24 * 4.173)
    assert terminal_voltage_v(b, 1.0, 500.0) == pytest.approx(
        full_open - 500.0 * b.internal_resistance_ohm
    )
    assert terminal_voltage_v(b, 0.2, 0.0) < terminal_voltage_v(b, 0.5, 0.0) < full_open


@pytest.mark.physics
def test_available_thrust_falls_as_the_battery_drains(params):
    from dataclasses import replace

    tops = []
    for soc in (1.0, 0.15):
        # (cutoff off: at full power the sag at 15 % takes the pack under 72 V, which would
        # disconnect it; here the question is what the voltage left can drive)
        p = replace(params, battery=replace(params.battery, initial_soc=soc, cutoff_v=0.0))
        plant = Plant(p)
        plant.reset((0, 0, -500))
        for _ in range(1500):
            plant.step([p.rotor.max_speed_rad_s] * 12)
        tops.append(sum(plant.state().rotor_thrust_n))
    assert tops[1] < 0.95 * tops[0]
    weight = params.vehicle.mass_kg * params.environment.gravity_m_s2
    assert tops[0] > 1.6 * weight  # healthy T/W close to 2 at full charge


@pytest.mark.physics
def test_hover_current_and_charge_counted(params):
    trim = hover_trim(params)
    plant = Plant(params)
    plant.reset((0, 0, -50), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    for _ in range(2000):
        plant.step(trim.speed_rad_s)
    s = plant.state()
    # ~45 kW electrical at hover (airframe.md 2.2): about 450 A at ~96 V
    assert 350 < s.battery_a < 600
    assert s.charge_used_ah == pytest.approx(s.battery_a * 2.0 / 3600.0, rel=0.01)
    assert s.battery_soc < 1.0
    assert math.isclose(
        s.battery_v, terminal_voltage_v(params.battery, s.battery_soc, s.battery_a), rel_tol=1e-3
    )
