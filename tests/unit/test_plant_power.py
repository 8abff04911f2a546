"""Power the plant draws: the ESC's loss in the battery current, and a damaged propeller's torque.

Oracles: the airframe reference's hover budget (../shared/reference/airframe.md 2.2: 38.8 kW
shaft, about 45.6 kW electrical at eta_motor x eta_ESC = 0.85) and the motor's own steady-state
balance K i = b w + Q (eq. 25 with w' = 0).
"""

import math

import pytest

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.physics.core import NumbaKernel

KERNELS = {"numba": NumbaKernel}  # the one (compiled) model; uncompiled: -m physics
REFERENCE_HOVER_W = 45.6e3  # airframe.md 2.2, battery terminals


def _hovering(params, kernel, alt_m=10.0):
    trim = hover_trim(params, alt_m=alt_m)
    plant = Plant(params, kernel=KERNELS[kernel]())
    plant.reset(
        (0.0, 0.0, -alt_m), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v
    )
    return plant, trim


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_hover_power_at_the_battery_terminals_is_the_reference_budget(params, kernel):
    # MTOW (the default file), full charge, 10 m, still air: 1 s on trim to settle the battery.
    assert params.battery.initial_soc == 1.0 and params.vehicle.mass_kg == 300.0
    plant, trim = _hovering(params, kernel)
    for _ in range(1000):
        plant.step(trim.speed_rad_s)
    s = plant.state()
    assert abs(s.pos_ned_m[2] + 10.0) < 1e-3  # it really hovered
    terminal_w = s.battery_v * s.battery_a
    assert terminal_w == pytest.approx(REFERENCE_HOVER_W, rel=0.05)
    # The loss is the ESC's: the battery gives the motors' electrical power over eta_ESC.
    motors_w = sum(v * i for v, i in zip(s.motor_voltage_v, s.motor_current_a, strict=True))
    assert terminal_w == pytest.approx(motors_w / params.motor.esc_efficiency, rel=1e-6)
    # ... and the motors' own loss stays the winding's: shaft power = electrical - R i^2 - b w^2
    torques = plant.outputs().torque_nm
    shaft_w = sum(q * w for q, w in zip(torques, s.motor_speed_rad_s, strict=True))
    m = params.motor
    copper_w = sum(m.resistance_ohm * i * i for i in s.motor_current_a)
    friction_w = sum(m.viscous_nm_s_per_rad * w * w for w in s.motor_speed_rad_s)
    assert shaft_w == pytest.approx(motors_w - copper_w - friction_w, rel=1e-6)
    assert shaft_w == pytest.approx(38.8e3, rel=0.02)  # the reference's hover shaft power


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_braking_motors_return_eta_esc_of_their_power(params, kernel):
    # Commanding all rotors to 0 from hover: the ESCs brake (regenerate) at their current limit.
    plant, _ = _hovering(params, kernel, alt_m=50.0)
    plant.step([0.0] * 12)
    plant.step([0.0] * 12)
    s = plant.state()
    motors_w = sum(v * i for v, i in zip(s.motor_voltage_v, s.motor_current_a, strict=True))
    assert motors_w < -1e3  # really regenerating
    # the outputs are at the state after the tick; the battery current is the tick's mean, so
    # compare the dynamics' own bus current at this state
    out = plant.outputs()
    bus_w = out.bus_current_a * s.battery_v
    assert bus_w == pytest.approx(motors_w * params.motor.esc_efficiency, rel=1e-9)


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("rotor", [3, 9])  # an upper and a lower rotor
def test_thrust_loss_takes_the_drag_torque_with_the_thrust(params, kernel, rotor):
    i = rotor - 1
    loss = 0.3
    plant, trim = _hovering(params, kernel, alt_m=200.0)
    healthy = plant.outputs()
    failures = [RotorFailure()] * 12
    failures[i] = RotorFailure(FailureKind.THRUST_LOSS, loss)
    plant.set_failures(failures)
    damaged = plant.outputs()  # the same state: the same speeds
    assert damaged.thrust_n[i] == pytest.approx((1 - loss) * healthy.thrust_n[i], rel=1e-12)
    assert damaged.torque_nm[i] == pytest.approx((1 - loss) * healthy.torque_nm[i], rel=1e-12)
    others = [k for k in range(12) if k != i]
    assert [damaged.torque_nm[k] for k in others] == [healthy.torque_nm[k] for k in others]

    # Under its speed loop the damaged rotor settles at its command with the current its
    # lighter load needs: K i = b w + (1 - loss) Q_healthy(w).
    for _ in range(1500):
        plant.step(trim.speed_rad_s)
    s = plant.state()
    w = s.motor_speed_rad_s[i]
    assert w == pytest.approx(trim.speed_rad_s[i], rel=1e-4)
    m, r = params.motor, params.rotor
    eta_q = params.coax.torque_factor if rotor > 6 else 1.0
    q_healthy = eta_q * r.torque_coeff_nm_per_rad_s2 * w * w
    expected_a = (m.viscous_nm_s_per_rad * w + (1 - loss) * q_healthy) / m.torque_constant_nm_per_a
    assert s.motor_current_a[i] == pytest.approx(expected_a, rel=1e-3)
    assert s.motor_current_a[i] < 0.75 * trim.current_a[i]
    assert math.isfinite(s.battery_a)
