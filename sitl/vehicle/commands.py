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
    StartHover,
    StartMission,
    Takeoff,
    UploadMission,
)
from sitl.vehicle import arming, flightmodes, parameters, simparams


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
    return flightmodes.set_mode(v, FlightMode.AUTO, start=cmd.first)  # type: ignore[no-any-return]


def _set_mission_current(v: Any, cmd: SetMissionCurrent) -> CommandResult:
    if not 1 <= cmd.seq <= len(v.mission.items):
        return CommandResult(Result.DENIED, f"Mission: no item {cmd.seq}")
    v.mission.set_current(cmd.seq)
    if v.mode is FlightMode.AUTO:
        flightmodes.mission_start_item(v)
    v._event(EventKind.MISSION_CURRENT, f"Mission: item {cmd.seq}", value=cmd.seq)
    return ACCEPTED


def _gcs_heartbeat(v: Any, cmd: GcsHeartbeat) -> CommandResult:
    # SYSID_MYGCS at its default 255 takes any ground station (as the bridge does)
    if cmd.sysid == v.ap.sysid_mygcs or v.ap.sysid_mygcs == 255:
        v._gcs_last_us = v.time_us
    return ACCEPTED


#: command type -> handler(vehicle, command)
def _start_hover(v: Any, c: StartHover) -> CommandResult:
    v.start_hover(float(c.alt_m), c.mode)
    return ACCEPTED


_HANDLERS: dict[type, Callable[[Any, Any], CommandResult]] = {
    SetParam: lambda v, c: parameters.set_param(v, c.name, c.value),
    Arm: lambda v, c: arming.arm(v, c.force),
    Disarm: lambda v, c: arming.disarm_cmd(v, c.force),
    SetMode: lambda v, c: flightmodes.set_mode(v, c.mode),
    Takeoff: lambda v, c: flightmodes.takeoff_cmd(v, c.alt_m),
    GuidedTarget: lambda v, c: flightmodes.guided_target(v, c),
    AttitudeTarget: lambda v, c: flightmodes.attitude_target(v, c),
    Land: lambda v, c: flightmodes.set_mode(v, FlightMode.LAND),
    ReturnToLaunch: lambda v, c: flightmodes.set_mode(v, FlightMode.RTL),
    ChangeSpeed: _change_speed,
    SetHome: lambda v, c: flightmodes.set_home(v, c),
    UploadMission: lambda v, c: flightmodes.upload(v, c),
    ClearMission: _clear_mission,
    StartMission: _start_mission,
    SetMissionCurrent: _set_mission_current,
    InjectMotorFailure: lambda v, c: simparams.inject_failure(v, c),
    GcsHeartbeat: _gcs_heartbeat,
    StartHover: _start_hover,
}
