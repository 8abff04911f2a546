"""The compiled state sample against its formulas written out here: the same PlantState, bit
for bit.

`Plant.state()` fills every derived quantity (velocity and acceleration NED, specific force,
Euler angles, currents, thrusts, state of charge...) in one numba call; `_formulas` below
assembles the same quantities from the state vector, the plant's `outputs()` (one evaluation of
the dynamics) and `sitl.rotations`. Every float of the two must have the same bit pattern
(negative zeros included) over a flight with manoeuvres, wind, a touchdown, ticks on the
ground, a lift-off and rotor failures.
"""

import dataclasses
import math
import struct

import pytest

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.physics.battery import state_of_charge
from sitl.physics.core import NumbaKernel
from sitl.physics.plant import PlantState
from sitl.rotations import quat_to_dcm, quat_to_euler

pytestmark = pytest.mark.physics


def _formulas(plant: Plant) -> PlantState:
    """The snapshot's formulas on the plant's state and outputs (the test's own assembly)."""
    x = plant.x
    q = (x[6], x[7], x[8], x[9])
    out = plant.outputs()
    r = quat_to_dcm(q)
    vb = (x[3], x[4], x[5])
    vel_ned = tuple(r[k][0] * vb[0] + r[k][1] * vb[1] + r[k][2] * vb[2] for k in range(3))
    if plant.landed:
        acc_ned = (0.0, 0.0, 0.0)
        g = plant.model.gravity_m_s2
        sf = (-g * r[2][0], -g * r[2][1], -g * r[2][2])
    else:  # d/dt(R v) = R (v' + omega x v)
        p, qq, rr = x[10], x[11], x[12]
        a = out.accel_frd_m_s2
        ab = (
            a[0] + qq * vb[2] - rr * vb[1],
            a[1] + rr * vb[0] - p * vb[2],
            a[2] + p * vb[1] - qq * vb[0],
        )
        acc_ned = tuple(r[k][0] * ab[0] + r[k][1] * ab[1] + r[k][2] * ab[2] for k in range(3))
        sf = out.specific_force_frd_m_s2
    return PlantState(
        time_us=plant.time_us,
        pos_ned_m=(x[0], x[1], x[2]),
        vel_ned_m_s=vel_ned,
        vel_frd_m_s=vb,
        q_body_to_ned=q,
        euler_rad=quat_to_euler(q),
        rates_frd_rad_s=(x[10], x[11], x[12]),
        accel_ned_m_s2=acc_ned,
        specific_force_frd_m_s2=sf,
        motor_speed_rad_s=tuple(x[13:25]),
        motor_current_a=out.current_a,
        motor_voltage_v=tuple(plant.last_volts),
        rotor_thrust_n=out.thrust_n,
        battery_v=plant.bus_v,
        battery_a=plant.bus_current_a,
        battery_soc=state_of_charge(plant.params.battery, x[25]),
        charge_used_ah=x[25],
        landed=plant.landed,
    )


def _bits(state: PlantState) -> list[tuple[str, object]]:
    """Every field of a state, floats as their 64-bit patterns."""
    out: list[tuple[str, object]] = []
    for f in dataclasses.fields(PlantState):
        v = getattr(state, f.name)
        if isinstance(v, tuple):
            out += [(f"{f.name}[{i}]", struct.pack("<d", x)) for i, x in enumerate(v)]
        elif isinstance(v, float):
            out.append((f.name, struct.pack("<d", v)))
        else:
            out.append((f.name, (type(v), v)))
    return out


def _check(plant: Plant) -> PlantState:
    fast = plant.state()
    ref = _formulas(plant)
    assert type(fast) is PlantState
    assert _bits(fast) == _bits(ref)
    assert fast == ref and hash(fast) == hash(ref)
    return fast


def _fly(params, seconds: float, alt_m: float) -> list[PlantState]:
    trim = hover_trim(params)
    plant = Plant(params, kernel=NumbaKernel())
    plant.reset(
        (0.0, 0.0, -alt_m), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v
    )
    w0 = trim.speed_rad_s
    states = [_check(plant)]
    for n in range(int(round(seconds * 1000))):
        t = n * 1e-3
        if n == 200:
            plant.set_wind((4.0, -2.0, 0.5))
        if n == 1700:
            failures = [RotorFailure()] * 12
            failures[3] = RotorFailure(FailureKind.STOPPED)
            failures[7] = RotorFailure(FailureKind.STUCK)
            failures[11] = RotorFailure(FailureKind.THRUST_LOSS, 0.3)
            plant.set_failures(failures)
        if t < 0.6:  # hover with roll, pitch and yaw manoeuvres
            cmd = [w * (1.0 + 0.02 * math.sin(9.0 * t + i)) for i, w in enumerate(w0)]
        elif t < 1.5:  # let down: touches down
            cmd = [0.9 * w for w in w0]
        else:  # lift off again and climb, three rotors failed
            cmd = [1.08 * w for w in w0]
        plant.step(cmd)
        if n % 7 == 0 or plant.events:
            states.append(_check(plant))
            plant.drain_events()
    return states


def test_compiled_sample_is_the_reference_bit_for_bit(params):
    states = _fly(params, 2.2, 0.3)
    landed = [s.landed for s in states]
    assert False in landed and True in landed  # it flew, touched down and sat on the ground
    assert landed[-1] is False  # and lifted off again
    on_ground = [s for s in states if s.landed]
    assert all(s.accel_ned_m_s2 == (0.0, 0.0, 0.0) for s in on_ground)
    assert on_ground[0].specific_force_frd_m_s2[2] < -9.0  # the ground holds it up: -g on z
    failed = states[-1]
    assert failed.motor_current_a[3] == 0.0 and failed.rotor_thrust_n[11] > 0.0
    assert any(abs(s.euler_rad[0]) > 1e-4 for s in states)  # manoeuvres tilted it
    assert 0.0 < failed.battery_soc < params.battery.initial_soc


def test_unlimited_battery_keeps_its_charge_in_the_sample(params):
    battery = dataclasses.replace(params.battery, unlimited=True)
    states = _fly(dataclasses.replace(params, battery=battery), 0.1, 5.0)
    assert {s.battery_soc for s in states} == {params.battery.initial_soc}


def test_the_sample_is_cached_and_frozen(params):
    plant = Plant(params, kernel=NumbaKernel())
    a = plant.state()
    assert plant.state() is a
    try:
        a.battery_v = 0.0  # type: ignore[misc]
    except dataclasses.FrozenInstanceError:
        pass
    else:
        raise AssertionError("a PlantState must be frozen")
    plant.step([0.0] * 12)
    b = plant.state()
    assert b is not a and b.time_us == a.time_us + plant.dt_us
    assert plant.x[2] == b.pos_ned_m[2] == 0.0 and b.landed


def test_a_new_input_on_the_same_tick_samples_again(params):
    trim = hover_trim(params)
    plant = Plant(params, kernel=NumbaKernel())
    plant.reset((0.0, 0.0, -20.0), motor_speed_rad_s=trim.speed_rad_s)
    plant.step(trim.speed_rad_s)
    calm = _check(plant)
    plant.set_wind((8.0, 0.0, 0.0))  # the same tick, another derivative: drag on the body
    windy = _check(plant)
    assert windy is not calm and windy.time_us == calm.time_us
    assert windy.accel_ned_m_s2[0] > calm.accel_ned_m_s2[0]  # the wind pushes it north
    failures = [RotorFailure()] * 12
    failures[0] = RotorFailure(FailureKind.STOPPED)
    plant.set_failures(failures)
    assert _check(plant).motor_current_a[0] == 0.0
