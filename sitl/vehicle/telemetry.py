"""The vehicle's status as the world sees it: the MAVLink state enums (SystemStatus, LandedState,
BatteryState), the VehicleTelemetry record and `snapshot`, which makes one.

Vehicle binds `snapshot` as its method `telemetry`; moved from sitl/vehicle/facade.py as it was, its
`self` is the Vehicle.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from sitl.autopilot.events import Failsafe
from sitl.geo import Home
from sitl.inputs import FlightMode, PilotInput
from sitl.physics.plant import PlantState


class SystemStatus(enum.IntEnum):
    """MAV_STATE numbers."""

    BOOT = 1
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    EMERGENCY = 6


class BatteryState(enum.IntEnum):
    """MAV_BATTERY_CHARGE_STATE numbers: the battery failsafes' state, and the cutoff."""

    OK = 1
    LOW = 2  # below BATT_LOW_MAH
    CRITICAL = 3  # below BATT_CRT_MAH
    FAILED = 5  # the pack has cut off: the motors are unpowered


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE numbers."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class VehicleTelemetry:
    """What the vehicle shows the world at one tick. Home is the local NED origin."""

    time_us: int
    plant: PlantState
    mode: FlightMode
    armed: bool
    landed_state: LandedState
    system_status: SystemStatus
    armable: bool  # every pre-arm check passes (SYS_STATUS pre-arm bit, MAVSDK health)
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float  # above mean sea level
    battery_remaining_pct: float
    mission_current: int  # seq of the active mission item (0: none)
    mission_count: int  # items 1..N uploaded (home not counted)
    target_pos_ned_m: tuple[float, float, float] | None  # the position controller's target
    motor_cmd_rad_s: tuple[float, ...]  # the 12 ESC speed commands, paper order
    pilot: PilotInput | None  # the pilot input in effect (None: none, or lost)
    failsafe: str  # "" or the active failsafe's name
    home_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # home about the local origin
    motors_failed: tuple[int, ...] = ()  # rotors (1..12) the autopilot has found failed
    battery_state: BatteryState = BatteryState.OK
    attitude_target_rad: tuple[float, float, float] = (
        0.0,
        0.0,
        0.0,
    )  # shaped roll, pitch, yaw targets


def snapshot(self: Any) -> VehicleTelemetry:
    home = self.params.home
    # the home (NED about the boot position) in degrees, on the bridge's own tangent plane
    lat, lon, home_alt_m = Home(home.lat_deg, home.lon_deg, home.alt_m).to_geodetic(*self.home)
    ps = self.plant.state()
    c = self.cascade
    landed = self.plant.landed
    if landed:
        ls = LandedState.ON_GROUND
    elif self._takeoff:
        ls = LandedState.TAKEOFF
    elif self._land_phase or self.mode is FlightMode.LAND:
        ls = LandedState.LANDING
    else:
        ls = LandedState.IN_AIR
    fs = self.active_failsafe()
    status = (
        SystemStatus.CRITICAL
        if fs and self.armed
        else (SystemStatus.ACTIVE if self.armed else SystemStatus.STANDBY)
    )
    target, att_target = c.telemetry_targets()
    if not self.armed:
        target = None
    return VehicleTelemetry(
        time_us=self.time_us,
        plant=ps,
        mode=self.mode,
        armed=self.armed,
        landed_state=ls,
        system_status=status,
        armable=not self.armed and self.prearm_failure() == "",
        home_lat_deg=lat,
        home_lon_deg=lon,
        home_alt_m=home_alt_m,
        battery_remaining_pct=100.0 * ps.battery_soc,
        mission_current=self.mission.current,
        mission_count=len(self.mission.items),
        target_pos_ned_m=target,
        motor_cmd_rad_s=tuple(self._cmd),
        pilot=self._pilot,
        failsafe=fs,
        home_ned_m=self.home,
        motors_failed=tuple(sorted(i + 1 for i in self.monitor.failed)),
        attitude_target_rad=att_target,
        battery_state=(
            BatteryState.FAILED
            if self.plant.battery_cut_off
            else BatteryState.CRITICAL
            if self._fs[Failsafe.BATTERY_CRITICAL]
            else BatteryState.LOW
            if self._fs[Failsafe.BATTERY_LOW]
            else BatteryState.OK
        ),
    )
