"""The vehicle's typed commands (sitl.inputs): one handler per command type, looked up in a table.

`handle(vehicle, cmd)` applies one command at the current tick and answers with a
`CommandResult`; a bad value (an exception from a handler) is DENIED with its message, an unknown
command type UNSUPPORTED. Handlers that belong to a concept live with it (arming in
sitl.vehicle.arming, modes and GUIDED in sitl.vehicle.flightmodes, SIM_* faults in
sitl.vehicle.simparams, parameters in sitl.vehicle.parameters); the few small ones are here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sitl.autopilot.events import EventKind
from sitl.inputs import (
    ACCEPTED,
    Arm,
    AttitudeTarget,
    ChangeSpeed,
    ClearMission,
    Command,
    CommandResult,
    Disarm,
    FlightMode,
    GcsHeartbeat,
    GuidedTarget,
    InjectMotorFailure,
    Land,
    Result,
    ReturnToLaunch,
    SetHome,
    SetMissionCurrent,
    SetMode,
    SetParam,
    StartMission,
    Takeoff,
    UploadMission,
)


def handle(v: Any, cmd: Command) -> CommandResult:
    """Apply one typed command at the current tick; the answer says what happened and why."""
    # by the command's class, or the nearest base class that has a handler
    handler = next((_HANDLERS[t] for t in type(cmd).__mro__ if t in _HANDLERS), None)
    if handler is None:
        return CommandResult(Result.UNSUPPORTED, f"{type(cmd).__name__}: not supported")
    try:
        return handler(v, cmd)
    except (ValueError, TypeError, AttributeError, OverflowError) as exc:
        return CommandResult(Result.DENIED, str(exc)[:50])


def _change_speed(v: Any, cmd: ChangeSpeed) -> CommandResult:
    if not 0.1 <= cmd.speed_m_s <= 50.0:
        return CommandResult(Result.DENIED, f"Speed {cmd.speed_m_s:g} m/s: expected 0.1..50")
    v.cascade.set_xy_speed(cmd.speed_m_s)
    return ACCEPTED


def _clear_mission(v: Any, cmd: ClearMission) -> CommandResult:
    if v.mode is FlightMode.AUTO and v.armed and not v.plant.landed:
        return CommandResult(Result.DENIED, "Mission: cannot clear while flying it")
    v.mission.clear()
    return ACCEPTED


def _start_mission(v: Any, cmd: StartMission) -> CommandResult:
    if not v.mission.items:
        return CommandResult(Result.DENIED, "Mission: no mission")
    if not 1 <= cmd.first <= len(v.mission.items):
        return CommandResult(Result.DENIED, f"Mission: no item {cmd.first}")
    return v._set_mode(FlightMode.AUTO, start=cmd.first)  # type: ignore[no-any-return]


def _set_mission_current(v: Any, cmd: SetMissionCurrent) -> CommandResult:
    if not 1 <= cmd.seq <= len(v.mission.items):
        return CommandResult(Result.DENIED, f"Mission: no item {cmd.seq}")
    v.mission.set_current(cmd.seq)
    if v.mode is FlightMode.AUTO:
        v._mission_start_item()
    v._event(EventKind.MISSION_CURRENT, f"Mission: item {cmd.seq}", value=cmd.seq)
    return ACCEPTED


def _gcs_heartbeat(v: Any, cmd: GcsHeartbeat) -> CommandResult:
    # SYSID_MYGCS at its default 255 takes any ground station (as the bridge does)
    if cmd.sysid == v.ap.sysid_mygcs or v.ap.sysid_mygcs == 255:
        v._gcs_last_us = v.time_us
    return ACCEPTED


#: command type -> handler(vehicle, command)
_HANDLERS: dict[type, Callable[[Any, Any], CommandResult]] = {
    SetParam: lambda v, c: v._set_param(c.name, c.value),
    Arm: lambda v, c: v._arm(c.force),
    Disarm: lambda v, c: v._disarm_cmd(c.force),
    SetMode: lambda v, c: v._set_mode(c.mode),
    Takeoff: lambda v, c: v._takeoff_cmd(c.alt_m),
    GuidedTarget: lambda v, c: v._guided_target(c),
    AttitudeTarget: lambda v, c: v._attitude_target(c),
    Land: lambda v, c: v._set_mode(FlightMode.LAND),
    ReturnToLaunch: lambda v, c: v._set_mode(FlightMode.RTL),
    ChangeSpeed: _change_speed,
    SetHome: lambda v, c: v._set_home(c),
    UploadMission: lambda v, c: v._upload(c),
    ClearMission: _clear_mission,
    StartMission: _start_mission,
    SetMissionCurrent: _set_mission_current,
    InjectMotorFailure: lambda v, c: v._inject_failure(c),
    GcsHeartbeat: _gcs_heartbeat,
}
