"""Faults injected in flight through parameters, as any ground station can (PARAM_SET over UDP).

One flight at --speed max, hovering in GUIDED at 10 m: a steady wind from the north (SIM_WIND_SPD,
SIM_WIND_DIR) with turbulence (SIM_WIND_TURB) is held against (the vehicle leans north and stays
within a few metres); a stopped rotor (SIM_MOT_FAIL) is detected and flown through; a battery
reported low (BATT_LOW_MAH above what is left) sends it home (RTL), critical (BATT_CRT_MAH) makes
it land, and it lands and disarms. A second flight drains the battery itself (SIM_BATT_SOC) through
low and critical; SIM_LINK_LOSS drops its share of datagrams each way.
"""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from mavlink_bridge.streams import ROTOR_OF_AP_MOTOR
from sitl.app.commands.fuzz import drain

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink


def _set(sim, name: str, value: float) -> None:
    sim.send(sim.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
    echo = sim.recv("PARAM_VALUE", lambda m: m.param_id == name, timeout=20)
    assert echo.param_value == pytest.approx(value), (name, echo.param_value)


def _after(sim, mtype: str, ms: int, cond=None, timeout: float = 60.0):
    """The first `mtype` stamped at least `ms` of sim time from now (and meeting `cond`)."""
    t0 = sim.recv("ATTITUDE").time_boot_ms
    return sim.recv(
        mtype, lambda m: m.time_boot_ms >= t0 + ms and (cond is None or cond(m)), timeout=timeout
    )


def _hovering(start_sim):
    """A simulator at --speed max, hovering in GUIDED at 10 m."""
    sim = start_sim()
    assert sim.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4).result == 0
    assert sim.arm().result == 0
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == 0
    sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 9_500, timeout=60)
    return sim


