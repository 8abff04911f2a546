"""Issue 15's sensor-fault acceptance over loopback UDP, pymavlink as the ground station, flying
on the estimate (AHRS_EKF_TYPE 3): GNSS lost in a GUIDED hover (SIM_GPS1_ENABLE 0) dead reckons,
then the EKF failsafe lands near where it was lost; a 50 m glitch (SIM_GPS1_GLTCH_X 0.00045 deg)
held 10 s is rejected and said, the estimate does not jump; a failed compass (SIM_MAG1_FAIL) and
a disabled baro (SIM_BARO_DISABLE) are said and flown through. The truth is SIMSTATE's.

Each test starts its own simulator at --speed 20 (a minute of flight in about 3 s) and keeps
every message it reads (`Watch`), so that no STATUSTEXT is lost between the ones it waits for.
"""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from pymavlink import mavutil

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink
M_PER_DEG_LAT = 111_319.5  # WGS84 at the equator; the tests compare distances of a few metres


class Watch:
    """Every message the client reads, with the sim time (ms) of the last stamped one."""

    TYPES = ["SIMSTATE", "STATUSTEXT", "HEARTBEAT", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE"]

    def __init__(self, sim: Any) -> None:
        self.sim = sim
        self.t_ms = 0
        self.truth: list[tuple[int, float, float]] = []  # (ms, lat deg, lon deg)
        self.texts: list[tuple[int, str]] = []
        self.local: list[tuple[int, float, float, float]] = []
        self.mode = -1
        self.landed_state = 0

    def until(self, cond: Any, sim_s: float, wall_s: float = 60.0) -> bool:
        """Read until cond(self) holds or `sim_s` more seconds of sim time pass."""
        end_ms = self.t_ms + int(sim_s * 1000)
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            m = self.sim.mav.recv_match(type=self.TYPES, blocking=True, timeout=0.5)
            if m is None:
                continue
            kind = m.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.t_ms = m.time_boot_ms
                self.local.append((m.time_boot_ms, m.x, m.y, m.z))
            elif kind == "SIMSTATE":
                self.truth.append((self.t_ms, m.lat * 1e-7, m.lng * 1e-7))
            elif kind == "STATUSTEXT":
                self.texts.append((self.t_ms, m.text))
            elif kind == "HEARTBEAT" and m.get_srcSystem() == 1:
                self.mode = m.custom_mode
            elif kind == "EXTENDED_SYS_STATE":
                self.landed_state = m.landed_state
            if cond(self):
                return True
            if self.t_ms >= end_ms:
                return False
        raise AssertionError("the simulator stopped answering")

    def truth_ne(self) -> tuple[float, float]:
        _, lat, lon = self.truth[-1]
        return self.ne(lat, lon)

    def ne(self, lat: float, lon: float) -> tuple[float, float]:
        _, lat0, lon0 = self.truth[0]
        return (
            (lat - lat0) * M_PER_DEG_LAT,
            (lon - lon0) * M_PER_DEG_LAT * math.cos(math.radians(lat0)),
        )

    def said(self, text: str) -> bool:
        return any(t == text for _, t in self.texts)


def set_param(sim: Any, name: str, value: float) -> None:
    sim.send(sim.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
    echo = sim.recv("PARAM_VALUE", lambda m: m.param_id == name, timeout=10)
    assert math.isclose(echo.param_value, value, rel_tol=1e-6, abs_tol=1e-9), (name, echo)


def hover_on_estimate(sim: Any, alt_m: float = 10.0) -> Watch:
    """AHRS_EKF_TYPE 3, GUIDED, armed once the estimator is ready, up to `alt_m`, 3 s settled."""
    set_param(sim, "AHRS_EKF_TYPE", 3.0)
    assert sim.command(M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert sim.arm().result == M.MAV_RESULT_ACCEPTED
    cmd = sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
    assert cmd.result == M.MAV_RESULT_ACCEPTED
    w = Watch(sim)
    assert w.until(lambda w: w.local and w.local[-1][3] < -(alt_m - 0.3) and w.truth, 60.0)
    w.until(lambda w: False, 3.0)
    return w


def test_gnss_lost_in_a_hover_lands_within_10_m_of_where_it_was_lost(start_sim):
    sim = start_sim(speed="20")
    w = hover_on_estimate(sim)
    lost_at, lost_ms = w.truth_ne(), w.t_ms
    set_param(sim, "SIM_GPS1_ENABLE", 0.0)
    drift = 0.0

    def watch(w: Watch) -> bool:
        nonlocal drift
        if w.t_ms - lost_ms <= 30_000:
            drift = max(drift, math.dist(w.truth_ne(), lost_at))
        return w.landed_state == M.MAV_LANDED_STATE_ON_GROUND and w.t_ms - lost_ms > 30_000

    assert w.until(watch, 90.0), "never landed"
    print(f"drift {drift:.1f} m, touchdown {math.dist(w.truth_ne(), lost_at):.1f} m")
    assert drift <= 10.0, drift  # true horizontal drift over the 30 s after the loss
    assert math.dist(w.truth_ne(), lost_at) <= 10.0  # where it touched down
    assert w.said("EKF variance") and w.said("EKF3 IMU0 stopped aiding")
    assert w.mode == 9  # LAND, ArduCopter's number
    fs_ms = next(t for t, text in w.texts if text == "EKF variance")
    # 10 s of dead reckoning, then 1 s of checks: EKF3 keeps the absolute position for
    # posRetryTimeUseVel_ms while the drag fusion aids the velocity (AP_NavEKF3.h
    # "posRetryTimeUseVel_ms = 10000"; AP_NavEKF3_Control.cpp setAidingMode: "if (!velAiding)
    # maxLossTime_ms = posRetryTimeNoVel_ms; else maxLossTime_ms = posRetryTimeUseVel_ms")
    assert 10_000 <= fs_ms - lost_ms <= 12_500


def test_a_50_m_glitch_for_10_s_is_rejected_said_and_the_estimate_does_not_jump(start_sim):
    sim = start_sim(speed="20")
    w = hover_on_estimate(sim)
    start = len(w.local)
    set_param(sim, "SIM_GPS1_GLTCH_X", 0.00045)  # degrees of latitude: about 50 m north
    w.until(lambda w: False, 10.0)
    set_param(sim, "SIM_GPS1_GLTCH_X", 0.0)
    w.until(lambda w: w.said("Glitch cleared"), 10.0)
    assert w.said("GPS Glitch or Compass error") and w.said("Glitch cleared")
    steps = [
        math.hypot(b[1] - a[1], b[2] - a[2])
        for a, b in zip(w.local[start:], w.local[start + 1 :], strict=False)
    ]
    assert max(steps) <= 2.0  # no jump of more than 2 m between two reports (10 Hz)
    x = [p[1] for p in w.local[start:]]
    assert max(x) - min(x) <= 2.0  # nor a slow walk toward the glitch
    assert w.mode == 4  # still GUIDED: a rejected glitch is no failsafe
    assert math.dist(w.truth_ne(), (0.0, 0.0)) <= 2.5


@pytest.mark.parametrize(
    ("param", "value", "lost", "back"),
    [
        ("SIM_MAG1_FAIL", 1.0, "EKF3 IMU0 compass timeout: heading on gyros",
         "EKF3 IMU0 is using the compass"),
        ("SIM_BARO_DISABLE", 1.0, "EKF3 IMU0 baro timeout: height from GNSS",
         "EKF3 IMU0 is using the baro"),
    ],
)  # fmt: skip
def test_a_failed_compass_or_baro_is_said_and_flown_through(start_sim, param, value, lost, back):
    sim = start_sim(speed="20")
    w = hover_on_estimate(sim)
    set_param(sim, param, value)
    assert w.until(lambda w: w.said(lost), 5.0), w.texts
    w.until(lambda w: False, 20.0)  # 20 s on the other sensors
    assert w.mode == 4 and not w.said("EKF variance")
    assert math.dist(w.truth_ne(), (0.0, 0.0)) <= 2.5  # still holding its place
    assert abs(w.local[-1][3] + 10.0) <= 1.5  # and its height (estimate)
    set_param(sim, param, 0.0)
    assert w.until(lambda w: w.said(back), 5.0), w.texts
