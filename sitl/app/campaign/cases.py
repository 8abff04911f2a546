"""One campaign case flown headless (no sockets), deterministic from its own seed
(`fly_case`): the airframe with the case's mass, CG offset and inertia scale (`case_params`),
hover at the scenario's height in GUIDED (trimmed, armed: `Vehicle.start_hover`), the wind and
the battery set as the SIM_* parameters would, the rotors stopped and the sensor faults (SIM_*
parameters) set at fail_at_s (the autopilot is told of neither), a hold of hold_s, then LAND.

The figures are measured as the failures command's triples are (`sitl.app.failcases.Watch`),
and the outcome is theirs (`sitl.app.failcases.outcome`, OUTCOME_LIMITS): `holds`
(airborne through the hold, within 1 m of its height, tilt under 30 deg), `lands` (came down
upright during the hold, slower than 3 m/s) or `crashes`. Every figure is measured on the plant's
true state, whatever the loops fly on.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

from sitl.app.campaign.spec import Case, Scenario
from sitl.app.failcases import Watch, outcome
from sitl.inputs import (
    FlightMode,
    InjectMotorFailure,
    Land,
    MotorFailureType,
    SetParam,
    StartHover,
)
from sitl.params import Params

SAMPLE_S = 0.02  # the figures' sampling period (sim time)


def case_params(params: Params, case: Case) -> Params:
    """The airframe of `case`: its mass, the inertia scaled with it (the same shape: a uniform
    change of the mass distribution) and by `inertia_scale`, and the CG moved by (cg_x_m,
    cg_y_m) from where the file puts it (the geometric centre by default). The offset is the
    plant's alone: the autopilot keeps the nominal geometry (docs/plant.md, "CG offset"); the
    inertia about the CG is the scaled one, plus the file's `cg_moved_mass_kg` term if any."""
    out = params
    k = case.inertia_scale
    if case.mass_kg is not None:
        k *= case.mass_kg / params.vehicle.mass_kg
        vehicle = dataclasses.replace(params.vehicle, mass_kg=case.mass_kg)
        out = dataclasses.replace(out, vehicle=vehicle)
    if k != 1.0:
        i = params.inertia
        inertia = dataclasses.replace(
            i, **{f.name: getattr(i, f.name) * k for f in dataclasses.fields(i)}
        )
        out = dataclasses.replace(out, inertia=inertia)
    if case.cg_x_m or case.cg_y_m:
        g = params.geometry
        x, y, z = g.cg_offset_frd_m
        cg = (x + case.cg_x_m, y + case.cg_y_m, z)
        out = dataclasses.replace(out, geometry=dataclasses.replace(g, cg_offset_frd_m=cg))
    return out


def fly_case(
    params: Params, scenario: Scenario, case: Case, log: Path | None = None
) -> dict[str, Any]:
    """Fly `case`; its inputs and figures as one results row (a flat dict). With `log`, the
    flight is recorded there (an MCAP log that `dodeca-sitl rerun` re-simulates: every input,
    the start in hover too, is a typed input)."""
    from sitl.vehicle.facade import Vehicle

    wall0 = time.perf_counter()
    p = case_params(params, case)
    v = Vehicle(p, seed=case.seed)
    rec = None
    if log is not None:
        from sitl.log.recorder import McapRecorder

        rec = McapRecorder(log)
        rec.on_start(v, ["dodeca-sitl", "campaign", "case", case.case_id], case.seed)

    def apply(item: Any, what: str) -> None:
        r = v.handle(item)
        if rec is not None:
            rec.on_input(v.tick, item, r)
        if not r.ok:
            raise ValueError(f"case {case.case_id}: {what}: {r.reason}")

    def advance(n: int) -> None:
        v.advance(n)
        if rec is not None and v.tick % rec.tick_stride == 0:
            rec.on_tick(v)

    apply(StartHover(scenario.alt_m), "the start in hover")
    for name, value in (
        ("SIM_WIND_SPD", case.wind_speed_m_s),
        ("SIM_WIND_DIR", case.wind_dir_deg % 360.0),
        ("SIM_WIND_TURB", case.turbulence_m_s),
    ):
        if value:
            apply(SetParam(name, float(value)), f"{name} {value}")
    if case.battery_soc < 1.0:
        apply(SetParam("SIM_BATT_SOC", 100.0 * case.battery_soc), "SIM_BATT_SOC")
    hz = p.rates.physics_hz
    chunk = max(1, int(round(SAMPLE_S * hz)))
    before = int(round(scenario.fail_at_s * hz))  # ticks to the failure
    for _ in range(before // chunk):
        advance(chunk)
    if before % chunk:
        advance(before % chunk)
    t_fail_us = v.time_us
    home = v.plant.state().pos_ned_m
    charge0 = v.plant.state().charge_used_ah
    if case.rotors:
        apply(InjectMotorFailure(MotorFailureType.OFF, case.rotors), "the failure")
    for name, value in case.sensor_faults:
        apply(SetParam(name, value), f"{name} {value:g}")
    end_hold_us = t_fail_us + int(scenario.hold_s * 1e6)
    end_us = end_hold_us + int(scenario.land_limit_s * 1e6)
    w = Watch(scenario.alt_m, SAMPLE_S, home_ne=(home[0], home[1]))
    touchdown_in_hold: float | None = None
    landing = False
    while True:
        advance(chunk)
        now = v.time_us
        for e in w.sample(v, attitude=not landing):  # the figures stop when it lands
            if rec is not None:
                rec.on_event(e)
        if w.touchdown_m_s is not None and not landing:
            touchdown_in_hold = w.touchdown_m_s
        if w.touchdown_m_s is not None or now >= end_us or w.max_tilt_deg >= 90.0:
            break
        if now >= end_hold_us and not landing:
            if not scenario.land:
                break
            landing = True
            if v.mode is not FlightMode.LAND:
                apply(Land(), "LAND")
    det = w.detection_s(case.rotors, t_fail_us)
    err, tilt, touchdown = w.max_altitude_err_m, w.max_tilt_deg, w.touchdown_m_s
    result = outcome(err, tilt, touchdown_in_hold)
    if touchdown_in_hold is None and v.time_us < end_hold_us:
        result = "crashes"  # it stopped flying (tilted over) before the hold ended
    st = v.plant.state()
    if rec is not None:
        rec.on_close()
    return {
        **case.inputs(),
        "outcome": result,
        "max_tilt_deg": tilt,
        "altitude_lost_m": w.altitude_lost_m,
        "max_position_err_m": w.max_position_err_m,
        "touchdown_m_s": math.nan if touchdown is None else float(touchdown),
        "energy_wh": w.energy_wh,
        "charge_used_ah": st.charge_used_ah - charge0,
        "detection_s": det,
        "sim_s": (v.time_us - t_fail_us) * 1e-6 + scenario.fail_at_s,
        "wall_s": time.perf_counter() - wall0,
    }


# the row's figures that must agree exactly between two flights of one case (not wall_s)
FIGURES = (
    "outcome",
    "max_tilt_deg",
    "altitude_lost_m",
    "max_position_err_m",
    "touchdown_m_s",
    "energy_wh",
    "charge_used_ah",
    "detection_s",
    "sim_s",
)