def test_wind_motor_failure_and_battery_failsafes_in_flight(start_sim):
    sim = _hovering(start_sim)
    hold = _after(sim, "LOCAL_POSITION_NED", 2000)

    # wind from the north at 8 m/s with ~1 m/s gusts (Dryden, W20 = 5 m/s: sigma_u 0.95 m/s at
    # 10 m): it leans into it (thrust northwards) and holds
    _set(sim, "SIM_WIND_DIR", 0.0)
    _set(sim, "SIM_WIND_TURB", 5.0)
    _set(sim, "SIM_WIND_SPD", 8.0)
    att = _after(sim, "ATTITUDE", 15_000)
    pos = sim.recv("LOCAL_POSITION_NED")
    north_force = -att.pitch * math.cos(att.yaw) - att.roll * math.sin(
        att.yaw
    )  # small-angle tilt, NED north
    assert north_force > 0.02, (att.roll, att.pitch, att.yaw)
    assert math.hypot(pos.x - hold.x, pos.y - hold.y) < 5.0
    _set(sim, "SIM_WIND_SPD", 0.0)
    _set(sim, "SIM_WIND_TURB", 0.0)

    # rotor 1 stops: the autopilot finds it and the vehicle stays up
    _set(sim, "SIM_MOT_FAIL", 1.0)
    text = sim.recv("STATUSTEXT", lambda m: m.text.startswith("Motor"), timeout=60)
    assert text.text == "Motor 1 failure detected"
    alt = _after(sim, "GLOBAL_POSITION_INT", 10_000)
    assert alt.relative_alt > 7_000
    rpm = [
        *sim.recv("ESC_TELEMETRY_1_TO_4").rpm,
        *sim.recv("ESC_TELEMETRY_5_TO_8").rpm,
        *sim.recv("ESC_TELEMETRY_9_TO_12").rpm,
    ]  # ESCs in ArduCopter's motor order
    slot = ROTOR_OF_AP_MOTOR.index(1)
    assert rpm[slot] < 0.2 * min(r for i, r in enumerate(rpm) if i != slot), (
        rpm
    )  # rotor 1 is the stopped one

    # battery low: RTL; battery critical: LAND; then down and disarmed
    _set(sim, "BATT_LOW_MAH", 170_000.0)
    sim.recv("STATUSTEXT", lambda m: "battery low" in m.text, timeout=30)
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 6, timeout=30)
    _set(sim, "BATT_CRT_MAH", 165_000.0)
    sim.recv("STATUSTEXT", lambda m: "battery critical" in m.text, timeout=30)
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 9, timeout=30)
    hb = sim.recv(
        "HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, timeout=120
    )
    assert hb.system_status in (M.MAV_STATE_STANDBY, M.MAV_STATE_CRITICAL)
    drain(sim.mav.port)
    assert sim.recv("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND


def test_battery_drained_by_sim_batt_soc_goes_low_then_critical_in_flight(start_sim):
    sim = _hovering(start_sim)
    full = sim.recv("SYS_STATUS")
    assert full.battery_remaining >= 99
    full_mv = sum(v for v in sim.recv("BATTERY_STATUS").voltages if v != 65535)
    # 30 % left: below BATT_LOW_MAH (55 Ah, 34 % of 162 Ah by default), above BATT_CRT_MAH (40 Ah)
    _set(sim, "SIM_BATT_SOC", 30.0)
    sim.recv("STATUSTEXT", lambda m: m.text == "SIM_BATT_SOC: battery at 30 %", timeout=30)
    sim.recv("STATUSTEXT", lambda m: "battery low" in m.text, timeout=30)
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 6, timeout=30)  # RTL
    low = sim.recv("SYS_STATUS", lambda m: m.battery_remaining <= 30, timeout=30)
    assert low.battery_remaining >= 29
    low_mv = sum(v for v in sim.recv("BATTERY_STATUS").voltages if v != 65535)
    assert low_mv < full_mv - 5_000, (low_mv, full_mv)  # the open-circuit voltage fell with it
    # 20 % left: critical, it lands where it is (above the cutoff, which 5 % under hover load is)
    _set(sim, "SIM_BATT_SOC", 20.0)
    sim.recv("STATUSTEXT", lambda m: "battery critical" in m.text, timeout=30)
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 9, timeout=30)  # LAND
    crit = sim.recv("SYS_STATUS", lambda m: m.battery_remaining <= 20, timeout=30)
    assert crit.battery_remaining >= 19
    # out of range: refused on the wire, the value stays
    sim.send(sim.mav.mav.param_set_encode(1, 1, b"SIM_BATT_SOC", 150.0, 9))
    echo = sim.recv("PARAM_VALUE", lambda m: m.param_id == "SIM_BATT_SOC", timeout=20)
    assert echo.param_value == pytest.approx(20.0)
    text = sim.recv("STATUSTEXT", lambda m: m.text.startswith("SIM_BATT_SOC: 150"), timeout=20)
    assert text.text == "SIM_BATT_SOC: 150 not in -1..100"


def _set_link_loss(sim, pct):
    """PARAM_SET SIM_LINK_LOSS, repeated until its echo gets through (the link may be lossy)."""
    for _ in range(40):
        sim.send(sim.mav.mav.param_set_encode(1, 1, b"SIM_LINK_LOSS", pct, 9))  # 9: REAL32
        echo = sim.poll(
            "PARAM_VALUE",
            lambda m: m.param_id == "SIM_LINK_LOSS" and m.param_value == pct,
            timeout=1.0,
        )
        if echo is not None:
            return
    raise AssertionError(f"SIM_LINK_LOSS {pct} never confirmed")


def _attitude_share(sim, seconds):
    """ATTITUDE messages received per message sent (25 Hz in sim time) over `seconds` of sim time."""
    first = sim.recv("ATTITUDE")
    n, last = 1, first
    while last.time_boot_ms - first.time_boot_ms < seconds * 1000:
        last = sim.recv("ATTITUDE")
        n += 1
    sent = (last.time_boot_ms - first.time_boot_ms) / 40.0 + 1
    return n / sent


def test_link_loss_drops_its_share_each_way_and_is_reported(start_sim):
    sim = start_sim(speed="4")
    assert _attitude_share(sim, 4.0) > 0.97
    _set_link_loss(sim, 50.0)
    share = _attitude_share(sim, 20.0)
    assert 0.4 < share < 0.6, share  # out: half of ATTITUDE lost
    _set_link_loss(sim, 0.0)
    text = sim.recv("STATUSTEXT", lambda m: "SIM_LINK_LOSS" in m.text, timeout=10)
    assert "0 %" in text.text
    assert _attitude_share(sim, 4.0) > 0.97
