"""PlantSample, the lazy per-tick view of the plant: every field equals `Plant.state()`'s."""

from __future__ import annotations

from sitl.inputs import FlightMode, GuidedTarget
from sitl.params import load_params
from sitl.physics.plant import PlantState
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.plant_sample import PlantSample


def test_every_field_equals_the_plant_state_landed_hovering_and_moving() -> None:
    vehicle = Vehicle(load_params(None), seed=0)
    checked = 0
    for phase in ("landed", "hover", "moving"):
        if phase == "hover":
            vehicle.start_hover(10.0, FlightMode.GUIDED)
        elif phase == "moving":
            vehicle.handle(GuidedTarget(pos_ned_m=(30.0, -20.0, -15.0)))
        for _ in range(3):
            for _ in range(377):
                vehicle.step()
            sample = PlantSample(vehicle.plant)
            full = vehicle.plant.state()
            for name in PlantState.__slots__:
                # the same floats: computed by the same functions in the same order
                assert getattr(sample, name) == getattr(full, name), (phase, name)
                checked += 1
    assert max(abs(v) for v in PlantSample(vehicle.plant).vel_ned_m_s) > 1.0  # it was moving
    assert checked == 9 * len(PlantState.__slots__)


def test_a_field_that_is_not_there_is_an_attribute_error() -> None:
    sample = PlantSample(Vehicle(load_params(None), seed=0).plant)
    assert not hasattr(sample, "no_such_field")
    assert not hasattr(sample, "_private")
