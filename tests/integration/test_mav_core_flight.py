"""Flying through the core commands: arm and disarm with a refusal's reason, GUIDED takeoff, LAND."""

from __future__ import annotations

import pytest
from pymavlink import mavutil

pytestmark = pytest.mark.integration
M = mavutil.mavlink


@pytest.fixture(scope="module")
def sim(start_module_sim):
    """One simulator for this module's flights, run in order: each leaves the vehicle landed and disarmed."""
    return start_module_sim()


def _armed(hb) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _set_mode(sim, mode: int):
    return sim.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)


def test_arm_refused_with_reason_then_arm_and_disarm(sim):
    assert _set_mode(sim, 9).result == M.MAV_RESULT_ACCEPTED  # LAND: not a mode to arm in
    assert sim.recv("HEARTBEAT", lambda m: m.custom_mode == 9).base_mode == 89
    ack = sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_FAILED
    text = sim.recv("STATUSTEXT", lambda m: m.text.startswith("Arm:"))
    assert "LAND" in text.text
    assert not _armed(sim.recv("HEARTBEAT"))
    assert _set_mode(sim, 4).result == M.MAV_RESULT_ACCEPTED  # GUIDED
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    hb = sim.recv("HEARTBEAT", _armed)
    assert hb.base_mode == 217 and hb.custom_mode == 4
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
    assert sim.recv("HEARTBEAT", lambda m: not _armed(m)).base_mode == 89


def test_guided_takeoff_to_10_m_then_land_and_disarm(sim):
    assert _set_mode(sim, 4).result == M.MAV_RESULT_ACCEPTED
    assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == M.MAV_RESULT_ACCEPTED
    up = sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 9_500, timeout=120)
    start_ms = up.time_boot_ms
    hover = sim.recv(
        "GLOBAL_POSITION_INT", lambda m: m.time_boot_ms > start_ms + 5_000, timeout=120
    )
    assert 9_500 <= hover.relative_alt <= 10_500  # holds 10 m
    assert sim.recv("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_IN_AIR
    hb = sim.recv("HEARTBEAT")
    assert hb.system_status == M.MAV_STATE_ACTIVE and hb.base_mode == 217
    assert sim.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 9)
    hb = sim.recv(
        "HEARTBEAT", lambda m: not _armed(m), timeout=180
    )  # lands, then disarms by itself
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert abs(sim.recv("GLOBAL_POSITION_INT").relative_alt) < 200
    assert sim.recv("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
