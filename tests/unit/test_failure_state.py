"""One per-rotor failure state, four ways in (issue 13, item 3): SIM_MOT_FAIL (paper rotors),
SIM_ENGINE_FAIL with SIM_ENGINE_MUL (ArduPilot motors, a command factor as ArduPilot's SITL
applies to a motor's output), InjectMotorFailure (MAV_CMD_INJECT_FAILURE), the scenario API's
Failures. The last write wins, and SIM_MOT_FAIL / SIM_ENGINE_FAIL read back what it is now."""

from __future__ import annotations

import pytest

from sitl.inputs import InjectMotorFailure, MotorFailureType, Result, SetParam
from sitl.physics.airframe import ARDUPILOT_MOTOR_OF_ROTOR
from sitl.physics.core import NumbaKernel
from sitl.physics.plant import FailureKind, Plant, RotorFailure
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.scenario import Failures, Scenario

HEALTHY = RotorFailure()


def _kinds(v: Vehicle) -> list[tuple[FailureKind, float | None]]:
    return [(f.kind, f.value) for f in v.plant.failures]


def _params(v: Vehicle) -> tuple[float | None, ...]:
    return tuple(v.get_param(n) for n in ("SIM_MOT_FAIL", "SIM_ENGINE_FAIL", "SIM_ENGINE_MUL"))


def test_the_ardupilot_numbering_is_the_reference_table():
    # ardupilot.md: paper upper (CW) rotors 1..6 are AP motors 2, 3, 6, 7, 10, 11; lowers 1, 4, ...
    assert ARDUPILOT_MOTOR_OF_ROTOR == (2, 3, 6, 7, 10, 11, 1, 4, 5, 8, 9, 12)


def test_every_way_writes_the_same_state_and_the_last_write_wins(params):
    v = Vehicle(params)
    assert _params(v) == (0.0, 0.0, 1.0)
    # SIM_ENGINE_FAIL bit 0 = ArduPilot motor 1 = paper rotor 7 (ardupilot.md)
    assert v.handle(SetParam("SIM_ENGINE_MUL", 0.0)).ok
    assert v.handle(SetParam("SIM_ENGINE_FAIL", 1.0)).ok
    assert _kinds(v)[6] == (FailureKind.COMMAND_SCALE, 0.0)
    assert [k for k, _ in _kinds(v)].count(FailureKind.NONE) == 11
    assert _params(v) == (0.0, 1.0, 0.0)
    # SIM_ENGINE_MUL changes the factor of the motors SIM_ENGINE_FAIL names
    assert v.handle(SetParam("SIM_ENGINE_MUL", 0.25)).ok
    assert _kinds(v)[6] == (FailureKind.COMMAND_SCALE, 0.25)
    # SIM_MOT_FAIL bit 6 = paper rotor 7: it now stops, and SIM_ENGINE_FAIL shows it no longer
    assert v.handle(SetParam("SIM_MOT_FAIL", 64.0 + 1.0)).ok
    assert _kinds(v)[6] == _kinds(v)[0] == (FailureKind.STOPPED, None)
    assert _params(v) == (65.0, 0.0, 0.25)
    # MAV_CMD_INJECT_FAILURE's record: rotor 1 to a 50 % thrust loss, rotor 7 healthy
    assert v.handle(InjectMotorFailure(MotorFailureType.SLOW, (1,))).ok
    assert v.handle(InjectMotorFailure(MotorFailureType.OK, (7,))).ok
    assert _kinds(v)[0] == (FailureKind.THRUST_LOSS, 0.5)
    assert _kinds(v)[6] == (FailureKind.NONE, None)
    assert _params(v) == (0.0, 0.0, 0.25)  # neither parameter covers a thrust loss
    # clearing SIM_MOT_FAIL heals only the rotors it had stopped: the thrust loss stays
    assert v.handle(SetParam("SIM_MOT_FAIL", 0.0)).ok
    assert _kinds(v)[0] == (FailureKind.THRUST_LOSS, 0.5)
    # instance 0 (all): every rotor stuck, then every rotor healthy
    assert v.handle(InjectMotorFailure(MotorFailureType.STUCK, tuple(range(1, 13)))).ok
    assert {k for k, _ in _kinds(v)} == {FailureKind.STUCK}
    assert v.handle(InjectMotorFailure(MotorFailureType.OK, tuple(range(1, 13)))).ok
    assert v.plant.failures == (HEALTHY,) * 12
    # SIM_ENGINE_FAIL over every motor, read back over ArduPilot's numbers
    assert v.handle(SetParam("SIM_ENGINE_FAIL", 4095.0)).ok
    assert _params(v)[1] == 4095.0 and {k for k, _ in _kinds(v)} == {FailureKind.COMMAND_SCALE}
    events = [e.text for e in v.drain_events() if e.kind == "fault_motor"]
    assert events[:2] == ["Fault: rotor 1 thrust -50%", "Fault: rotor 7 healthy"]
    assert events[-1] == "Fault: all rotors healthy"


def test_the_scenario_api_writes_it_too_and_the_parameters_show_it(params):
    sc = Scenario(params).hover(10.0)
    sc.at(0.5, SetParam("SIM_ENGINE_FAIL", 2.0))  # AP motor 2 = paper rotor 1
    sc.at(1.0, Failures.stopped(7))  # replaces all 12: rotor 1 healthy again
    sc.run(1.5)
    v = sc.vehicle
    assert _params(v)[:2] == (64.0, 0.0)
    assert _kinds(v)[6] == (FailureKind.STOPPED, None) and _kinds(v)[0] == (FailureKind.NONE, None)


def test_bad_writes_are_refused_and_change_nothing(params):
    v = Vehicle(params)
    bad = (("SIM_ENGINE_MUL", 1.5), ("SIM_ENGINE_FAIL", 4096.0), ("SIM_ENGINE_FAIL", 0.5))
    for name, value in bad:
        assert v.handle(SetParam(name, value)).result is Result.DENIED
    with pytest.raises(ValueError):
        InjectMotorFailure(MotorFailureType.OFF, (13,))
    with pytest.raises(ValueError):
        InjectMotorFailure(MotorFailureType.OFF, ())
    assert v.plant.failures == (HEALTHY,) * 12 and _params(v) == (0.0, 0.0, 1.0)


@pytest.mark.physics
@pytest.mark.parametrize("kernel", [NumbaKernel()], ids=["numba"])
def test_a_command_factor_makes_the_esc_track_that_share_of_its_command(params, kernel):
    # the plant alone (no autopilot to notice): rotor 7's ESC sees half of the 120 rad/s asked
    plant = Plant(params, kernel=kernel)
    plant.reset((0.0, 0.0, -100.0), motor_speed_rad_s=(120.0,) * 12)
    fails = [HEALTHY] * 12
    fails[6] = RotorFailure(FailureKind.COMMAND_SCALE, 0.5)
    plant.set_failures(fails)
    for _ in range(1500):
        plant.step([120.0] * 12)
    w = plant.state().motor_speed_rad_s
    assert w[6] == pytest.approx(60.0, rel=0.01)
    assert all(wi == pytest.approx(120.0, rel=0.01) for i, wi in enumerate(w) if i != 6)
