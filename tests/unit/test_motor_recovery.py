"""Issue 13, items 1 and 2 in process: a rotor found failed is watched and taken back when it
spins again (any sequence of failures and recoveries); a set of rotors that cannot hover with zero
moments comes down upright and lands; the static hover margin's linear program against the
reference's table; `dodeca-sitl failures --triples` on the hardest and a few random sets."""

import json
import math
import random

import numpy as np
import pytest
from pinned import on_truth

from sitl.app.cli import main
from sitl.app.failcases import OUTCOME_LIMITS, outcome, triple_cases
from sitl.autopilot.margin import hover_margin
from sitl.inputs import FlightMode
from sitl.vehicle.scenario import Failures, Scenario


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about something else and fly from boot (pinned.py)."""
    return on_truth(params)


#: issue 13's sequence: (time s, rotors stopped from then on)
SEQUENCE = ((15.0, (1,)), (35.0, ()), (43.0, (7,)), (63.0, ()), (71.0, (2,)))


def test_sequence_of_failures_and_recoveries_holds_the_hover(params):
    sc = Scenario(params).hover(10.0)
    for t, rotors in SEQUENCE:
        sc.at(t, Failures.stopped(*rotors))
    tr = sc.run(91.0, sample_hz=50)
    edges = [0.0] + [t for t, _ in SEQUENCE] + [91.0]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        w = tr.window(a, b)
        assert np.max(np.abs(tr.altitude_m[w] - 10.0)) < 1.0, (a, b)
        assert np.degrees(np.max(np.abs(tr.euler_rad[w, :2]))) < 10.0, (a, b)
    got = [
        (e.kind, int(e.value), e.time_us * 1e-6, e.text)
        for e in tr.events
        if e.kind in ("motor_failure_detected", "motor_recovered")
    ]
    assert [(k, n) for k, n, *_ in got] == [
        ("motor_failure_detected", 1),
        ("motor_recovered", 1),
        ("motor_failure_detected", 7),
        ("motor_recovered", 7),
        ("motor_failure_detected", 2),
    ]
    assert got[1][3] == "Motor 1 recovered"
    for (_, _, t_event, _), (t_step, _) in zip(got, SEQUENCE, strict=True):
        assert 0.0 < t_event - t_step < 0.6  # found from the ESC speeds, both ways
    # the allocator took rotors 1 and 7 back: both carry their share again at the end
    end = tr.window(90.0, 91.0)
    for r in (1, 7):
        assert np.min(tr.motor_speed_rad_s[end, r - 1]) > 100.0
    assert np.max(tr.motor_speed_rad_s[end, 1]) < 5.0  # rotor 2 stays stopped
    assert not [e for e in tr.events if e.kind == "thrust_deficit"]


def test_rotors_1_2_7_together_come_down_upright(params):
    sc = Scenario(params).hover(10.0)
    sc.at(1.0, Failures.stopped(1, 2, 7))
    tr = sc.run(20.0, sample_hz=50)
    air = ~tr.landed
    tilt = np.degrees(np.arccos(np.cos(tr.euler_rad[air, 0]) * np.cos(tr.euler_rad[air, 1])))
    assert np.max(tilt) < 30.0
    assert tr.touchdowns_m_s and tr.touchdowns_m_s[0] < 3.0
    said = [e for e in tr.events if e.kind == "thrust_deficit"]
    assert [e.text for e in said] == ["Thrust deficit: descending"]  # once
    assert FlightMode.LAND.value in set(tr.mode[tr.t_s > 2.0])


def test_a_rotor_still_stopped_is_not_taken_back(params):
    # the probe runs on a stopped rotor for 15 s: it never counts as recovered
    sc = Scenario(params).hover(10.0)
    sc.at(1.0, Failures.stopped(4))
    tr = sc.run(16.0, sample_hz=50)
    assert [e.kind for e in tr.events] == ["motor_failure_detected"]


def test_hover_margin_against_the_reference_table(params):
    # airframe.md section 4.7: the vehicle T/W left with zero moments is 1 / (the least largest
    # utilisation) where the lower rotors stay in the wake (the rows with no upper rotor lost
    # alone); a healthy vehicle without the yaw row needs exactly m g / (sum of T_max)
    r, c = params.rotor, params.coax
    t_up = r.thrust_coeff_n_per_rad_s2 * r.max_speed_rad_s**2
    mg = params.vehicle.mass_kg * params.environment.gravity_m_s2
    assert hover_margin(params, [], yaw=False) == pytest.approx(
        mg / (6 * t_up * (1 + c.thrust_factor)), rel=1e-9
    )
    # with yaw: the lowers' Q/T is eta_Q/eta_T times the uppers', so T_up = that x T_low
    rho = c.torque_factor / c.thrust_factor
    assert hover_margin(params, []) == pytest.approx(
        mg / (6 * (1 + rho)) / (c.thrust_factor * t_up), rel=1e-9
    )
    for stopped, tw in (([], 1.94), ([6], 1.62), ([0, 6], 1.32), ([0, 6, 3, 9], 1.29)):
        assert 1.0 / hover_margin(params, stopped) == pytest.approx(tw, abs=0.006), stopped
    assert 1.0 / hover_margin(params, [0, 6, 1, 7]) == pytest.approx(0.65, abs=0.006)
    assert math.isinf(hover_margin(params, range(6)))  # all uppers: no yaw balance


def test_outcome_thresholds():
    lim = OUTCOME_LIMITS
    assert outcome(0.5, 10.0, None) == "holds"
    assert outcome(lim["hold_altitude_m"] + 0.01, 10.0, None) == "crashes"
    assert outcome(10.0, 20.0, 1.5) == "lands"
    assert outcome(10.0, 20.0, lim["max_touchdown_m_s"]) == "crashes"
    assert outcome(0.1, lim["max_tilt_deg"], None) == "crashes"


def test_triples_command_on_the_hardest_and_random_sets(params, capsys):
    sets = sorted(triple_cases(), key=lambda s: -hover_margin(params, [r - 1 for r in s]))
    chosen = sets[:2] + random.Random(13).sample(sets[2:], 3) + [(1, 2, 7)]
    argv = ["failures", "--triples", "--json"]
    for s in chosen:
        argv += ["--rotors", ",".join(map(str, s))]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [tuple(r["rotors"]) for r in rows] == [tuple(sorted(s)) for s in chosen]
    for r in rows:
        assert set(r) >= {
            "rotors",
            "static_margin_yaw",
            "static_margin_no_yaw",
            "outcome",
            "max_tilt_deg",
            "altitude_lost_m",
            "touchdown_m_s",
        }
        assert r["outcome"] != "crashes" and r["max_tilt_deg"] < 30.0, r
        if r["static_margin_yaw"] is not None and r["static_margin_yaw"] <= 0.9:
            assert r["outcome"] == "holds" and r["altitude_lost_m"] <= 1.0, r
        elif r["outcome"] == "lands":
            assert r["touchdown_m_s"] < 3.0, r
        assert r["static_margin_no_yaw"] <= r["static_margin_yaw"] or r["static_margin_yaw"] is None


def test_triples_command_refuses_a_bad_set(capsys):
    assert main(["failures", "--triples", "--rotors", "1,2"]) == 2
    assert "expected three different rotors" in capsys.readouterr().err


def test_three_adjacent_uppers_hold_while_the_heading_gives_way(params):
    # margin 0.86 with yaw: a hover with zero moments exists, but only with the lower rotors at
    # their floor; roll and pitch keep their room and the yaw balance gives way, so the vehicle
    # turns slowly. It must keep holding after the heading error would have passed 180 deg.
    sc = Scenario(params).hover(10.0)
    sc.at(1.0, Failures.stopped(2, 3, 4))
    tr = sc.run(36.0, sample_hz=50)
    assert np.max(np.abs(tr.altitude_m - 10.0)) < 1.0
    assert np.degrees(np.max(np.abs(tr.euler_rad[:, :2]))) < 10.0
    turned = np.sum(np.abs(np.diff(np.unwrap(tr.euler_rad[:, 2]))))
    assert turned > math.pi  # it did turn through half a revolution and more
    assert not [e for e in tr.events if e.kind == "thrust_deficit"]
