"""Typed inputs to the vehicle and its answers: the contract between `sitl.Vehicle` and the world.

Everything the MAVLink bridge, the scenario API or a log re-simulation hands to the vehicle is
one of the frozen records below, applied at a tick. Nothing here knows MAVLink: the bridge turns
messages into these records (after validating every field) and the vehicle's answers
(`CommandResult`) back into COMMAND_ACK / STATUSTEXT. Frames and units are in the names.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field


class FlightMode(enum.IntEnum):
    """Flight modes with ArduCopter's custom_mode numbers."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9


class Result(enum.Enum):
    """How the vehicle answered a command (maps 1:1 onto MAV_RESULT)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


@dataclass(frozen=True, slots=True)
class CommandResult:
    result: Result
    reason: str = ""  # for a refusal: the text a STATUSTEXT carries, e.g. "Arm: throttle not low"

    @property
    def ok(self) -> bool:
        return self.result is Result.ACCEPTED


ACCEPTED = CommandResult(Result.ACCEPTED)


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{name} = {v!r}: expected a finite number")


@dataclass(frozen=True, slots=True)
class PilotInput:
    """Sticks, as a pilot holds them. roll, pitch, yaw in -1..1, throttle 0..1.

    Signs: roll +1 = right, pitch +1 = nose up (stick back), yaw +1 = nose right; throttle 0.5 is
    mid stick (hover in STABILIZE, hold altitude in ALT_HOLD). Dead band and expo are the
    autopilot's business, not this record's.
    """

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.0

    def __post_init__(self) -> None:
        _finite("pilot input", self.roll, self.pitch, self.yaw, self.throttle)
        for name, v, lo in (
            ("roll", self.roll, -1.0),
            ("pitch", self.pitch, -1.0),
            ("yaw", self.yaw, -1.0),
            ("throttle", self.throttle, 0.0),
        ):
            if not lo <= v <= 1.0:
                raise ValueError(f"pilot {name} = {v!r}: expected {lo:g}..1")


# --- commands ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Arm:
    force: bool = False


@dataclass(frozen=True, slots=True)
class Disarm:
    force: bool = False


@dataclass(frozen=True, slots=True)
class SetMode:
    mode: FlightMode


@dataclass(frozen=True, slots=True)
class Takeoff:
    """Climb to `alt_m` above home (GUIDED, armed, on the ground)."""

    alt_m: float

    def __post_init__(self) -> None:
        _finite("takeoff altitude", self.alt_m)


@dataclass(frozen=True, slots=True)
class GuidedTarget:
    """A GUIDED setpoint in local NED about home. None = that part is not commanded.

    With a position, the vehicle flies there; with only a velocity, it flies that velocity until
    the target times out (ArduCopter: 3 s); yaw_rad is the heading to hold (None with no yaw
    rate: the nose turns towards the target), yaw_rate_rad_s a turn rate.
    """

    pos_ned_m: tuple[float, float, float] | None = None
    vel_ned_m_s: tuple[float, float, float] | None = None
    accel_ned_m_s2: tuple[float, float, float] | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("pos_ned_m", "vel_ned_m_s", "accel_ned_m_s2"):
            v = getattr(self, name)
            if v is not None:
                _finite(name, *v)
        for name in ("yaw_rad", "yaw_rate_rad_s"):
            v = getattr(self, name)
            if v is not None:
                _finite(name, v)


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """GUIDED attitude setpoint: a quaternion (w first, body to NED) or body rates, with thrust 0..1."""

    q_body_to_ned: tuple[float, float, float, float] | None
    rates_frd_rad_s: tuple[float, float, float] | None
    thrust: float


@dataclass(frozen=True, slots=True)
class Land:
    pass


@dataclass(frozen=True, slots=True)
class ReturnToLaunch:
    pass


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    speed_m_s: float  # horizontal speed for GUIDED / AUTO / RTL legs

    def __post_init__(self) -> None:
        _finite("speed", self.speed_m_s)


@dataclass(frozen=True, slots=True)
class SetHome:
    """New home: a position in local NED (m) about the current origin, or the current position."""

    pos_ned_m: tuple[float, float, float] | None = None


class MissionCommand(enum.IntEnum):
    """Mission item commands the executor understands (MAV_CMD numbers)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item, positions already in local NED about home (the bridge converts).

    param1..4 as MAV_CMD defines them for `command` (NAV_WAYPOINT: hold s, acceptance radius m;
    NAV_LOITER_TIME: seconds; DO_CHANGE_SPEED: param2 speed m/s). `seq` is 1..N (0 is home).
    `here`: NAV_LAND where the vehicle is when the item begins (MAVLink: latitude and longitude 0);
    the horizontal part of `pos_ned_m` is then ignored. Without it a NAV_LAND at (0, 0) lands at home.
    """

    seq: int
    command: MissionCommand
    pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    autocontinue: bool = True
    here: bool = False


@dataclass(frozen=True, slots=True)
class UploadMission:
    items: tuple[MissionItem, ...]


@dataclass(frozen=True, slots=True)
class ClearMission:
    pass


@dataclass(frozen=True, slots=True)
class StartMission:
    first: int = 1


@dataclass(frozen=True, slots=True)
class SetMissionCurrent:
    seq: int


@dataclass(frozen=True, slots=True)
class SetParam:
    name: str
    value: float


class MotorFailureType(enum.IntEnum):
    """The rotor failures a client can inject (MAVLink FAILURE_TYPE numbers, the param2 of
    MAV_CMD_INJECT_FAILURE): OK clears, OFF stops the rotor (no drive: it spins down), STUCK holds
    it at the speed it has, SLOW is a thrust loss of `SLOW_THRUST_LOSS`."""

    OK = 0
    OFF = 1
    STUCK = 2
    SLOW = 5


#: the thrust a SLOW rotor loses (fraction): a damaged propeller that still turns [E]
SLOW_THRUST_LOSS = 0.5


@dataclass(frozen=True, slots=True)
class InjectMotorFailure:
    """A rotor failure from outside (MAV_CMD_INJECT_FAILURE, FAILURE_UNIT_SYSTEM_MOTOR), in the
    plant only (the autopilot is not told). `rotors`: paper numbers 1..12 (the bridge maps
    ArduPilot's motor numbers); it replaces whatever failure those rotors had."""

    failure: MotorFailureType
    rotors: tuple[int, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.failure, MotorFailureType):
            raise ValueError(f"failure {self.failure!r}: expected a MotorFailureType")
        if not self.rotors or not all(type(r) is int and 1 <= r <= 12 for r in self.rotors):
            raise ValueError(f"rotors {self.rotors!r}: expected paper rotor numbers 1..12")


@dataclass(frozen=True, slots=True)
class StartHover:
    """Put the vehicle in trimmed hover at `alt_m` above home, armed, in `mode`
    (`Vehicle.start_hover`): a scenario's start (the campaigns' cases), as a typed input so that
    a log of it re-simulates (`rerun`). Not a MAVLink command."""

    alt_m: float
    mode: FlightMode = FlightMode.GUIDED

    def __post_init__(self) -> None:
        if not (isinstance(self.alt_m, (int, float)) and 0.0 < self.alt_m <= 10_000.0):
            raise ValueError(f"hover altitude {self.alt_m!r}: expected 0 < alt_m <= 10000 m")


@dataclass(frozen=True, slots=True)
class GcsHeartbeat:
    """A ground station was heard from (feeds the GCS-heartbeat failsafe, which is off by default)."""

    sysid: int = 255


Command = (
    Arm
    | Disarm
    | SetMode
    | Takeoff
    | GuidedTarget
    | AttitudeTarget
    | Land
    | ReturnToLaunch
    | ChangeSpeed
    | SetHome
    | UploadMission
    | ClearMission
    | StartMission
    | SetMissionCurrent
    | SetParam
    | GcsHeartbeat
    | InjectMotorFailure
    | StartHover
)


# --- what the vehicle tells -------------------------------------------------------------


class Severity(enum.IntEnum):
    """MAV_SEVERITY numbers."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True, slots=True)
class VehicleEvent:
    """Something worth telling the pilot and the log: arming, failsafes, faults, mission progress.

    `kind` is a stable machine name ("armed", "disarmed", "mode", "failsafe_input", "failsafe_battery",
    "failsafe_fence", "motor_failure_detected", "hard_landing", "battery_cutoff", "fault_motor",
    "mission_item_reached", ...);
    `text` the STATUSTEXT (<= 50 characters); `value` a number that goes with it (a mission
    item's seq, a touchdown speed).
    """

    time_us: int
    kind: str
    text: str
    severity: Severity = Severity.INFO
    value: float = 0.0


@dataclass(frozen=True, slots=True)
class ParamInfo:
    """A tunable as a ground station sees it (MAVLink parameter: name <= 16 characters)."""

    name: str
    value: float
    is_int: bool = False
    min_value: float = -math.inf
    max_value: float = math.inf
    description: str = field(default="", compare=False)
