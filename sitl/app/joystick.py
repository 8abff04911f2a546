"""A USB joystick or gamepad as a ground station's sticks (`dodeca-sitl joystick`).

SDL2 (pysdl2 with its bundled library) reads the device's axes and buttons; a stick map turns
them into MANUAL_CONTROL as QGroundControl sends it (../shared/reference/clients.md, section 4):
x = pitch * 1000 (+ stick forward), y = roll * 1000 (+ right), z = throttle 0..1000, r = yaw *
1000 (+ twist right), 25 Hz, from sysid 255 (the GCS id ArduCopter takes sticks from, SYSID_MYGCS)
with a GCS HEARTBEAT at 1 Hz. Buttons arm, disarm and change modes through COMMAND_LONG (as QGC
does: ArduCopter ignores MANUAL_CONTROL's button bits), each on its press.

A map gives each axis its index, calibration (the raw range), dead band and inversion: `twist`
for a twist stick such as the Logitech Extreme 3D Pro (axes 0 X roll, 1 Y pitch, 2 twist, 3
slider throttle; forward is negative raw on Y and the slider), `gamepad` for an Xbox-style pad
(mode 2: left stick yaw and throttle, the throttle centred on hover; right stick roll and pitch),
or a TOML file (`load_map`). A device unplugged mid-flight stops the stream (the vehicle's
pilot-input failsafe then acts after RC_OVERRIDE_TIME) and is picked up again when one returns.
"""

from __future__ import annotations

import enum
import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sitl.errors import SitlError
from sitl.inputs import FlightMode

MANUAL_CONTROL_HZ = 25.0  # QGroundControl's default axis rate
HEARTBEAT_HZ = 1.0
GCS_SYSID, GCS_COMPID = 255, 190  # a ground station (MAV_COMP_ID_MISSIONPLANNER, as QGC)
RAW_MIN, RAW_MAX = -32768, 32767  # SDL's axis range


class Action(enum.Enum):
    """What a button does when pressed: arm, disarm, or a flight mode (ArduCopter's numbers)."""

    ARM = "arm"
    DISARM = "disarm"
    STABILIZE = "STABILIZE"
    ALT_HOLD = "ALT_HOLD"
    LOITER = "LOITER"
    GUIDED = "GUIDED"
    AUTO = "AUTO"
    RTL = "RTL"
    LAND = "LAND"


@dataclass(frozen=True, slots=True)
class Axis:
    """One stick axis: its SDL index, its raw range after calibration (lo..hi), a dead band
    around the centre (fraction of full deflection) and whether its sign is reversed."""

    index: int
    invert: bool = False
    deadband: float = 0.05
    lo: int = RAW_MIN
    hi: int = RAW_MAX

    def value(self, raw: int) -> float:
        """The raw reading as -1..1 (0 at the centre of the range), the dead band removed."""
        centre, half = (self.lo + self.hi) / 2.0, (self.hi - self.lo) / 2.0
        v = max(-1.0, min(1.0, (raw - centre) / half))
        if self.invert:
            v = -v
        if abs(v) <= self.deadband:
            return 0.0
        return math.copysign((abs(v) - self.deadband) / (1.0 - self.deadband), v)


@dataclass(frozen=True, slots=True)
class StickMap:
    """Which axis is which, how the throttle reads, and what each button does."""

    name: str
    roll: Axis
    pitch: Axis
    yaw: Axis
    throttle: Axis
    # False: the throttle's range is 0..1 end to end (a slider); True: a spring-centred stick
    # whose centre is 0.5 (hover, or hold the height in ALT_HOLD), as a gamepad's
    throttle_centred: bool = False
    buttons: dict[int, Action] = field(default_factory=dict)

    def sticks(self, raw: Callable[[int], int]) -> tuple[int, int, int, int]:
        """MANUAL_CONTROL (x, y, z, r) from `raw(axis index)`: pitch, roll, throttle, yaw."""
        x = round(1000 * self.pitch.value(raw(self.pitch.index)))
        y = round(1000 * self.roll.value(raw(self.roll.index)))
        r = round(1000 * self.yaw.value(raw(self.yaw.index)))
        t = raw(self.throttle.index)
        if self.throttle_centred:
            z = round(500 + 500 * self.throttle.value(t))
        else:  # a slider: end to end, no dead band
            full = replace(self.throttle, deadband=0.0).value(t)
            z = round(500 * (full + 1.0))
        return x, y, max(0, min(1000, z)), r


