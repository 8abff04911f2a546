"""Motor-failure cases (issue 3, item 9): hover at 10 m at MTOW, full battery, still air, GUIDED;
rotors stop (the plant's spin-down; the autopilot is not told and must detect it); hold for 20 s;
then LAND. Pass: attitude within 10 deg, altitude within 2 m, position within 5 m while holding,
touchdown at most 1.5 m/s, no crash.

Three rotors at once (issue 13, `run_triple`, `dodeca-sitl failures --triples`): the static
margin (`margin.hover_margin`) and the outcome `holds`, `lands` or `crashes` by OUTCOME_LIMITS.

Every figure is measured on the plant's true state (the scenario's trajectory, `plant.state()`),
whatever the loops fly on (AHRS_EKF_TYPE 3: the estimate, which `refresh_truth` returns). The
triples' measurement (`Watch`: tilt, altitude lost, touchdown, detection) is also the campaign's
(`sitl.app.campaign.cases.fly_case`): one source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any

import numpy as np

from sitl.inputs import Land
from sitl.params import Params
from sitl.physics.airframe import N_ARMS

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
    from sitl.vehicle.scenario import Failures, Scenario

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


# --- three rotors at once (issue 13): holds, lands or crashes ---------------------------------

#: The outcome thresholds, in one place (other cases and docs use these):
#: `holds`: airborne through the whole hold, altitude within HOLD_ALTITUDE_M of the target and
#: tilt under MAX_TILT_DEG all the time; `lands`: came down upright (tilt under MAX_TILT_DEG all
#: the way) and touched down slower than MAX_TOUCHDOWN_M_S; `crashes`: anything else.
OUTCOME_LIMITS = {"hold_altitude_m": 1.0, "max_tilt_deg": 30.0, "max_touchdown_m_s": 3.0}


def outcome(max_altitude_err_m: float, max_tilt_deg: float, touchdown_m_s: float | None) -> str:
    """`holds`, `lands` or `crashes` (OUTCOME_LIMITS); touchdown_m_s None: still airborne."""
    lim = OUTCOME_LIMITS
    if not max_tilt_deg < lim["max_tilt_deg"]:
        return "crashes"
    if touchdown_m_s is None:
        return "holds" if max_altitude_err_m <= lim["hold_altitude_m"] else "crashes"
    return "lands" if touchdown_m_s < lim["max_touchdown_m_s"] else "crashes"


@dataclass(frozen=True, slots=True)
class TripleCase:
    rotors: tuple[int, ...]  # paper numbers
    static_margin_yaw: float  # margin.hover_margin with the yaw row (inf: no hover at all)
    static_margin_no_yaw: float  # ... with the yaw moment free
    outcome: str  # holds, lands, crashes
    max_tilt_deg: float  # largest tilt from vertical, from the failure to the end
    altitude_lost_m: float  # the most the vehicle came below its hover altitude (m)
    touchdown_m_s: float | None  # None: did not come down
    detection_s: float  # failure to the last of its rotors detected (inf: never)

    def to_dict(self) -> dict[str, object]:
        return {
            "rotors": list(self.rotors),
            "static_margin_yaw": _fin(self.static_margin_yaw),
            "static_margin_no_yaw": _fin(self.static_margin_no_yaw),
            "outcome": self.outcome,
            "max_tilt_deg": _fin(self.max_tilt_deg),
            "altitude_lost_m": _fin(self.altitude_lost_m),
            "touchdown_m_s": None if self.touchdown_m_s is None else _fin(self.touchdown_m_s),
            "detection_s": _fin(self.detection_s),
        }


@dataclass(slots=True)
class Watch:
    """What a failure case measures, sampled every `dt_s` of sim time on the plant's true state
    (`plant.state()`, whatever the loops fly on), from the failure on: the one measurement of
    `run_triple` and the campaign's `fly_case`.

    Tilt from vertical from the attitude quaternion (cos tilt = R_22 = 1 - 2 (x^2 + y^2)), the
    altitude lost below and the altitude error about `alt_m`, the horizontal distance from
    `home_ne`, the battery's energy (V I dt), the first touchdown's speed and when each rotor's
    failure was detected (`motor_failure_detected`)."""

    alt_m: float
    dt_s: float
    home_ne: tuple[float, float] = (0.0, 0.0)
    max_tilt_deg: float = 0.0
    altitude_lost_m: float = 0.0
    max_altitude_err_m: float = 0.0
    max_position_err_m: float = 0.0
    energy_wh: float = 0.0
    touchdown_m_s: float | None = None
    found_us: dict[int, int] = field(default_factory=dict)

    def sample(self, v: Any, attitude: bool = True) -> list[Any]:
        """Take one sample of vehicle `v` (after it advanced dt_s): the energy always, the
        attitude and position figures if `attitude` (a campaign stops them when it lands);
        returns the events drained from `v`, in order."""
        st = v.plant.state()
        self.energy_wh += st.battery_v * st.battery_a * self.dt_s / 3600.0
        if attitude:
            _, qx, qy, _ = st.q_body_to_ned
            c = 1.0 - 2.0 * (qx * qx + qy * qy)
            self.max_tilt_deg = max(
                self.max_tilt_deg, math.degrees(math.acos(max(-1.0, min(1.0, c))))
            )
            up = -st.pos_ned_m[2]
            self.altitude_lost_m = max(self.altitude_lost_m, self.alt_m - up)
            self.max_altitude_err_m = max(self.max_altitude_err_m, abs(up - self.alt_m))
            off = math.hypot(st.pos_ned_m[0] - self.home_ne[0], st.pos_ned_m[1] - self.home_ne[1])
            self.max_position_err_m = max(self.max_position_err_m, off)
        events = v.drain_events()
        for e in events:
            if e.kind == "motor_failure_detected":
                self.found_us.setdefault(int(e.value), e.time_us)
            elif e.kind == "touchdown" and self.touchdown_m_s is None:
                self.touchdown_m_s = e.value
        return list(events)

    def detection_s(self, rotors: tuple[int, ...], t_fail_us: int) -> float:
        """From the failure at t_fail_us to the last of `rotors` detected (s); inf if one never
        was; 0 with no rotors failed."""
        if not rotors:
            return 0.0
        if all(r in self.found_us for r in rotors):
            return max((self.found_us[r] - t_fail_us) * 1e-6 for r in rotors)
        return math.inf


def triple_cases() -> list[tuple[int, ...]]:
    """The 220 sets of three rotors (paper numbers)."""
    return list(combinations(range(1, 13), 3))


def run_triple(
    params: Params,
    rotors: tuple[int, ...],
    alt_m: float = 10.0,
    settle_s: float = 0.5,
    hold_s: float = 20.0,
    land_limit_s: float = 30.0,
    sample_s: float = 0.02,
) -> TripleCase:
    """Hover at alt_m (MTOW, GUIDED, full battery, still air), the rotors stop at settle_s; the
    vehicle is flown for hold_s after that, and, if it has come down or is landing by then,
    until it touches down (at most land_limit_s more). Tilt and altitude are sampled every
    sample_s of sim time."""
    from sitl.autopilot.margin import hover_margin
    from sitl.physics.plant import FailureKind, RotorFailure
    from sitl.vehicle.facade import Vehicle

    dead = [r - 1 for r in rotors]
    m_yaw = hover_margin(params, dead, yaw=True)
    m_free = hover_margin(params, dead, yaw=False)
    v = Vehicle(params, seed=0)
    v.start_hover(alt_m)
    hz = params.rates.physics_hz
    chunk = max(1, int(round(sample_s * hz)))
    v.advance(int(round(settle_s * hz)))
    t_fail_us = v.time_us
    v.set_failures(
        tuple(
            RotorFailure(FailureKind.STOPPED) if i + 1 in rotors else RotorFailure()
            for i in range(12)
        )
    )
    end_hold_us = t_fail_us + int(hold_s * 1e6)
    end_us = end_hold_us + int(land_limit_s * 1e6)
    from sitl.inputs import FlightMode

    w = Watch(alt_m, chunk / hz)
    while True:
        v.advance(chunk)
        w.sample(v)
        now = v.time_us
        if w.touchdown_m_s is not None or now >= end_us or w.max_tilt_deg >= 90.0:
            break
        if (
            now >= end_hold_us
            and v.mode is not FlightMode.LAND
            and w.max_altitude_err_m < alt_m * 0.5
        ):
            break  # held (or failed to) through the hold, and not coming down
    touchdown = w.touchdown_m_s
    res = outcome(w.max_altitude_err_m, w.max_tilt_deg, touchdown)
    if touchdown is None and v.time_us >= end_us:
        res = "crashes"  # neither held nor came down in time
    return TripleCase(
        tuple(rotors),
        m_yaw,
        m_free,
        res,
        w.max_tilt_deg,
        w.altitude_lost_m,
        touchdown,
        w.detection_s(tuple(rotors), t_fail_us),
    )
