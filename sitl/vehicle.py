"""The vehicle: plant + autopilot on one clock, stepped with explicit typed inputs.

This is the interface that the MAVLink bridge, the scenario API and the log re-simulation drive.
It knows nothing of sockets, files or wall time.

    v = Vehicle(params, seed=0)
    v.handle(SetMode(FlightMode.GUIDED))   # -> CommandResult, applied at the current tick
    v.handle(Arm())
    v.handle(Takeoff(10.0))
    v.set_pilot(PilotInput(throttle=0.5))  # or None: no pilot input this tick
    v.step()                               # one physics tick (autopilot when its tick is due)
    t = v.telemetry()                      # VehicleTelemetry snapshot
    for e in v.drain_events(): ...         # VehicleEvent: arming, modes, failsafes, mission progress

Parameters: `param_table()` lists every tunable as a MAVLink-style `ParamInfo`;
`handle(SetParam(name, value))` validates and applies (DENIED with a reason when out of range,
UNSUPPORTED for an unknown name); `get_param(name)` reads one.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from .inputs import (
    ACCEPTED,
    Command,
    CommandResult,
    FlightMode,
    ParamInfo,
    PilotInput,
    Result,
    SetParam,
    VehicleEvent,
)
from .params import Params
from .plant import Kernel, Plant, PlantState


class SystemStatus(enum.IntEnum):
    """MAV_STATE numbers."""

    BOOT = 1
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    EMERGENCY = 6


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


class Vehicle:
    """Plant + autopilot. This first version has no autopilot: the motors stay still."""

    def __init__(self, params: Params, seed: int = 0, kernel: Kernel | None = None) -> None:
        self.params = params
        self.seed = seed
        self.plant = Plant(params, kernel=kernel)
        self.mode = FlightMode.STABILIZE
        self.armed = False
        self._pilot: PilotInput | None = None
        self._cmd = [0.0] * 12
        self._events: list[VehicleEvent] = []

    @property
    def tick(self) -> int:
        return self.plant.tick

    @property
    def time_us(self) -> int:
        return self.plant.time_us

    def handle(self, cmd: Command) -> CommandResult:
        if isinstance(cmd, SetParam):
            return CommandResult(Result.UNSUPPORTED, f"unknown parameter {cmd.name}")
        return CommandResult(Result.UNSUPPORTED, f"{type(cmd).__name__}: no autopilot yet")

    def set_pilot(self, pilot: PilotInput | None) -> None:
        self._pilot = pilot

    def step(self) -> None:
        self.plant.step_unchecked(self._cmd)

    def drain_events(self) -> list[VehicleEvent]:
        out, self._events = self._events, []
        return out

    def param_table(self) -> list[ParamInfo]:
        return []

    def get_param(self, name: str) -> float | None:
        return None

    def telemetry(self) -> VehicleTelemetry:
        home = self.params.home
        return VehicleTelemetry(
            time_us=self.time_us,
            plant=self.plant.state(),
            mode=self.mode,
            armed=self.armed,
            landed_state=LandedState.ON_GROUND if self.plant.landed else LandedState.IN_AIR,
            system_status=SystemStatus.STANDBY,
            armable=False,
            home_lat_deg=home.lat_deg,
            home_lon_deg=home.lon_deg,
            home_alt_m=home.alt_m,
            battery_remaining_pct=100.0 * self.plant.state().battery_soc,
            mission_current=0,
            mission_count=0,
            target_pos_ned_m=None,
            motor_cmd_rad_s=tuple(self._cmd),
            pilot=self._pilot,
            failsafe="",
        )


__all__ = ["ACCEPTED", "LandedState", "SystemStatus", "Vehicle", "VehicleTelemetry"]