#: The shipped maps (`--map twist` or `--map gamepad`).
MAPS: dict[str, StickMap] = {
    "twist": StickMap(
        "twist",  # Logitech Extreme 3D Pro class: clients.md section 5
        roll=Axis(0),
        pitch=Axis(1, invert=True),  # forward = negative raw = pitch forward (+x)
        yaw=Axis(2),
        throttle=Axis(3, invert=True),  # slider forward = negative raw = full throttle
        buttons={
            6: Action.ARM,
            7: Action.DISARM,
            8: Action.STABILIZE,
            9: Action.ALT_HOLD,
            10: Action.LOITER,
            11: Action.LAND,
        },
    ),
    "gamepad": StickMap(
        "gamepad",  # Xbox-style under SDL's joystick API: 0/1 left stick, 3/4 right stick
        roll=Axis(3),
        pitch=Axis(4, invert=True),
        yaw=Axis(0),
        throttle=Axis(1, invert=True),
        throttle_centred=True,
        buttons={
            7: Action.ARM,  # start
            6: Action.DISARM,  # back
            0: Action.ALT_HOLD,  # A
            1: Action.LAND,  # B
            2: Action.STABILIZE,  # X
            3: Action.LOITER,  # Y
        },
    ),
}

_AXIS_KEYS = {"axis", "invert", "deadband", "min", "max"}


