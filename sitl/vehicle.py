"""The vehicle: plant + autopilot on one clock, stepped with explicit typed inputs.

This is the interface that the MAVLink bridge, the scenario API and the log re-simulation drive.
It knows nothing of sockets, files or wall time.

    v = Vehicle(params, seed=0)
    v.handle(SetMode(FlightMode.GUIDED))   # -> CommandResult, applied at the current tick
    v.handle(Arm())
    v.handle(Takeoff(10.0))
    v.set_pilot(PilotInput(throttle=0.5))  # held until replaced; None: no pilot input from now on
    v.step()                               # one physics tick (autopilot when its tick is due)
    v.advance(250)                         # 250 ticks, exactly as 250 step() calls, faster
    t = v.telemetry()                      # VehicleTelemetry snapshot
    for e in v.drain_events(): ...         # VehicleEvent: arming, modes, failsafes, missions

Pilot input: `set_pilot(p)` says input p arrived (it stays in effect until the next call);
`set_pilot(None)` says that input has stopped. The input counts as lost (failsafe, sticks
released) once it has stopped and RC_OVERRIDE_TIME of sim time has passed since the last input
arrived; until then the last sticks are held. (The bridge calls `set_pilot(None)` when its own
overrides expire, RC_OVERRIDE_TIME after the last packet: the failsafe then acts at once.) A
vehicle that never had pilot input is a scripted vehicle: no failsafe.

Parameters: `param_table()` lists every tunable as a MAVLink-style `ParamInfo`;
`handle(SetParam(name, value))` validates and applies at the next tick (DENIED with a reason
when out of range or not finite, UNSUPPORTED for an unknown name); `get_param(name)` reads one.

The autopilot runs compiled (`sitl.autopilot.kernel`, bit for bit the Python cascade) when numba
imports; `Vehicle(params, autopilot="python")` or DODECA_AUTOPILOT=python runs the reference.

Everything is deterministic: timers run in sim time, randomness (turbulence) comes from
`numpy.random.SeedSequence(seed)` streams. `state_digest()` hashes the full state.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import math
import operator
import os
import struct
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .airframe import ARDUPILOT_MOTOR_OF_ROTOR
from .autopilot.control import DEG, Cascade, XyMode, YawMode, ZMode, wrap_pi
from .autopilot.mission import MissionExecutor
from .autopilot.motors import MotorMonitor
from .autopilot.paramtable import autopilot_param_infos, numeric_fields
from .autopilot.pilot import shape_stick, throttle_to_climb, throttle_to_thrust
from .autopilot.truth import Truth, read_truth
from .dynamics import X_MOTOR
from .inputs import (
    ACCEPTED,
    SLOW_THRUST_LOSS,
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
    MissionCommand,
    MotorFailureType,
    ParamInfo,
    PilotInput,
    Result,
    ReturnToLaunch,
    SetHome,
    SetMissionCurrent,
    SetMode,
    SetParam,
    Severity,
    StartMission,
    Takeoff,
    UploadMission,
    VehicleEvent,
)
from .params import AutopilotParams, Params
from .plant import HEALTHY, FailureKind, Kernel, Plant, PlantState, RotorFailure
from .rotations import euler_to_quat, quat_to_euler
from .trim import hover_trim
from .turbulence import DrydenTurbulence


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


#: SIM_* parameters: (name, is_int, min, max, description)
SIM_PARAMS: tuple[tuple[str, bool, float, float, str], ...] = (
    (
        "SIM_MOT_FAIL",
        True,
        0.0,
        4095.0,
        "bitmask: bit k-1 stops rotor k (paper numbering); reads back the rotors stopped now",
    ),
    (
        "SIM_ENGINE_FAIL",
        True,
        0.0,
        4095.0,
        "bitmask: bit k-1 scales ArduPilot motor k's command by SIM_ENGINE_MUL; reads back the "
        "motors scaled now",
    ),
    ("SIM_ENGINE_MUL", False, 0.0, 1.0, "command factor of the SIM_ENGINE_FAIL motors (0..1)"),
    ("SIM_WIND_SPD", False, 0.0, 60.0, "mean wind speed (m/s)"),
    (
        "SIM_WIND_DIR",
        False,
        0.0,
        360.0,
        "direction the wind comes from (deg, clockwise from north)",
    ),
    (
        "SIM_WIND_TURB",
        False,
        0.0,
        30.0,
        "Dryden turbulence: W20, the wind at 20 ft setting its intensity (m/s; sigma_w = 0.1 W20;"
        " light 7.7, moderate 15.4, severe 23.2; 0: off)",
    ),
    (
        "SIM_BATT_SOC",
        False,
        -1.0,
        100.0,
        "sets the battery's state of charge now (%); it drains on from there; -1: untouched",
    ),
)

_MANUAL = (FlightMode.STABILIZE, FlightMode.ALT_HOLD, FlightMode.LOITER)
_NO_X = np.zeros(1)  # the plant-state argument of a compiled call that does not read it
AUTOPILOTS = ("compiled", "python")


def _autopilot_choice(name: str | None) -> str:
    """The autopilot implementation: `name`, else $DODECA_AUTOPILOT, else the compiled one when
    numba imports (as the plant's `default_kernel`)."""
    if name is None:
        name = os.environ.get("DODECA_AUTOPILOT") or None
    if name is not None:
        if name not in AUTOPILOTS:
            raise ValueError(f"autopilot {name!r}: expected one of {', '.join(AUTOPILOTS)}")
        return name
    try:
        import numba  # noqa: F401
    except ImportError:
        return "python"
    return "compiled"


_PACKERS: dict[int, struct.Struct] = {}
_NAN4 = (math.nan, math.nan, math.nan, math.nan)  # no pilot input
_EARTH_R = 6378137.0
_TURB_TICKS = 20  # physics ticks per turbulence update (50 Hz at 1 kHz)


class Vehicle:
    """Plant + autopilot."""

    def __init__(
        self,
        params: Params,
        seed: int = 0,
        kernel: Kernel | None = None,
        autopilot: str | None = None,
    ) -> None:
        self.params = params
        self.seed = seed
        #: "compiled" (sitl.autopilot.kernel) or "python" (the reference cascade)
        self.autopilot = _autopilot_choice(autopilot)
        if self.autopilot == "compiled":  # a first run compiles both kernels at once (jitcache)
            from .jitcache import load_kernels

            load_kernels(plant=kernel is None)
        self.plant = Plant(params, kernel=kernel)
        # on the ground at home, facing the home heading (--home LAT,LON,ALT,HEADING)
        self.plant.reset((0.0, 0.0, 0.0), (0.0, 0.0, math.radians(params.home.heading_deg)))
        self.ap: AutopilotParams = params.autopilot
        self._ap_digest = repr(self.ap).encode()  # the tunables in effect, for the state digest
        self._ap_crc = zlib.crc32(self._ap_digest)  # ... and for the control digest
        self._fast: Any = None  # sitl.autopilot.kernel when compiled
        self.truth: Any
        if self.autopilot == "compiled":
            from .autopilot import compiled
            from .autopilot import kernel as ap_kernel

            self._fast = ap_kernel
            self.cascade: Cascade = compiled.CompiledCascade(params, self.ap)
            self._ap_s = self.cascade.s  # type: ignore[attr-defined]  # the state array, kept
            self._cmd_view = self._ap_s[ap_kernel.S_CMD : ap_kernel.S_CMD + 12]
            self.truth = compiled.TruthView(self.cascade.s)  # type: ignore[attr-defined]
            self._autopilot = self._autopilot_compiled  # type: ignore[method-assign]
        else:
            self.cascade = Cascade(params, self.ap)
            self.truth = Truth()
        self._xwork: Any = None
        self._xview: Any = None
        self._home_in_s: Any = None  # the home the compiled fence test has
        self._batt_quiet_ap: Any = None
        self._batt_quiet_below = -math.inf
        self.refresh_truth()
        self.cascade.reset_to(self.truth)
        self.monitor: Any = self._new_monitor()
        self._deficit = False  # a thrust-deficit episode is on (said once, until it ends)
        self.mission = MissionExecutor()
        self.mode = FlightMode.STABILIZE
        self.armed = False
        self._ticks_att = params.rates.ticks(params.rates.autopilot_hz)
        self._ticks_pos = params.rates.ticks(params.rates.position_hz)
        self._dt_att = 1.0 / params.rates.autopilot_hz
        self.home = (0.0, 0.0, 0.0)
        self._cmd = [0.0] * 12
        self._events: list[VehicleEvent] = []
        # pilot input
        self._pilot: PilotInput | None = None  # what is in effect
        self._pilot_seen = False
        self._pilot_stopped_us: int | None = None  # set_pilot(None) given (and no input since)
        self._pilot_last_us = 0  # when the last input arrived
        self._sticks_for: tuple[Any, Any] = (None, None)  # (input, parameters) shaped last
        self._sticks_now = (0.0, 0.0, 0.0, 0.5)
        # flight state
        self._takeoff = False  # a takeoff is under way (GUIDED / AUTO)
        self._landed_us: int | None = self.time_us  # since when on the ground
        self._touched_down = False  # on the ground after a flight (not just armed there)
        self._guided_vel_until_us = 0
        self._guided_att_until_us = 0
        self._guided_vel = (0.0, 0.0, 0.0)
        self._yaw_face_target = False
        self._rtl_phase = 0  # 0 climb, 1 return, 2 land
        self._rtl_alt = 0.0  # m up: the altitude of the return leg
        self._land_phase = False  # AUTO / RTL: descending to land
        # failsafes
        self._fs: dict[str, bool] = {
            "input": False,
            "gcs": False,
            "battery_low": False,
            "battery_critical": False,
            "fence": False,
        }
        self._gcs_last_us: int | None = None
        # simulation parameters
        self._sim = {
            "SIM_MOT_FAIL": 0.0,  # these three mirror the plant's rotor failures (_sync_failures)
            "SIM_ENGINE_FAIL": 0.0,
            "SIM_ENGINE_MUL": 1.0,
            "SIM_WIND_SPD": 0.0,
            "SIM_WIND_DIR": 0.0,
            "SIM_WIND_TURB": 0.0,
            "SIM_BATT_SOC": -1.0,
        }
        self._pending: dict[str, float] = {}
        ss = np.random.SeedSequence(seed)
        (self._turb_seq,) = ss.spawn(1)
        #: Dryden gusts (sitl.turbulence), on their own stream, updated every _TURB_TICKS ticks
        self._turb = DrydenTurbulence(
            np.random.default_rng(self._turb_seq), _TURB_TICKS / params.rates.physics_hz
        )
        self._gust = [0.0, 0.0, 0.0]  # NED (m/s): the turbulence's latest gust
        self._mean_wind = (0.0, 0.0, 0.0)
        self._wind_axes = (1.0, 0.0)  # north, east of the gusts' u axis: along the mean wind
        #: True: the flight mode does not write the cascade's setpoints; the caller does (the
        #: step-response test stand drives `cascade.roll_cmd`, `alt_cmd`, ... directly).
        self.hold_setpoints = False

    # --- mode and arming -------------------------------------------------------------------

    _ap_s: Any = None  # the compiled autopilot's state array: it mirrors the two below

    @property
    def mode(self) -> FlightMode:
        return self._mode

    @mode.setter
    def mode(self, mode: FlightMode) -> None:
        self._mode = mode
        if self._ap_s is not None:  # for compiled readers (a recorder's log tap)
            self._ap_s[self._fast.S_MODE] = float(mode.value)

    @property
    def armed(self) -> bool:
        return self._armed

    @armed.setter
    def armed(self, armed: bool) -> None:
        self._armed = armed
        if self._ap_s is not None:
            self._ap_s[self._fast.S_ARMED] = 1.0 if armed else 0.0

    def status_slots(self) -> tuple[Any, int] | None:
        """(array, i): the compiled autopilot's state array, which holds the mode's number at
        i and the arming (1.0 / 0.0) at i + 1, kept current by every change; None with the
        Python autopilot."""
        return None if self._ap_s is None else (self._ap_s, self._fast.S_MODE)

    # --- clock -----------------------------------------------------------------------------

    @property
    def tick(self) -> int:
        return self.plant.tick

    @property
    def time_us(self) -> int:
        return self.plant.time_us

    # --- scenario helpers ------------------------------------------------------------------

    def start_hover(
        self, alt_m: float, mode: FlightMode = FlightMode.GUIDED, yaw_rad: float = 0.0
    ) -> None:
        """Put the vehicle in trimmed hover at `alt_m` above home, armed, in `mode` (GUIDED or
        LOITER / ALT_HOLD), holding that point: the start of the step-response and failure cases."""
        if not (math.isfinite(alt_m) and alt_m > 0.0):
            raise ValueError(f"hover altitude {alt_m!r}: expected a positive number of metres")
        tr = hover_trim(self.params)
        self.plant.reset(
            (0.0, 0.0, -alt_m),
            (0.0, 0.0, yaw_rad),
            motor_speed_rad_s=tr.speed_rad_s,
            motor_voltage_v=tr.voltage_v,
        )
        self.refresh_truth()
        self.armed = True
        self.mode = mode
        self._landed_us = None
        self.cascade.reset_to(self.truth)
        self._enter_mode(mode)
        self._cmd = list(tr.speed_rad_s)
        self.cascade.cmd = list(self._cmd)
        self.monitor = self._new_monitor()

    def refresh_truth(self) -> Any:
        """Read the true state from the plant now into `self.truth` (the autopilot reads it at its
        own ticks) and return it."""
        fast = self._fast
        if fast is None:
            return read_truth(self.plant.x, self.truth)
        fast.STEP(self.cascade.s, self._x_view(), fast.OP_PRE, False, False)  # type: ignore[attr-defined]
        return self.truth

    def _new_monitor(self) -> Any:
        """A fresh motor-failure monitor (the compiled one keeps its state in the cascade's
        array)."""
        if self._fast is not None:
            from .autopilot.compiled import CompiledMonitor

            return CompiledMonitor(
                self.cascade.s,  # type: ignore[attr-defined]
                self.ap.mot_fail_err,
                self.ap.mot_fail_time,
            )
        return MotorMonitor(self.ap.mot_fail_err, self.ap.mot_fail_time)

    # --- commands --------------------------------------------------------------------------

    def handle(self, cmd: Command) -> CommandResult:
        """Apply one typed command at the current tick; the answer says what happened and why."""
        try:
            return self._handle(cmd)
        except (ValueError, TypeError, AttributeError, OverflowError) as exc:
            return CommandResult(Result.DENIED, str(exc)[:50])

    def _handle(self, cmd: Command) -> CommandResult:
        if isinstance(cmd, SetParam):
            return self._set_param(cmd.name, cmd.value)
        if isinstance(cmd, Arm):
            return self._arm(cmd.force)
        if isinstance(cmd, Disarm):
            return self._disarm_cmd(cmd.force)
        if isinstance(cmd, SetMode):
            return self._set_mode(cmd.mode)
        if isinstance(cmd, Takeoff):
            return self._takeoff_cmd(cmd.alt_m)
        if isinstance(cmd, GuidedTarget):
            return self._guided_target(cmd)
        if isinstance(cmd, AttitudeTarget):
            return self._attitude_target(cmd)
        if isinstance(cmd, Land):
            return self._set_mode(FlightMode.LAND)
        if isinstance(cmd, ReturnToLaunch):
            return self._set_mode(FlightMode.RTL)
        if isinstance(cmd, ChangeSpeed):
            if not 0.1 <= cmd.speed_m_s <= 50.0:
                return CommandResult(
                    Result.DENIED, f"Speed {cmd.speed_m_s:g} m/s: expected 0.1..50"
                )
            self.cascade.set_xy_speed(cmd.speed_m_s)
            return ACCEPTED
        if isinstance(cmd, SetHome):
            return self._set_home(cmd)
        if isinstance(cmd, UploadMission):
            return self._upload(cmd)
        if isinstance(cmd, ClearMission):
            if self.mode is FlightMode.AUTO and self.armed and not self.plant.landed:
                return CommandResult(Result.DENIED, "Mission: cannot clear while flying it")
            self.mission.clear()
            return ACCEPTED
        if isinstance(cmd, StartMission):
            if not self.mission.items:
                return CommandResult(Result.DENIED, "Mission: no mission")
            if not 1 <= cmd.first <= len(self.mission.items):
                return CommandResult(Result.DENIED, f"Mission: no item {cmd.first}")
            res = self._set_mode(FlightMode.AUTO, start=cmd.first)
            return res
        if isinstance(cmd, SetMissionCurrent):
            if not 1 <= cmd.seq <= len(self.mission.items):
                return CommandResult(Result.DENIED, f"Mission: no item {cmd.seq}")
            self.mission.set_current(cmd.seq)
            if self.mode is FlightMode.AUTO:
                self._mission_start_item()
            self._event("mission_current", f"Mission: item {cmd.seq}", value=cmd.seq)
            return ACCEPTED
        if isinstance(cmd, InjectMotorFailure):
            return self._inject_failure(cmd)
        if isinstance(cmd, GcsHeartbeat):
            # SYSID_MYGCS at its default 255 takes any ground station (as the bridge does)
            if cmd.sysid == self.ap.sysid_mygcs or self.ap.sysid_mygcs == 255:
                self._gcs_last_us = self.time_us
            return ACCEPTED
        return CommandResult(Result.UNSUPPORTED, f"{type(cmd).__name__}: not supported")

    # --- arming ----------------------------------------------------------------------------

    def prearm_failure(self) -> str:
        """The first failing pre-arm check as its STATUSTEXT, or "" when the vehicle may arm."""
        if self.mode in (FlightMode.RTL, FlightMode.LAND):
            return f"Arm: mode {self.mode.name} not armable"
        if self.mode is FlightMode.AUTO and not self.mission.items:
            return "Arm: AUTO with no mission"
        if self.mode in _MANUAL and self._pilot is not None and self._pilot.throttle > 0.05:
            return "Arm: throttle not low"
        if not self.plant.landed:
            return "Arm: not on the ground"
        t = self.truth
        if abs(t.roll) > 10.0 * DEG or abs(t.pitch) > 10.0 * DEG:
            return "Arm: not level"
        if self.ap.batt_low_mah > 0.0 and self._remaining_mah() <= self.ap.batt_low_mah:
            return "Arm: battery below reserve"
        for name, on in self._fs.items():
            if on:
                return f"Arm: failsafe {name} active"
        if self.monitor.failed:
            return "Arm: motor failure"
        return ""

    def _arm(self, force: bool) -> CommandResult:
        if self.armed:
            return ACCEPTED
        self.refresh_truth()
        if not force:
            why = self.prearm_failure()
            if why:
                return CommandResult(Result.DENIED, why)
        if force and self.monitor.failed and self.plant.landed:
            # a forced arm on the ground is the pilot's word that the motors were checked
            self.monitor = self._new_monitor()
            self.cascade.alloc.set_failed(frozenset())
            self._deficit = False
        self.armed = True
        self._landed_us = self.time_us if self.plant.landed else None
        self._touched_down = False
        self.cascade.reset_to(self.truth)
        self._takeoff = False
        self._event("armed", "Arming motors")
        if self.mode is FlightMode.AUTO:
            self._mission_start_item()
        return ACCEPTED

    def _disarm_cmd(self, force: bool) -> CommandResult:
        if not self.armed:
            return ACCEPTED
        if not force and not self.plant.landed:
            return CommandResult(Result.DENIED, "Disarm: vehicle flying")
        self._disarm("Disarming motors")
        return ACCEPTED

    def _disarm(self, text: str) -> None:
        self.armed = False
        self._takeoff = False
        self._event("disarmed", text)

    # --- modes -----------------------------------------------------------------------------

    def _set_mode(self, mode: FlightMode, start: int | None = None) -> CommandResult:
        try:
            mode = FlightMode(mode)
        except ValueError:
            return CommandResult(Result.UNSUPPORTED, f"Mode {mode!r}: unknown")
        flying = self.armed and not self.plant.landed
        if mode in _MANUAL and flying:
            if self._fs["input"]:
                return CommandResult(Result.DENIED, f"Mode {mode.name}: pilot input lost")
            if self._pilot is None:
                return CommandResult(Result.DENIED, f"Mode {mode.name}: no pilot input")
        if mode is FlightMode.AUTO and not self.mission.items:
            return CommandResult(Result.DENIED, "Mode AUTO: no mission")
        if start is not None:
            self.mission.set_current(start)
        if mode is not self.mode or start is not None:
            self.mode = mode
            self._enter_mode(mode)
            self._event("mode", f"Mode {mode.name}", value=float(mode.value))
        return ACCEPTED

    def _enter_mode(self, mode: FlightMode) -> None:
        c = self.cascade
        t = self.refresh_truth()
        c.reset_xy(t)
        c.reset_z(t)
        c.pos_target = (t.n, t.e)
        c.vel_ff = (0.0, 0.0)
        c.alt_cmd = -t.d
        c.yaw_cmd = t.yaw
        c.set_xy_speed(self.ap.wpnav_speed)
        if mode not in _MANUAL:  # hold here until told otherwise
            c.xy_mode, c.z_mode, c.yaw_mode = XyMode.POSITION, ZMode.ALTITUDE, YawMode.ANGLE
            c.ref_z.vmax_up, c.ref_z.vmax_dn = self.ap.wpnav_speed_up, self.ap.wpnav_speed_dn
        self._takeoff = False
        self._yaw_face_target = False
        self._rtl_phase = 0
        self._land_phase = False
        self._guided_vel_until_us = 0
        self._guided_att_until_us = 0
        if mode is FlightMode.AUTO and self.armed:
            self._mission_start_item()
        if mode is FlightMode.RTL:
            self._rtl_phase = 0

    # --- GUIDED ----------------------------------------------------------------------------

    def _takeoff_cmd(self, alt_m: float) -> CommandResult:
        if self.mode not in (FlightMode.GUIDED, FlightMode.AUTO):
            return CommandResult(Result.FAILED, f"Takeoff: not in mode {self.mode.name}")
        if not self.armed:
            return CommandResult(Result.FAILED, "Takeoff: not armed")
        if not self.plant.landed:
            return CommandResult(Result.FAILED, "Takeoff: already flying")
        if not 0.5 <= alt_m <= self.ap.fence_alt_max:
            return CommandResult(Result.FAILED, f"Takeoff: altitude {alt_m:g} m out of range")
        self._start_takeoff(alt_m)
        return ACCEPTED

    def _start_takeoff(self, alt_m: float) -> None:
        c = self.cascade
        t = self.refresh_truth()
        c.reset_to(t)
        c.xy_mode = XyMode.POSITION
        c.z_mode = ZMode.ALTITUDE
        c.yaw_mode = YawMode.ANGLE
        c.alt_cmd = alt_m - self.home[2]  # up from the origin: home altitude + alt_m
        c.ref_z.vmax_up = self.ap.wpnav_speed_up
        self._takeoff = True

    def _guided_target(self, g: GuidedTarget) -> CommandResult:
        if self.mode is not FlightMode.GUIDED:
            return CommandResult(Result.DENIED, f"Guided: not in GUIDED ({self.mode.name})")
        if not self.armed:
            return CommandResult(Result.DENIED, "Guided: not armed")
        c = self.cascade
        c.xy_mode = XyMode.POSITION
        self._guided_att_until_us = 0
        if g.pos_ned_m is not None:
            n, e, d = g.pos_ned_m
            if -d > self.ap.fence_alt_max * 2 or math.hypot(n, e) > 1e6:
                return CommandResult(Result.DENIED, "Guided: target out of range")
            c.pos_target = (n, e)
            c.vel_ff = (0.0, 0.0)
            c.z_mode = ZMode.ALTITUDE
            c.alt_cmd = -d
            c.ref_z.vmax_up, c.ref_z.vmax_dn = self.ap.wpnav_speed_up, self.ap.wpnav_speed_dn
            self._guided_vel_until_us = 0
            if self.plant.landed and -d > 0.5:
                self._takeoff = True
        elif g.vel_ned_m_s is not None:
            vn, ve, vd = g.vel_ned_m_s
            if max(abs(vn), abs(ve), abs(vd)) > 50.0:
                return CommandResult(Result.DENIED, "Guided: velocity out of range")
            c.pos_target = None
            c.vel_ff = (vn, ve)
            c.z_mode = ZMode.CLIMB
            c.climb_cmd = -vd
            self._guided_vel = (vn, ve, vd)
            self._guided_vel_until_us = self.time_us + int(self.ap.guid_timeout * 1e6)
        if g.yaw_rad is not None:
            c.yaw_mode = YawMode.ANGLE
            c.yaw_cmd = wrap_pi(g.yaw_rad)
            self._yaw_face_target = False
        elif g.yaw_rate_rad_s is not None:
            c.yaw_mode = YawMode.RATE
            c.yaw_rate_cmd = max(
                -self.ap.pilot_y_rate * DEG, min(self.ap.pilot_y_rate * DEG, g.yaw_rate_rad_s)
            )
            self._yaw_face_target = False
        else:
            c.yaw_mode = YawMode.ANGLE
            self._yaw_face_target = g.pos_ned_m is not None
        return ACCEPTED

    def _attitude_target(self, a: AttitudeTarget) -> CommandResult:
        if self.mode is not FlightMode.GUIDED:
            return CommandResult(Result.DENIED, f"Guided: not in GUIDED ({self.mode.name})")
        if not self.armed:
            return CommandResult(Result.DENIED, "Guided: not armed")
        if not (
            isinstance(a.thrust, (int, float))
            and math.isfinite(a.thrust)
            and 0.0 <= a.thrust <= 1.0
        ):
            return CommandResult(Result.DENIED, "Guided: thrust expected 0..1")
        c = self.cascade
        if a.q_body_to_ned is not None:
            q = a.q_body_to_ned
            n = math.sqrt(sum(v * v for v in q)) if all(math.isfinite(v) for v in q) else 0.0
            if n < 1e-6:
                return CommandResult(Result.DENIED, "Guided: bad attitude quaternion")
            roll, pitch, yaw = quat_to_euler(tuple(v / n for v in q))  # type: ignore[arg-type]
            lim = self.ap.angle_max * DEG
            c.roll_cmd = max(-lim, min(lim, roll))
            c.pitch_cmd = max(-lim, min(lim, pitch))
            c.yaw_mode = YawMode.ANGLE
            c.yaw_cmd = yaw
        elif a.rates_frd_rad_s is not None:
            if not all(math.isfinite(v) for v in a.rates_frd_rad_s):
                return CommandResult(Result.DENIED, "Guided: rates not finite")
            c.yaw_mode = YawMode.RATE
            c.yaw_rate_cmd = max(-1.0, min(1.0, a.rates_frd_rad_s[2]))
        c.xy_mode = XyMode.ANGLE
        c.z_mode = ZMode.THROTTLE
        c.throttle_cmd = throttle_to_thrust(a.thrust, self.ap.mot_thst_hover)
        self._guided_att_until_us = self.time_us + int(self.ap.guid_timeout * 1e6)
        self._takeoff = self.plant.landed and a.thrust > 0.5
        return ACCEPTED

    def _set_home(self, cmd: SetHome) -> CommandResult:
        if cmd.pos_ned_m is None:
            t = self.truth
            self.home = (t.n, t.e, 0.0 if self.plant.landed else t.d)
        else:
            if (
                not all(math.isfinite(v) for v in cmd.pos_ned_m)
                or max(abs(v) for v in cmd.pos_ned_m) > 1e6
            ):
                return CommandResult(Result.DENIED, "Home: position out of range")
            self.home = tuple(float(v) for v in cmd.pos_ned_m)  # type: ignore[assignment]
        return ACCEPTED

    # --- missions --------------------------------------------------------------------------

    def _upload(self, cmd: UploadMission) -> CommandResult:
        items = tuple(cmd.items)
        for k, it in enumerate(items, start=1):
            if it.seq != k:
                return CommandResult(Result.DENIED, f"Mission: item {k} has seq {it.seq}")
            if not isinstance(it.command, MissionCommand):
                return CommandResult(
                    Result.UNSUPPORTED, f"Mission: item {k} command {it.command!r} unknown"[:50]
                )
            vals = (*it.pos_ned_m, it.param1, it.param2, it.param3, it.param4)
            if len(it.pos_ned_m) != 3 or not all(
                isinstance(v, (int, float)) and math.isfinite(v) for v in vals
            ):
                return CommandResult(Result.DENIED, f"Mission: item {k} not finite")
            if max(abs(v) for v in it.pos_ned_m) > 1e6:
                return CommandResult(Result.DENIED, f"Mission: item {k} out of range")
        if self.mode is FlightMode.AUTO and self.armed and not self.plant.landed:
            return CommandResult(Result.DENIED, "Mission: cannot replace while flying it")
        self.mission.load(items)
        return ACCEPTED

    def _mission_start_item(self) -> None:
        it = self.mission.current_item()
        if it is None:
            return
        self._event("mission_current", f"Mission: {it.seq} {it.command.name}", value=it.seq)
        self.mission.begin(self, it)

    # --- pilot -----------------------------------------------------------------------------

    def set_pilot(self, pilot: PilotInput | None) -> None:
        """Pilot input arrived (in effect from this tick until the next call); None: it stopped."""
        if pilot is not None:
            self._pilot = pilot
            self._pilot_seen = True
            self._pilot_stopped_us = None
            self._pilot_last_us = self.time_us
            if self._fs["input"]:
                self._fs["input"] = False
                self._event("failsafe_input_cleared", "Pilot input restored")
        elif self._pilot_stopped_us is None and self._pilot is not None:
            self._pilot_stopped_us = self.time_us

    def _sticks(self) -> tuple[float, float, float, float]:
        """roll, pitch, yaw (shaped, -1..1) and throttle (0..1); released: centred, mid throttle."""
        p = self._pilot
        if p is None:
            return (0.0, 0.0, 0.0, 0.5)
        ap = self.ap
        if self._sticks_for[0] is p and self._sticks_for[1] is ap:
            return self._sticks_now  # the same input and parameters as last tick
        sticks = (
            shape_stick(p.roll, ap.pilot_dz, ap.pilot_expo),
            shape_stick(p.pitch, ap.pilot_dz, ap.pilot_expo),
            shape_stick(p.yaw, ap.pilot_dz, ap.pilot_expo),
            p.throttle,
        )
        self._sticks_for, self._sticks_now = (p, ap), sticks
        return sticks

    # --- stepping --------------------------------------------------------------------------

    def step(self) -> None:
        """One physics tick; the autopilot runs first when its tick is due."""
        if self._pending:
            self._apply_pending()
        tick = self.plant.tick
        if tick % self._ticks_att == 0:
            self._autopilot(tick % self._ticks_pos == 0)
        if self._sim["SIM_WIND_TURB"] > 0.0 and tick % _TURB_TICKS == 0:
            self._update_gust()
        self.plant.step_unchecked(self._cmd)
        if self.plant.events:
            self._plant_events()

    def advance(self, n: int, every: tuple[tuple[int, Any], ...] = ()) -> None:
        """n physics ticks, exactly as n `step()` calls (autopilot ticks where due, gusts, events
        with their own times), with the ticks between autopilot ticks in one plant call.

        `every`: (stride, fn) pairs; fn(vehicle) runs after each tick that is a multiple of its
        stride (a run hook's `on_tick`, as the runner would call it there), without leaving."""
        try:
            n = operator.index(n)
        except TypeError:
            raise ValueError(f"{n!r} ticks: expected a whole number >= 0") from None
        if n < 0:
            raise ValueError(f"{n!r} ticks: expected a whole number >= 0")
        plant = self.plant
        step_n = plant.step_n_unchecked
        ta, tp = self._ticks_att, self._ticks_pos
        autopilot = self._autopilot
        turb = self._sim["SIM_WIND_TURB"] > 0.0
        # the next tick at which an `every` function is due (never, without any); one function
        # (a recorder, the usual case) without a generator: this runs at every runner batch
        one = every[0][0] if len(every) == 1 else 0
        if one:
            due = (plant.tick // one + 1) * one
        else:
            due = min((plant.tick // s + 1) * s for s, _ in every) if every else -1
        while n > 0:
            if self._pending:
                self._apply_pending()
                turb = self._sim["SIM_WIND_TURB"] > 0.0
            tick = plant.tick
            phase = tick % ta
            if phase == 0:
                autopilot(tick % tp == 0)
            k = ta - phase
            if turb:
                if tick % _TURB_TICKS == 0:
                    self._update_gust()
                k = min(k, _TURB_TICKS - tick % _TURB_TICKS)
            if k > n:
                k = n
            if tick + k > due >= 0:
                k = due - tick
            step_n(self._cmd, k)
            if plant.events:
                self._plant_events()
            n -= k
            if tick + k == due:
                if one:
                    every[0][1](self)
                    due += one
                    continue
                for stride, fn in every:
                    if due % stride == 0:
                        fn(self)
                due = min((due // s + 1) * s for s, _ in every)

    def _plant_events(self) -> None:
        """The plant's events as vehicle events, at the end of the tick each happened in."""
        dt = self.plant.dt_us
        for e in self.plant.drain_events():
            if e.kind == "touchdown":
                self._landed_us = e.time_us
                self._touched_down = True
                self._event_at(
                    e.time_us, "touchdown", f"Touchdown at {e.value:.2f} m/s", value=e.value
                )
            elif e.kind == "hard_landing":
                self._event_at(
                    e.time_us,
                    "hard_landing",
                    f"Hard landing: {e.value:.2f} m/s",
                    Severity.WARNING,
                    e.value,
                )
            elif e.kind == "crash":  # tipped over at touchdown: stop the motors, disarm
                self._event_at(
                    e.time_us, "crash", "Crash: tipped over", Severity.CRITICAL, e.value
                )
                if self.armed:
                    self._disarm("Disarming: crash")
                self._cmd = self.cascade.stop()
            elif e.kind == "liftoff":  # stamped at the start of its tick
                self._landed_us = None
                self._event_at(e.time_us + dt, "liftoff", "Liftoff")
            elif e.kind == "battery_cutoff":
                self._event_at(
                    e.time_us,
                    "battery_cutoff",
                    "Battery cutoff: motors unpowered",
                    Severity.CRITICAL,
                    e.value,
                )

    def run(self, seconds: float) -> None:
        self.advance(int(round(seconds * self.params.rates.physics_hz)))

    def _autopilot(self, pos_due: bool) -> None:
        t = read_truth(self.plant.x, self.truth)
        now = self.time_us
        self._check_failsafes(now, t)
        c = self.cascade
        if not self.armed:
            c.reset_to(t)
            self._cmd = c.stop()
            return
        w = self.plant.x[X_MOTOR : X_MOTOR + 12]
        self._motors_found_failed(
            *self.monitor.update(self._cmd, w, self._dt_att, not self.plant.landed)
        )
        if not self.hold_setpoints:
            self._run_mode(now, t)
        landed = self.plant.landed
        if landed and not self._wants_to_fly():
            self._idle_on_ground(now, t)
            return
        if landed:
            c.reset_integrators()
        if pos_due:
            c.update_position(t)
        self._cmd = c.update_attitude(t)

    def _autopilot_compiled(self, pos_due: bool) -> None:
        """`_autopilot` with the truth read, the monitor and the cascade compiled
        (sitl.autopilot.kernel); the flight modes, failsafes and events stay here."""
        plant = self.plant
        c = self.cascade
        s = self._ap_s
        fast = self._fast
        ap = self.ap
        if self.home is not self._home_in_s:
            s[fast.S_HOME : fast.S_HOME + 3] = self.home
            self._home_in_s = self.home
        if self._batt_quiet_ap is not ap:
            self._batt_quiet_below = s[fast.S_BATT_QUIET] = self._battery_quiet_charge()
            self._batt_quiet_ap = ap
        landed = plant.landed
        if (
            self._mode is FlightMode.GUIDED
            and self._armed
            and not landed
            and self._pilot_stopped_us is None
            and not self._takeoff
            and not self._guided_vel_until_us
            and not self._guided_att_until_us
            and not self.hold_setpoints
            and not (ap.fs_gcs_enable and self._gcs_last_us is not None)
        ):
            # steady GUIDED flight: the whole tick in one call, unless it finds work for us
            # the compiled plant's state view, made once (the Python core's is a fresh copy)
            xv = self._xview if self._xwork is not None else self._x_view()
            r = fast.STEP(s, xv, fast.OP_STEADY, pos_due, self._yaw_face_target)
            if r < fast.NEEDS_PYTHON:
                self._cmd = self._cmd_view.tolist()
                return
            r -= fast.NEEDS_PYTHON  # OP_PRE's part is done: go on from there
            now = plant.tick * plant.dt_us
        else:
            now = plant.tick * plant.dt_us
            if self._pilot_stopped_us is not None:
                self._check_input_failsafe(now)
            r = fast.STEP(s, self._x_view(), fast.OP_PRE, self.armed, not landed)
        armed = self.armed
        t = self.truth
        charge = s.item(fast.S_CHARGE)
        if not self._failsafes_quiet(r >= fast.FENCE_OUT, charge, armed and not landed):
            self._check_other_failsafes(now, t, charge)
            s[fast.S_FENCE_FS] = 1.0 if self._fs["fence"] else 0.0
        if not self.armed:
            c.reset_to(t)
            self._cmd = c.stop()
            return
        if r & 255:
            self._motors_found_failed(*self.monitor.take_new())
        if not self.hold_setpoints:
            self._run_mode(now, t)
        landed = plant.landed
        if landed and not self._wants_to_fly():
            self._idle_on_ground(now, t)
            return
        fast.STEP(s, _NO_X, fast.OP_POST, pos_due, landed)
        self._cmd = self._cmd_view.tolist()

    def _failsafes_quiet(self, fence_out: bool, charge_ah: float, flying: bool) -> bool:
        """True when `_check_other_failsafes` would do nothing this tick (so it is skipped):
        no ground-station timeout armed, the charge used too small for either battery threshold
        (with a margin far above rounding), the fence test unchanged."""
        ap = self.ap
        if ap.fs_gcs_enable and self._gcs_last_us is not None:
            return False
        if self._batt_quiet_ap is not ap:
            self._batt_quiet_below = self._battery_quiet_charge()
            self._batt_quiet_ap = ap
        if not charge_ah < self._batt_quiet_below:
            return False
        if ap.fence_enable:
            on = self._fs["fence"]
            if (fence_out and not on and flying) or (not fence_out and on):
                return False
        return True

    def _battery_quiet_charge(self) -> float:
        """The charge used (Ah) below which neither battery threshold can be reached."""
        ap = self.ap
        b = self.params.battery
        on = [v for v in (ap.batt_crt_mah, ap.batt_low_mah) if v > 0.0]
        if not on:
            return math.inf
        m = max(on)
        if b.unlimited:
            return math.inf if b.capacity_ah * 1000.0 > m else -math.inf
        full = b.capacity_ah * b.initial_soc
        return full - m / 1000.0 - 1e-9 * max(1.0, abs(full))

    def _x_view(self) -> Any:
        """The plant state as a float64 array: a view of the compiled plant's work array, or a
        copy of the reference plant's list."""
        work = getattr(self.plant._core, "work", None)
        if work is None:
            return np.array(self.plant.x)
        if work is not self._xwork:
            from .dynamics import N_STATE
            from .kernel_numba import W_X

            self._xwork = work
            self._xview = work[W_X : W_X + N_STATE]
        return self._xview

    def _motors_found_failed(self, rotors: Iterable[int], recovered: Iterable[int] = ()) -> None:
        """The monitor found these rotors (0-based) failed, and those healthy again: the
        allocator flies with the ones it trusts. When those cannot hover with zero moments
        (the allocator's `deficit`), the vehicle says so once and lands (LAND, as ArduCopter's
        failsafes do: the pilot may take another mode)."""
        rotors, recovered = list(rotors), list(recovered)
        if not rotors and not recovered:
            return
        alloc = self.cascade.alloc
        alloc.set_failed(frozenset(self.monitor.failed))
        for i in rotors:
            self._event(
                "motor_failure_detected",
                f"Motor {i + 1} failure detected",
                Severity.CRITICAL,
                i + 1,
            )
        for i in recovered:
            self._event("motor_recovered", f"Motor {i + 1} recovered", Severity.NOTICE, i + 1)
        if alloc.deficit and not self._deficit:
            self._event(
                "thrust_deficit", "Thrust deficit: descending", Severity.CRITICAL, alloc.hover_util
            )
            if self.armed and not self.plant.landed:
                self._failsafe_action(3, "thrust deficit")
        self._deficit = alloc.deficit

    def _idle_on_ground(self, now: int, t: Any) -> None:
        """Armed on the ground with nothing asking to fly: spin at MOT_SPIN_ARM, and disarm after
        DISARM_DELAY (after a touchdown) or the idle delay."""
        self.cascade.reset_to(t)
        self._cmd = self.cascade.idle(self.ap.mot_spin_arm)
        delay = self.ap.disarm_delay if self._touched_down else self.ap.disarm_idle
        if self._landed_us is not None and now - self._landed_us >= delay * 1e6:
            self._disarm("Disarming: landed")
            if self.mode is FlightMode.AUTO:
                self.mission.finished = True

    def _wants_to_fly(self) -> bool:
        """On the ground: does the current mode ask to leave it?"""
        m = self.mode
        c = self.cascade
        if m in (FlightMode.LAND, FlightMode.RTL):
            return False
        if m is FlightMode.STABILIZE:
            return self._pilot is not None and self._pilot.throttle > 0.05
        if m in (FlightMode.ALT_HOLD, FlightMode.LOITER):
            return c.climb_cmd > 0.0
        if m is FlightMode.GUIDED and c.z_mode is ZMode.THROTTLE:
            return self._takeoff
        return self._takeoff and not self._land_phase

    def _run_mode(self, now: int, t: Truth) -> None:
        """Write the cascade's setpoints for the current mode."""
        c = self.cascade
        ap = self.ap
        m = self.mode
        if m in _MANUAL:
            roll, pitch, yaw, thr = self._sticks()
            c.yaw_mode = YawMode.RATE
            c.yaw_rate_cmd = yaw * ap.pilot_y_rate * DEG
            if m is FlightMode.LOITER:
                c.xy_mode = XyMode.POSITION
                c.pos_target = None
                cy, sy = math.cos(t.yaw), math.sin(t.yaw)
                fwd, right = -pitch * ap.loit_speed, roll * ap.loit_speed
                c.vel_ff = (fwd * cy - right * sy, fwd * sy + right * cy)
                c.set_xy_speed(ap.loit_speed)
            else:
                c.xy_mode = XyMode.ANGLE
                c.roll_cmd = roll * ap.angle_max * DEG
                c.pitch_cmd = pitch * ap.angle_max * DEG
            if m is FlightMode.STABILIZE:
                c.z_mode = ZMode.THROTTLE
                c.throttle_cmd = throttle_to_thrust(thr, ap.mot_thst_hover)
            else:
                if c.z_mode is not ZMode.CLIMB:
                    c.reset_z(t)
                c.z_mode = ZMode.CLIMB
                c.climb_cmd = throttle_to_climb(
                    thr, ap.pilot_thr_dz, ap.pilot_speed_up, ap.pilot_speed_dn
                )
            return
        if m is FlightMode.GUIDED:
            if self._guided_vel_until_us and now >= self._guided_vel_until_us:
                c.vel_ff = (0.0, 0.0)  # the velocity target timed out: hold
                c.climb_cmd = 0.0
                self._guided_vel_until_us = 0
            if self._guided_att_until_us and now >= self._guided_att_until_us:
                self._guided_att_until_us = 0
                c.reset_xy(t)
                c.reset_z(t)
                c.xy_mode, c.z_mode, c.yaw_mode = XyMode.POSITION, ZMode.ALTITUDE, YawMode.ANGLE
                c.pos_target, c.alt_cmd, c.yaw_cmd = (t.n, t.e), -t.d, t.yaw
            if c.z_mode is not ZMode.THROTTLE:
                c.xy_mode = XyMode.POSITION
            if self._takeoff and abs(-t.d - c.alt_cmd) < 0.5 and not self.plant.landed:
                self._takeoff = False
            self._face_target(t)
            return
        if m is FlightMode.AUTO:
            if self.mission.update(self, now, t):
                self._mission_start_item()
            self._face_target(t)
            return
        if m is FlightMode.RTL:
            self.rtl_update(t)
            return
        if m is FlightMode.LAND:
            self.land_update(t)

    def _face_target(self, t: Truth) -> None:
        if self._yaw_face_target:
            c = self.cascade
            tgt = c.pos_target
            if tgt is not None:
                dn, de = tgt[0] - t.n, tgt[1] - t.e
                if math.hypot(dn, de) > 2.0 * self.ap.wpnav_radius:
                    c.yaw_cmd = math.atan2(de, dn)

    # Navigation primitives (the mission executor and RTL use these) ---------------------

    def goto(self, n: float, e: float, alt_m: float, face: bool = True) -> None:
        c = self.cascade
        c.xy_mode, c.z_mode, c.yaw_mode = XyMode.POSITION, ZMode.ALTITUDE, YawMode.ANGLE
        c.pos_target = (n, e)
        c.vel_ff = (0.0, 0.0)
        c.alt_cmd = alt_m
        c.ref_z.vmax_up, c.ref_z.vmax_dn = self.ap.wpnav_speed_up, self.ap.wpnav_speed_dn
        self._yaw_face_target = face
        self._land_phase = False

    def arrived(self, n: float, e: float, alt_m: float, radius_m: float) -> bool:
        t = self.truth
        return math.hypot(t.n - n, t.e - e) <= radius_m and abs(-t.d - alt_m) <= max(
            0.5, 0.25 * radius_m
        )

    def land_update(self, t: Truth) -> None:
        """Descend at LAND_SPEED_HIGH, then LAND_SPEED below LAND_ALT_LOW, holding position."""
        c = self.cascade
        ap = self.ap
        if not self._land_phase:
            self._land_phase = True
            c.reset_z(t)
            c.xy_mode = XyMode.POSITION
            if c.pos_target is None:
                c.pos_target = (t.n, t.e)
            c.vel_ff = (0.0, 0.0)
            c.yaw_mode = YawMode.ANGLE
            self._yaw_face_target = False
            self._takeoff = False
        c.z_mode = ZMode.CLIMB
        height = -t.d - (-self.home[2])
        c.climb_cmd = -(ap.land_speed if height < ap.land_alt_low else ap.land_speed_high)
        c.ref_z.vmax_dn = max(ap.land_speed_high, ap.land_speed)

    def rtl_update(self, t: Truth) -> None:
        """Climb to RTL_ALT (or stay higher), fly home, land."""
        ap = self.ap
        hn, he, hd = self.home
        if self._rtl_phase == 0:
            alt = max(ap.rtl_alt + (-hd), -t.d)
            if self.cascade.z_mode is not ZMode.ALTITUDE or self.cascade.alt_cmd != alt:
                self.goto(t.n, t.e, alt, face=False)
                self._rtl_alt = alt
            if abs(-t.d - self._rtl_alt) < 0.5:
                self._rtl_phase = 1
                self.goto(hn, he, self._rtl_alt)
        elif self._rtl_phase == 1:
            if self.arrived(hn, he, self._rtl_alt, ap.wpnav_radius):
                self._rtl_phase = 2
        else:
            self.land_update(t)

    # --- failsafes -------------------------------------------------------------------------

    def _remaining_mah(self, charge_ah: float | None = None) -> float:
        b = self.params.battery
        if b.unlimited:
            return b.capacity_ah * 1000.0
        if charge_ah is None:
            charge_ah = self.plant.x[25]
        return (b.capacity_ah * b.initial_soc - charge_ah) * 1000.0

    def _check_failsafes(self, now: int, t: Truth) -> None:
        self._check_input_failsafe(now)
        self._check_other_failsafes(now, t, self.plant.x[25])

    def _check_input_failsafe(self, now: int) -> None:
        """Pilot input lost (the only failsafe that can disarm: on the ground in a manual mode)."""
        if self._pilot_stopped_us is None:
            return
        ap = self.ap
        lost = self._pilot_seen and now - self._pilot_last_us >= ap.rc_override_time * 1e6
        if lost:
            self._pilot = None  # the sticks are released
        if lost and not self._fs["input"]:
            flying = self.armed and not self.plant.landed
            self._fs["input"] = True
            self._event("failsafe_input", "Failsafe: pilot input lost", Severity.CRITICAL)
            if self.mode in _MANUAL:
                if flying and ap.fs_thr_enable:
                    self._failsafe_action(ap.fs_thr_enable, "input")
                elif self.armed and self.plant.landed:
                    self._disarm("Disarming: pilot input lost")

    def _check_other_failsafes(self, now: int, t: Truth, charge_ah: float) -> None:
        """Ground-station heartbeat, battery, geofence (`charge_ah`: the charge used so far)."""
        ap = self.ap
        flying = self.armed and not self.plant.landed
        # ground station heartbeat
        if ap.fs_gcs_enable and self._gcs_last_us is not None:
            gone = now - self._gcs_last_us >= ap.fs_gcs_timeout * 1e6
            if gone and not self._fs["gcs"]:
                self._fs["gcs"] = True
                self._event("failsafe_gcs", "Failsafe: GCS heartbeat lost", Severity.CRITICAL)
                if flying:
                    self._failsafe_action(ap.fs_gcs_enable, "gcs")
            elif not gone and self._fs["gcs"]:
                self._fs["gcs"] = False
                self._event("failsafe_gcs_cleared", "GCS heartbeat restored")
        # battery (latched, as ArduCopter's)
        rem = self._remaining_mah(charge_ah)
        if ap.batt_crt_mah > 0.0 and rem <= ap.batt_crt_mah and not self._fs["battery_critical"]:
            self._fs["battery_critical"] = True
            self._event("failsafe_battery", "Failsafe: battery critical", Severity.CRITICAL, rem)
            if flying:
                self._failsafe_action(
                    {1: 3, 2: 1}.get(ap.batt_fs_crt_act, ap.batt_fs_crt_act), "battery"
                )
        elif ap.batt_low_mah > 0.0 and rem <= ap.batt_low_mah and not self._fs["battery_low"]:
            self._fs["battery_low"] = True
            self._event("failsafe_battery", "Failsafe: battery low", Severity.WARNING, rem)
            if flying:
                self._failsafe_action(
                    {1: 3, 2: 1}.get(ap.batt_fs_low_act, ap.batt_fs_low_act), "battery"
                )
        # geofence
        if ap.fence_enable:
            hn, he, hd = self.home
            out = (-(t.d - hd) > ap.fence_alt_max) or math.hypot(
                t.n - hn, t.e - he
            ) > ap.fence_radius
            if out and not self._fs["fence"] and flying:
                self._fs["fence"] = True
                self._event("failsafe_fence", "Fence breached", Severity.CRITICAL)
                if ap.fence_action:
                    self._failsafe_action(ap.fence_action, "fence")
            elif not out and self._fs["fence"]:
                self._fs["fence"] = False
                self._event("failsafe_fence_cleared", "Fence breach cleared")

    def _failsafe_action(self, action: int, why: str) -> None:
        """action: 1 RTL, 3 LAND (ArduCopter's FS_THR_ENABLE numbers)."""
        target = FlightMode.RTL if action == 1 else FlightMode.LAND
        if self.mode in (target, FlightMode.LAND):
            return
        self.mode = target
        self._enter_mode(target)
        self._event(
            "mode", f"Mode {target.name} ({why} failsafe)", Severity.WARNING, float(target.value)
        )

    # --- simulation inputs -----------------------------------------------------------------

    # Rotor failures: one per-rotor state (the plant's), written four ways (the scenario API's
    # `set_failures`, SIM_MOT_FAIL, SIM_ENGINE_FAIL / SIM_ENGINE_MUL, MAV_CMD_INJECT_FAILURE as
    # `InjectMotorFailure`); each write replaces the state of the rotors it names, so the last
    # write wins, and SIM_MOT_FAIL / SIM_ENGINE_FAIL read back what the state is now.

    def set_failures(self, failures: tuple[RotorFailure, ...] | list[RotorFailure]) -> None:
        """Rotor failures in the plant (12, paper order; the autopilot is not told)."""
        self.plant.set_failures(failures)
        self._sync_failures()

    def _sync_failures(self) -> None:
        """SIM_MOT_FAIL and SIM_ENGINE_FAIL as the rotors are now: the paper rotors stopped, the
        ArduPilot motors whose command is scaled."""
        f = self.plant.failures
        self._sim["SIM_MOT_FAIL"] = float(
            sum(1 << i for i in range(12) if f[i].kind is FailureKind.STOPPED)
        )
        self._sim["SIM_ENGINE_FAIL"] = float(
            sum(
                1 << (ARDUPILOT_MOTOR_OF_ROTOR[i] - 1)
                for i in range(12)
                if f[i].kind is FailureKind.COMMAND_SCALE
            )
        )

    def _set_failure_param(self, name: str, value: float) -> None:
        """SIM_MOT_FAIL / SIM_ENGINE_FAIL / SIM_ENGINE_MUL (checked), applied now: a set bit
        gives that rotor the parameter's failure, a clear bit heals a rotor that had it (other
        failures stay); SIM_ENGINE_MUL sets the factor of the motors SIM_ENGINE_FAIL scales."""
        old = self.plant.failures
        if name == "SIM_ENGINE_MUL":
            self._sim[name] = value
            fails = tuple(
                RotorFailure(FailureKind.COMMAND_SCALE, value)
                if f.kind is FailureKind.COMMAND_SCALE
                else f
                for f in old
            )
        else:
            mask = int(value)
            if name == "SIM_MOT_FAIL":
                kind, new, bits = FailureKind.STOPPED, RotorFailure(FailureKind.STOPPED), range(12)
            else:
                kind = FailureKind.COMMAND_SCALE
                new = RotorFailure(kind, self._sim["SIM_ENGINE_MUL"])
                bits = (m - 1 for m in ARDUPILOT_MOTOR_OF_ROTOR)  # type: ignore[assignment]
            fails = tuple(
                new if mask >> bit & 1 else (HEALTHY if f.kind is kind else f)
                for bit, f in zip(bits, old, strict=True)
            )
        self.set_failures(fails)

    def _inject_failure(self, cmd: InjectMotorFailure) -> CommandResult:
        new = {
            MotorFailureType.OK: HEALTHY,
            MotorFailureType.OFF: RotorFailure(FailureKind.STOPPED),
            MotorFailureType.STUCK: RotorFailure(FailureKind.STUCK),
            MotorFailureType.SLOW: RotorFailure(FailureKind.THRUST_LOSS, SLOW_THRUST_LOSS),
        }[cmd.failure]
        fails = list(self.plant.failures)
        for r in cmd.rotors:
            fails[r - 1] = new
        self.set_failures(fails)
        what = {
            MotorFailureType.OK: "healthy",
            MotorFailureType.OFF: "off",
            MotorFailureType.STUCK: "stuck",
            MotorFailureType.SLOW: f"thrust -{SLOW_THRUST_LOSS:.0%}",
        }[cmd.failure]
        rotors = sorted(set(cmd.rotors))
        who = "all rotors" if len(rotors) == 12 else "rotor " + ",".join(map(str, rotors))
        self._event("fault_motor", f"Fault: {who} {what}", Severity.WARNING, len(rotors))
        return ACCEPTED

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        """Mean wind in NED (m/s, the direction the air moves to); turbulence adds to it."""
        self._mean_wind = (float(wind_ned_m_s[0]), float(wind_ned_m_s[1]), float(wind_ned_m_s[2]))
        self._mean_wind_changed()

    def _mean_wind_changed(self) -> None:
        """The gusts' axes follow the mean wind (u along its horizontal direction, north when
        there is none); the plant gets the new total wind."""
        n, e = self._mean_wind[0], self._mean_wind[1]
        horiz = math.hypot(n, e)
        self._wind_axes = (n / horiz, e / horiz) if horiz > 1e-9 else (1.0, 0.0)
        self._push_wind()

    def _push_wind(self) -> None:
        g = self._gust
        m = self._mean_wind
        self.plant.set_wind((m[0] + g[0], m[1] + g[1], m[2] + g[2]))

    def _update_gust(self) -> None:
        """One update of the Dryden turbulence (sitl.turbulence; SIM_WIND_TURB is W20, the 20 ft
        wind in m/s), every _TURB_TICKS physics ticks: scales from the height of the CG above
        the ground (-down, held at 10 ft at least), V = max(|airspeed|, |mean wind|, 1 m/s)
        with the airspeed taken against the mean wind (not the gust, which would feed back on
        itself), both from the truth the autopilot read at its last tick. The gust (u along the
        horizontal mean wind, v to its right, w down) goes to the plant in NED."""
        t = self.truth
        m = self._mean_wind
        an, ae, ad = t.vn - m[0], t.ve - m[1], t.vd - m[2]
        air = math.sqrt(an * an + ae * ae + ad * ad)
        # the 1 m/s floor is the model's (sitl.turbulence.V_MIN_M_S)
        speed = max(air, math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]))
        u, v, w = self._turb.step(-t.d, speed, self._sim["SIM_WIND_TURB"])
        cn, ce = self._wind_axes
        g = self._gust
        g[0] = cn * u - ce * v
        g[1] = ce * u + cn * v
        g[2] = w
        self._push_wind()

    # --- parameters ------------------------------------------------------------------------

    def param_table(self) -> list[ParamInfo]:
        ap = self._pending_ap()
        infos = autopilot_param_infos(ap)
        for name, is_int, lo, hi, desc in SIM_PARAMS:
            infos.append(
                ParamInfo(name, self._pending.get(name, self._sim[name]), is_int, lo, hi, desc)
            )
        return infos

    def _pending_ap(self) -> AutopilotParams:
        changes = {k.lower(): v for k, v in self._pending.items() if not k.startswith("SIM_")}
        if not changes:
            return self.ap
        return self._replace_ap(changes)

    def _replace_ap(self, changes: dict[str, float]) -> AutopilotParams:
        kinds = {name: is_int for name, is_int, _, _ in numeric_fields(self.ap)}
        conv: dict[str, Any] = {
            k: (int(round(v)) if kinds[k] else float(v)) for k, v in changes.items()
        }
        return dataclasses.replace(self.ap, **conv)

    def get_param(self, name: str) -> float | None:
        if name in self._pending:
            return self._pending[name]
        if name in self._sim:
            return self._sim[name]
        low = name.lower()
        if (
            name == name.upper()
            and hasattr(self.ap, low)
            and isinstance(getattr(self.ap, low), (int, float))
            and low != "gain_set"
        ):
            return float(getattr(self.ap, low))
        return None

    def _set_param(self, name: str, value: float) -> CommandResult:
        limits = {n.upper(): (is_int, lo, hi) for n, is_int, lo, hi in numeric_fields(self.ap)}
        for n, is_int, lo, hi, _ in SIM_PARAMS:
            limits[n] = (is_int, lo, hi)
        if not isinstance(name, str) or name not in limits:
            return CommandResult(Result.UNSUPPORTED, f"unknown parameter {name}"[:50])
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            return CommandResult(Result.DENIED, f"{name}: not a finite number")
        is_int, lo, hi = limits[name]
        if not lo <= value <= hi:
            return CommandResult(Result.DENIED, f"{name} {value:g}: expected {lo:g}..{hi:g}"[:50])
        if is_int and value != int(value):
            return CommandResult(Result.DENIED, f"{name} {value:g}: expected an integer")
        if name in ("SIM_MOT_FAIL", "SIM_ENGINE_FAIL", "SIM_ENGINE_MUL"):
            # now, not at the next tick: the writes to the rotors' one state keep their order
            self._set_failure_param(name, float(value))
            return ACCEPTED
        self._pending[name] = float(value)
        return ACCEPTED

    def _apply_pending(self) -> None:
        pending, self._pending = self._pending, {}
        sim_changed = False
        soc = pending.get("SIM_BATT_SOC")
        for k in [k for k in pending if k.startswith("SIM_")]:
            self._sim[k] = pending.pop(k)
            sim_changed = True
        if soc is not None and soc >= 0.0:
            b = self.params.battery
            if b.unlimited:
                self._event("fault_battery", "SIM_BATT_SOC: unlimited battery", Severity.WARNING)
            else:
                self.plant.set_charge_used((b.initial_soc - soc / 100.0) * b.capacity_ah)
                self._event(
                    "fault_battery", f"SIM_BATT_SOC: battery at {soc:g} %", Severity.WARNING, soc
                )
        if pending:
            self.ap = self._replace_ap({k.lower(): v for k, v in pending.items()})
            self.cascade.configure(self.ap)
            self._ap_digest = repr(self.ap).encode()
            self._ap_crc = zlib.crc32(self._ap_digest)
            self.monitor.err_frac, self.monitor.hold_s = self.ap.mot_fail_err, self.ap.mot_fail_time
        if sim_changed:
            spd, frm = self._sim["SIM_WIND_SPD"], self._sim["SIM_WIND_DIR"] * DEG
            self._mean_wind = (-spd * math.cos(frm), -spd * math.sin(frm), 0.0)
            if self._sim["SIM_WIND_TURB"] == 0.0:
                self._gust = [0.0, 0.0, 0.0]
                self._turb.stop()
            self._mean_wind_changed()

    # --- outputs ---------------------------------------------------------------------------

    def drain_events(self) -> list[VehicleEvent]:
        out, self._events = self._events, []
        return out

    def notify(self, kind: str, text: str, severity: Severity = Severity.INFO) -> None:
        """Report something from outside the vehicle (the recorder's disk trouble) as an event,
        which the bridge sends as STATUSTEXT and the log records."""
        self._event(kind, text, severity)

    def _event(
        self, kind: str, text: str, severity: Severity = Severity.INFO, value: float = 0.0
    ) -> None:
        self._events.append(VehicleEvent(self.time_us, kind, text[:50], severity, float(value)))

    def _event_at(
        self,
        time_us: int,
        kind: str,
        text: str,
        severity: Severity = Severity.INFO,
        value: float = 0.0,
    ) -> None:
        self._events.append(VehicleEvent(time_us, kind, text[:50], severity, float(value)))

    def active_failsafe(self) -> str:
        for name, on in self._fs.items():
            if on:
                return name
        return ""

    @property
    def motor_cmd_rad_s(self) -> list[float]:
        """The 12 ESC speed commands in effect, paper order (the list itself: do not modify it)."""
        return self._cmd

    def telemetry(self) -> VehicleTelemetry:
        home = self.params.home
        hn, he, hd = self.home
        lat = home.lat_deg + math.degrees(hn / _EARTH_R)
        lon = home.lon_deg + math.degrees(he / (_EARTH_R * math.cos(math.radians(home.lat_deg))))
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
            home_alt_m=home.alt_m - hd,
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
                if self._fs["battery_critical"]
                else BatteryState.LOW
                if self._fs["battery_low"]
                else BatteryState.OK
            ),
        )

    def state_digest(self) -> bytes:
        """blake2b (16 bytes) of the full state: plant, ESCs, autopilot, timers, mode, mission."""
        vals: list[float] = list(self.plant.x)
        vals += self.plant.esc.state()
        vals += (float(self.plant.tick), float(self.plant.landed), self.plant.bus_current_a)
        vals += self.cascade.state()
        vals += self.monitor.state()
        vals += self._control_values()
        n = len(vals)
        packer = _PACKERS.get(n)
        if packer is None:
            packer = _PACKERS[n] = struct.Struct(f"<{n}d")
        h = hashlib.blake2b(packer.pack(*vals), digest_size=16)
        h.update(self._ap_digest)
        h.update(repr(sorted(self._pending.items())).encode())
        return h.digest()

    def control_digest(self) -> int:
        """CRC-32 of the state beyond the plant's (which `Plant.digest` folds in every tick):
        the autopilot's loops, filters, setpoints and failure monitor, the mode, phases and
        timers, failsafes, wind and gusts, the pilot input, the mission, the tunables and the
        inputs waiting. With the compiled autopilot its whole state array is read as it lies
        (~0.3 us), so the value depends on the autopilot in use (`self.autopilot`), not only on
        the state: compare it between runs of the same one (rerun does)."""
        s = self._ap_s  # the compiled autopilot's state array
        if s is not None:
            crc = zlib.crc32(s)
        else:
            loops = (*self.cascade.state(), *self.monitor.state())
            crc = zlib.crc32(struct.pack(f"<{len(loops)}d", *loops))
        vals = self._control_values()
        n = len(vals)
        packer = _PACKERS.get(n)
        if packer is None:
            packer = _PACKERS[n] = struct.Struct(f"<{n}d")
        crc = zlib.crc32(packer.pack(*vals), crc) ^ self._ap_crc  # the tunables' CRC, kept
        if self._pending:
            crc = zlib.crc32(repr(sorted(self._pending.items())).encode(), crc)
        return crc

    def _control_values(self) -> tuple[float, ...]:
        """The vehicle's own state (not the plant's nor the autopilot cascade's) as numbers that
        pack as doubles (bools and ints among them: struct's "d" takes them as float() would)."""
        p = self._pilot
        landed_us, stopped_us, gcs_us = self._landed_us, self._pilot_stopped_us, self._gcs_last_us
        return (
            self._mode.value,
            self._armed,
            self._takeoff,
            self._rtl_phase,
            self._land_phase,
            landed_us if landed_us is not None else -1,
            self._touched_down,
            self._rtl_alt,
            self._yaw_face_target,
            self._pilot_seen,
            stopped_us if stopped_us is not None else -1,
            self._pilot_last_us,
            self._guided_vel_until_us,
            self._guided_att_until_us,
            gcs_us if gcs_us is not None else -1,
            *self.home,
            *self._fs.values(),
            *self._gust,
            *self._mean_wind,
            *self._turb.state(),
            *self._sim.values(),
            *((p.roll, p.pitch, p.yaw, p.throttle) if p is not None else _NAN4),
            *self.mission.state(),
        )


def euler_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """q_body_to_ned from ZYX Euler angles (a convenience for attitude targets)."""
    return euler_to_quat(roll, pitch, yaw)


__all__ = ["ACCEPTED", "LandedState", "SystemStatus", "Vehicle", "VehicleTelemetry"]
