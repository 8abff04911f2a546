"""Issue 13 over MAVLink (pymavlink, loopback UDP, the simulator as a subprocess at 20x): rotors
stopped and restarted with SIM_MOT_FAIL in the issue's order are found failed and taken back
(STATUSTEXT "Motor N recovered") with the hover held within 1 m and 10 deg through every step;
rotors 1, 2 and 7 stopped together are a thrust deficit: the vehicle says so, lands (LAND) and
comes down upright, touching down under 3 m/s. Altitude and tilt from LOCAL_POSITION_NED and
ATTITUDE, steps timed by the simulator's own clock (time_boot_ms)."""

from __future__ import annotations

import math
import re

import pytest
from pymavlink import mavutil

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink
SPEED = "20"  # fast, yet a PARAM_SET lands within a fraction of a sim second of its time


def _set(sim, name: str, value: float) -> None:
    sim.send(sim.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))


def _hover(start_sim):
    sim = start_sim(speed=SPEED)
    assert sim.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4).result == 0
    assert sim.arm().result == 0
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == 0
    sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 9_800, timeout=60)
    return sim


class _Watch:
    """Everything heard, by sim time: the largest altitude error and tilt, the texts."""

    def __init__(self, sim, alt_m: float) -> None:
        self.sim, self.alt_m = sim, alt_m
        self.t_ms = 0
        self.alt_err = 0.0
        self.tilt_deg = 0.0
        self.texts: list[tuple[int, str]] = []
        self.modes: set[int] = set()
        self.vz: list[tuple[int, float]] = []

    def reset(self) -> None:
        self.alt_err = self.tilt_deg = 0.0

    def until(self, t_ms: int, stop=None, timeout: float = 60.0) -> None:
        """Read until the sim clock reaches t_ms (or `stop(self)` holds)."""
        while self.t_ms < t_ms and not (stop and stop(self)):
            m = self.sim.recv(
                ["ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT", "HEARTBEAT"], timeout=timeout
            )
            kind = m.get_type()
            if kind == "ATTITUDE":
                self.t_ms = max(self.t_ms, m.time_boot_ms)
                c = math.cos(m.roll) * math.cos(m.pitch)
                self.tilt_deg = max(self.tilt_deg, math.degrees(math.acos(max(-1.0, min(1.0, c)))))
            elif kind == "LOCAL_POSITION_NED":
                self.t_ms = max(self.t_ms, m.time_boot_ms)
                self.alt_err = max(self.alt_err, abs(-m.z - self.alt_m))
                self.vz.append((m.time_boot_ms, m.vz))
            elif kind == "STATUSTEXT":
                self.texts.append((self.t_ms, m.text))
            elif kind == "HEARTBEAT" and m.type != M.MAV_TYPE_GCS:
                self.modes.add(m.custom_mode)

    def said(self, pattern: str) -> list[tuple[int, str]]:
        return [(t, s) for t, s in self.texts if re.search(pattern, s)]


def test_failures_and_recoveries_in_the_issues_order_hold_the_hover(start_sim):
    sim = _hover(start_sim)
    w = _Watch(sim, 10.0)
    w.until(sim.recv("ATTITUDE").time_boot_ms + 3000)  # settle
    # (SIM_MOT_FAIL mask, sim seconds): rotor 1, none, rotor 7 (bit 6), none, rotor 2
    steps = ((1, 20), (0, 8), (64, 20), (0, 8), (2, 15))
    worst = []
    for mask, dur_s in steps:
        w.reset()
        _set(sim, "SIM_MOT_FAIL", float(mask))
        w.until(w.t_ms + dur_s * 1000)
        worst.append((mask, round(w.alt_err, 3), round(w.tilt_deg, 2)))
    print("per step (mask, max altitude error m, max tilt deg):", worst)
    for mask, alt_err, tilt in worst:
        assert alt_err < 1.0 and tilt < 10.0, (mask, alt_err, tilt)
    motor = [s for _, s in w.said(r"^Motor \d+ ")]
    assert motor == [
        "Motor 1 failure detected",
        "Motor 1 recovered",
        "Motor 7 failure detected",
        "Motor 7 recovered",
        "Motor 2 failure detected",
    ]
    assert not w.said("Thrust deficit")


def test_rotors_1_2_7_together_land_upright(start_sim):
    sim = _hover(start_sim)
    w = _Watch(sim, 10.0)
    w.until(sim.recv("ATTITUDE").time_boot_ms + 2000)
    w.reset()
    _set(sim, "SIM_MOT_FAIL", 1.0 + 2.0 + 64.0)
    w.until(w.t_ms + 40_000, stop=lambda w: bool(w.said("^Touchdown")))
    assert w.said("^Thrust deficit: descending$")
    assert 9 in w.modes  # LAND
    assert w.tilt_deg < 30.0
    (_, text), *_ = w.said("^Touchdown")
    speed = float(re.search(r"([\d.]+) m/s", text).group(1))
    print(f"max tilt {w.tilt_deg:.1f} deg, touchdown {speed:.2f} m/s")
    assert speed < 3.0
    assert len(w.said("Thrust deficit")) == 1
