"""Campaign cases with the inputs of the plant and the sensors (sitl.app.campaign.cases): a CG
offset and an inertia scale the plant gets and the autopilot does not, sensor faults set as
their SIM_* parameters at the failure's time; a case so flown and recorded re-runs identical."""

from __future__ import annotations

import dataclasses

import numpy as np

from sitl.app.campaign.cases import FIGURES, case_params, fly_case
from sitl.app.campaign.spec import Case, Scenario
from sitl.app.commands.rerun import rerun_log
from sitl.log.reader import read_log
from sitl.params import load_params
from sitl.physics.airframe import effectiveness_matrix

SCENARIO = Scenario(alt_m=10.0, fail_at_s=1.0, hold_s=4.0, land=False, land_limit_s=10.0)


def _same(a: object, b: object) -> bool:
    """Equal, or both NaN (a touchdown speed where none came)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def _case(**kw: object) -> Case:
    base = Case("00003", 77, (), None, 0.0, 0.0, 0.0, 1.0)
    return dataclasses.replace(base, **kw)


def test_the_case_airframe_has_the_cg_and_inertia_and_the_mixer_stays_nominal():
    p = load_params()
    assert case_params(p, _case()) is p  # nothing varied: the file's airframe
    q = case_params(p, _case(mass_kg=250.0, inertia_scale=1.2, cg_x_m=0.05, cg_y_m=-0.02))
    assert q.geometry.cg_offset_frd_m == (0.05, -0.02, 0.0)
    assert q.vehicle.mass_kg == 250.0
    assert q.inertia.iyy_kg_m2 == p.inertia.iyy_kg_m2 * 1.2 * 250.0 / 300.0
    assert np.array_equal(effectiveness_matrix(q), effectiveness_matrix(p))


def test_a_case_with_a_cg_offset_and_a_sensor_fault_flies_and_reruns_identical(tmp_path):
    p = load_params()
    nominal = fly_case(p, SCENARIO, _case(rotors=(1,)))
    case = _case(rotors=(1,), cg_x_m=0.1, cg_y_m=0.05, sensor_faults=(("SIM_GPS1_ENABLE", 0.0),))
    row = fly_case(p, SCENARIO, case, log=tmp_path / "case.mcap")
    assert row["sensor_faults"] == "SIM_GPS1_ENABLE=0" and row["cg_x_m"] == 0.1
    assert row["outcome"] == "holds" == nominal["outcome"]
    assert row["max_position_err_m"] != nominal["max_position_err_m"]
    again = fly_case(p, SCENARIO, case)
    assert all(_same(again[k], row[k]) for k in FIGURES)
    result = rerun_log(read_log(tmp_path / "case.mcap"))
    assert result.identical, result


def test_a_case_and_the_failures_triple_measure_one_flight_alike():
    """`dodeca-sitl failures --triples` and a campaign case share one measurement
    (`failcases.Watch`): the same flight (seed 0, the rotors stopped at 0.5 s, a 4 s hold) gives
    the same outcome, tilt, altitude lost and detection time, to the bit."""
    from sitl.app.failcases import run_triple

    p = load_params()
    rotors = (1, 3, 5)
    t = run_triple(p, rotors, hold_s=4.0)
    row = fly_case(p, dataclasses.replace(SCENARIO, fail_at_s=0.5), _case(seed=0, rotors=rotors))
    assert (t.outcome, t.max_tilt_deg, t.altitude_lost_m, t.detection_s) == (
        row["outcome"],
        row["max_tilt_deg"],
        row["altitude_lost_m"],
        row["detection_s"],
    )
    assert t.outcome == "holds" and 0.0 < t.detection_s < 1.0
