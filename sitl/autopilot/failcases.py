"""Motor-failure cases (issue 3, item 9): hover at 10 m at MTOW, full battery, still air, GUIDED;
rotors stop (the plant's spin-down; the autopilot is not told and must detect it); hold for 20 s;
then LAND. Pass: attitude within 10 deg, altitude within 2 m, position within 5 m while holding,
touchdown at most 1.5 m/s, no crash.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from itertools import combinations

import numpy as np

from ..airframe import N_ARMS
from ..inputs import Land
from ..params import Params

LIMITS = {"attitude_deg": 10.0, "altitude_m": 2.0, "position_m": 5.0, "touchdown_m_s": 1.5}


@dataclass(frozen=True, slots=True)
class FailureCase:
    rotors: tuple[int, ...]  # paper numbers
    max_attitude_deg: float  # largest |roll| or |pitch| from the failure to the end of the hold
    max_altitude_err_m: float
    max_position_err_m: float
    detection_s: float  # from the failure to the last of its rotors detected (inf: never)
    touchdown_m_s: float  # inf: did not land in time
    passed: bool

    def to_dict(self) -> dict[str, object]:
        return {
            "rotors": list(self.rotors),
            "max_attitude_deg": _fin(self.max_attitude_deg),
            "max_altitude_err_m": _fin(self.max_altitude_err_m),
            "max_position_err_m": _fin(self.max_position_err_m),
            "detection_s": _fin(self.detection_s),
            "touchdown_m_s": _fin(self.touchdown_m_s),
            "pass": self.passed,
        }


def _fin(v: float) -> float | None:
    return round(v, 4) if math.isfinite(v) else None


def single_cases() -> list[tuple[int, ...]]:
    """The 12 single rotors, then the 6 whole arms (upper j with lower j + 6)."""
    return [(r,) for r in range(1, 13)] + [(a, a + N_ARMS) for a in range(1, N_ARMS + 1)]


def pair_cases() -> list[tuple[int, ...]]:
    return list(combinations(range(1, 13), 2))


def run_case(
    params: Params,
    rotors: tuple[int, ...],
    alt_m: float = 10.0,
    settle_s: float = 1.0,
    hold_s: float = 20.0,
    land_limit_s: float = 40.0,
    land_speed_m_s: float | None = None,
) -> FailureCase:
    """One case; land_speed_m_s overrides LAND_SPEED (the tests use 1 m/s to save sim time)."""
    from ..scenario import Failures, Scenario

    if land_speed_m_s is not None:
        params = replace(params, autopilot=replace(params.autopilot, land_speed=land_speed_m_s))
    sc = Scenario(params).hover(alt_m)
    sc.at(settle_s, Failures.stopped(*rotors))
    sc.at(settle_s + hold_s, Land())
    v = sc.vehicle
    tr = sc.run(settle_s + hold_s, sample_hz=250)
    w = tr.window(settle_s, settle_s + hold_s)
    att = float(np.degrees(np.max(np.abs(tr.euler_rad[w, :2])))) if len(tr.t_s[w]) else math.inf
    alt = float(np.max(np.abs(tr.altitude_m[w] - alt_m)))
    pos = float(np.max(np.hypot(tr.pos_ned_m[w, 0], tr.pos_ned_m[w, 1])))
    found = {int(e.value): e.time_us for e in tr.events if e.kind == "motor_failure_detected"}
    t_fail_us = int(settle_s * 1e6)
    det = (
        max((found[r] - t_fail_us) * 1e-6 for r in rotors)
        if all(r in found for r in rotors)
        else math.inf
    )
    touchdown = math.inf
    crashed = not math.isfinite(att) or att > 60.0
    if not crashed:
        n = int(land_limit_s * params.rates.physics_hz)
        chunk = params.rates.ticks(params.rates.autopilot_hz)  # only the touchdown speed is used
        for _ in range(0, n, chunk):
            v.advance(chunk)
            if v.plant.landed:
                break
        for e in v.drain_events():
            if e.kind == "touchdown":
                touchdown = e.value
                break
    ok = (
        att <= LIMITS["attitude_deg"]
        and alt <= LIMITS["altitude_m"]
        and pos <= LIMITS["position_m"]
        and touchdown <= LIMITS["touchdown_m_s"]
    )
    return FailureCase(tuple(rotors), att, alt, pos, det, touchdown, ok)