def load_map(spec: str) -> StickMap:
    """A shipped map by name, or a TOML map file: `name`, `throttle_centred`, tables
    `[axes.roll]`, `[axes.pitch]`, `[axes.yaw]`, `[axes.throttle]` with `axis` (index) and
    optionally `invert`, `deadband`, `min`, `max`, and `[buttons]` of "index" = "action"
    (arm, disarm or a mode name). Raises SitlError naming the file and the key."""
    if spec in MAPS:
        return MAPS[spec]
    path = Path(spec)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SitlError(
            f"--map {spec}: not a shipped map ({', '.join(MAPS)}) nor a file: {exc.strerror}"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise SitlError(f"--map {spec}: not TOML: {exc}") from None
    axes = data.get("axes")
    if not isinstance(axes, dict):
        raise SitlError(f"--map {spec}: no [axes] table")
    made: dict[str, Axis] = {}
    for name in ("roll", "pitch", "yaw", "throttle"):
        a = axes.get(name)
        if not isinstance(a, dict) or not isinstance(a.get("axis"), int) or a["axis"] < 0:
            raise SitlError(f"--map {spec}: axes.{name}.axis: expected an axis index >= 0")
        unknown = set(a) - _AXIS_KEYS
        if unknown:
            raise SitlError(f"--map {spec}: axes.{name}: unknown key {sorted(unknown)[0]!r}")
        lo, hi = a.get("min", RAW_MIN), a.get("max", RAW_MAX)
        db = a.get("deadband", 0.05)
        if not (isinstance(lo, int) and isinstance(hi, int) and lo < hi):
            raise SitlError(f"--map {spec}: axes.{name}: expected integers min < max")
        if not (isinstance(db, (int, float)) and 0.0 <= db < 1.0):
            raise SitlError(f"--map {spec}: axes.{name}.deadband: expected 0 <= deadband < 1")
        made[name] = Axis(a["axis"], bool(a.get("invert", False)), float(db), lo, hi)
    buttons: dict[int, Action] = {}
    for key, value in dict(data.get("buttons", {})).items():
        try:
            buttons[int(key)] = Action(value if value in ("arm", "disarm") else str(value).upper())
        except ValueError:
            names = ", ".join(a.value for a in Action)
            raise SitlError(
                f"--map {spec}: buttons.{key} = {value!r}: expected one of {names}"
            ) from None
    return StickMap(
        str(data.get("name", path.stem)),
        made["roll"],
        made["pitch"],
        made["yaw"],
        made["throttle"],
        bool(data.get("throttle_centred", False)),
        buttons,
    )


def init_sdl() -> Any:
    """SDL's joystick subsystem, reading without a window (background events on). Returns the
    `sdl2` module. Raises SitlError when SDL cannot start."""
    import sdl2  # finds the library of pysdl2-dll

    sdl2.SDL_SetHint(sdl2.SDL_HINT_JOYSTICK_ALLOW_BACKGROUND_EVENTS, b"1")
    if sdl2.SDL_Init(sdl2.SDL_INIT_JOYSTICK | sdl2.SDL_INIT_EVENTS) != 0:
        raise SitlError(f"joystick: SDL did not start: {sdl2.SDL_GetError().decode()}")
    return sdl2


@dataclass
class VehicleView:
    """What the vehicle last said (HEARTBEAT, GLOBAL_POSITION_INT, STATUSTEXT), for the status
    line."""

    mode: str = "?"
    armed: bool = False
    alt_m: float = math.nan
    heard: bool = False
    text: str = ""


class JoystickLink:
    """One device (SDL index `device`) through `stick_map` to a vehicle at `to` (host, port),
    as a ground station. `step(now_s)` does one cycle (SDL events, buttons, the stream when
    due, the vehicle's answers); `run` loops it."""

    def __init__(
        self,
        device: int,
        stick_map: StickMap,
        to: tuple[str, int],
        target_sysid: int = 1,
        sdl: Any = None,
    ) -> None:
        from pymavlink import mavutil

        self.sdl = sdl or init_sdl()
        self.device = device
        self.map = stick_map
        self.target = target_sysid
        self.mav = mavutil.mavlink_connection(
            f"udpout:{to[0]}:{to[1]}", source_system=GCS_SYSID, source_component=GCS_COMPID
        )
        self.view = VehicleView()
        self.sent = 0  # MANUAL_CONTROL messages sent
        self.joystick: Any = None
        self._pressed: set[int] = set()
        self._next_mc = self._next_hb = 0.0
        self.sticks = (0, 0, 0, 0)
        self._open()

    # --- the device ------------------------------------------------------------------------

    def _open(self) -> bool:
        """Open the device (the first one present when ours is gone); True when open."""
        sdl = self.sdl
        n = sdl.SDL_NumJoysticks()
        index = self.device if self.device < n else (0 if n else -1)
        if index < 0:
            return False
        js = sdl.SDL_JoystickOpen(index)
        if not js:
            return False
        self.joystick = js
        self._pressed = {b for b in range(sdl.SDL_JoystickNumButtons(js)) if self._button(b)}
        return True

    @property
    def connected(self) -> bool:
        return self.joystick is not None

    def _raw(self, axis: int) -> int:
        return int(self.sdl.SDL_JoystickGetAxis(self.joystick, axis))

    def _button(self, b: int) -> bool:
        return bool(self.sdl.SDL_JoystickGetButton(self.joystick, b))

    def _events(self) -> None:
        """SDL's device events: a removed device stops the stream, an added one resumes it."""
        sdl = self.sdl
        event = sdl.SDL_Event()
        while sdl.SDL_PollEvent(event):
            kind = event.type
            if kind == sdl.SDL_JOYDEVICEREMOVED and self.joystick is not None:
                ours = sdl.SDL_JoystickInstanceID(self.joystick)
                if event.jdevice.which == ours:
                    sdl.SDL_JoystickClose(self.joystick)
                    self.joystick = None
                    self.view.text = "joystick unplugged: MANUAL_CONTROL stopped"
            elif kind == sdl.SDL_JOYDEVICEADDED and self.joystick is None and self._open():
                self.view.text = "joystick back: MANUAL_CONTROL resumed"

    # --- one cycle ---------------------------------------------------------------------------

    def step(self, now_s: float) -> None:
        """One cycle at wall time `now_s` (s, monotonic)."""
        sdl, mav = self.sdl, self.mav.mav
        sdl.SDL_JoystickUpdate()
        self._events()
        if now_s >= self._next_hb:
            self._next_hb = now_s + 1.0 / HEARTBEAT_HZ
            mav.heartbeat_send(6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, active
        if self.joystick is not None:
            self._buttons()
            if now_s >= self._next_mc:
                self._next_mc = now_s + 1.0 / MANUAL_CONTROL_HZ
                self.sticks = self.map.sticks(self._raw)
                x, y, z, r = self.sticks
                mav.manual_control_send(self.target, x, y, z, r, 0)
                self.sent += 1
        self._hear()

    def _buttons(self) -> None:
        for b, action in self.map.buttons.items():
            down = self._button(b)
            if down and b not in self._pressed:
                self._act(action)
            if down:
                self._pressed.add(b)
            else:
                self._pressed.discard(b)

    def _act(self, action: Action) -> None:
        from pymavlink import mavutil

        m = mavutil.mavlink
        mav = self.mav.mav
        if action in (Action.ARM, Action.DISARM):
            arm = 1.0 if action is Action.ARM else 0.0
            mav.command_long_send(
                self.target, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0
            )
        else:
            mode = float(FlightMode[action.value].value)
            flag = float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            mav.command_long_send(
                self.target, 1, m.MAV_CMD_DO_SET_MODE, 0, flag, mode, 0, 0, 0, 0, 0
            )

    def _hear(self) -> None:
        """The vehicle's answers (it sends to the peer that sends to it)."""
        v = self.view
        while True:
            msg = self.mav.recv_match(blocking=False)
            if msg is None:
                return
            kind = msg.get_type()
            if msg.get_srcSystem() != self.target:
                continue
            if kind == "HEARTBEAT":
                v.heard = True
                v.armed = bool(msg.base_mode & 128)
                try:
                    v.mode = FlightMode(msg.custom_mode).name
                except ValueError:
                    v.mode = str(msg.custom_mode)
            elif kind == "GLOBAL_POSITION_INT":
                v.alt_m = msg.relative_alt / 1000.0  # above home
            elif kind == "STATUSTEXT":
                v.text = msg.text
            elif kind == "COMMAND_ACK" and msg.result != 0:
                v.text = f"command {msg.command} refused ({msg.result})"

    def status_line(self) -> str:
        """The sticks and the vehicle, one line."""
        x, y, z, r = self.sticks
        v = self.view
        dev = "joystick" if self.connected else "NO JOYSTICK"
        state = f"{v.mode} {'ARMED' if v.armed else 'disarmed'}" if v.heard else "no vehicle yet"
        alt = "" if math.isnan(v.alt_m) else f" alt {v.alt_m:6.1f} m"
        return (
            f"{dev} {self.map.name}: roll {y / 1000:+.2f} pitch {x / 1000:+.2f} "
            f"yaw {r / 1000:+.2f} thr {z / 1000:.2f} | {state}{alt} | {v.text}"
        )

    def run(
        self, duration_s: float | None = None, show: Callable[[str], None] | None = None
    ) -> None:
        """Loop `step` (every 5 ms) until `duration_s` of wall time (None: until interrupted),
        `show`ing the status line 10 times a second."""
        start = time.monotonic()
        next_show = start
        while duration_s is None or time.monotonic() - start < duration_s:
            now = time.monotonic()
            self.step(now)
            if show is not None and now >= next_show:
                next_show = now + 0.1
                show(self.status_line())
            time.sleep(0.005)

    def close(self) -> None:
        if self.joystick is not None:
            self.sdl.SDL_JoystickClose(self.joystick)
            self.joystick = None
        self.mav.close()
