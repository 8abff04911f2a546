"""Pilot input over MAVLink: MANUAL_CONTROL as ArduCopter reads it, RC_CHANNELS_OVERRIDE per spec.

Both feed one set of channel overrides, as in ArduPilot (which turns MANUAL_CONTROL into RC
overrides): channels 1-4 are roll, pitch, throttle, yaw (ArduPilot's default RCMAP), held as the
`sitl.inputs.PilotInput` they mean; channels 5-18 are kept as PWM for reporting only.

MANUAL_CONTROL (QGroundControl sends it for a joystick at 25 Hz; MAVSDK's manual_control too):
  x  -1000..1000, +1000 = stick forward = nose down  -> pitch = -x / 1000  (PilotInput: + = nose up)
  y  -1000..1000, +1000 = stick right  = roll right  -> roll  =  y / 1000
  z      0..1000, 500 = mid stick (STABILIZE hover, ALT_HOLD hold)  -> throttle = z / 1000
  r  -1000..1000, +1000 = twist right  = yaw right   -> yaw   =  r / 1000
  A packet with z < 0 is ignored (ArduCopter drops it whole); an axis at INT16_MAX is "not used" and
  leaves that channel as it was; any other value outside its range refuses the packet.
RC_CHANNELS_OVERRIDE (PWM, 1000..2000 is full travel; 800..2200 accepted and clamped):
  channels 1-8: 0 releases the channel, UINT16_MAX leaves it as it is;
  channels 9-18: 0 and UINT16_MAX leave it, UINT16_MAX - 1 releases it.
  roll/pitch/yaw = (pwm - 1500) / 500, throttle = (pwm - 1000) / 1000; low PWM on channel 2 is
  stick forward (nose down), as ArduPilot's default.

Accepted from any ground-station peer while SYSID_MYGCS is at its default 255 (or 0, or absent):
MAVSDK sends as system 245, QGroundControl and MAVProxy as 255. Set to another id, only that system
is listened to. Every override expires
RC_OVERRIDE_TIME seconds of SIM time after it was last refreshed (3 s when the vehicle has no such
parameter; negative: never); when the last of channels 1-4 expires the vehicle is told
`set_pilot(None)`, which its input-loss failsafe acts on. Each accepted packet hands the pilot
input in effect to the vehicle with `ctx.set_pilot(pilot, "manual_control" | "rc")`.
"""

from __future__ import annotations

import enum
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.handlers import Context, Peer, on_message
from mavlink_bridge.identity import flight_mode_of
from sitl.inputs import PilotInput, SetMode, VehicleEvent

INT16_MAX = 32767
UINT16_MAX = 65535
DEFAULT_OVERRIDE_TIME_S = 3.0
PWM_ACCEPT = (800, 2200)
N_CHANNELS = 18


#: The flight-mode switch (ArduCopter's FLTMODE_CH and FLTMODE1..6): an RC_CHANNELS_OVERRIDE value
#: on that channel selects one of six positions (ArduPilot's PWM bands), and a change of position
#: selects that position's mode (ArduCopter mode numbers; STABILIZE by default, as ArduCopter).
MODE_SWITCH_DEFAULTS: dict[str, float] = {
    "FLTMODE_CH": 5.0,
    **{f"FLTMODE{i}": 0.0 for i in range(1, 7)},
}
_SWITCH_BANDS = (1230, 1360, 1490, 1620, 1749)  # upper PWM of positions 1..5; 6 above


def switch_position(pwm: int) -> int:
    """The flight-mode switch position (1..6) of a PWM value, ArduPilot's bands."""
    for i, top in enumerate(_SWITCH_BANDS):
        if pwm <= top:
            return i + 1
    return 6


def switch_param(ctx: Context, name: str) -> float:
    return _state(ctx).switch[name]


def set_switch_param(ctx: Context, name: str, value: float) -> str:
    """Set FLTMODE_CH or FLTMODEn; "" when done, else why not (the value stays)."""
    if name != "FLTMODE_CH" and flight_mode_of(value) is None:
        return f"{name}: {value:g} is not a flight mode"[:50]
    st = _state(ctx)
    st.switch[name] = float(value)
    if name == "FLTMODE_CH":
        st.switch_slot = None  # a new channel: its next value is a change of position
    return ""


class Axis(enum.IntEnum):
    """RC channel numbers of the four sticks (ArduPilot's default RCMAP)."""

    ROLL = 1
    PITCH = 2
    THROTTLE = 3
    YAW = 4


class PilotError(ValueError):
    """A pilot-input packet with a value out of range; the message says which."""


RELEASE = None  # an update value that releases the channel


def manual_control_axes(x: int, y: int, z: int, r: int) -> dict[int, float | None] | None:
    """MANUAL_CONTROL axes -> channel updates (normalized stick values), or None: packet ignored."""
    if z < 0:
        return None
    out: dict[int, float | None] = {}
    for axis, raw, lo, hi, value in (
        (Axis.ROLL, y, -1000, 1000, y / 1000.0),
        (Axis.PITCH, x, -1000, 1000, -x / 1000.0),
        (Axis.THROTTLE, z, 0, 1000, z / 1000.0),
        (Axis.YAW, r, -1000, 1000, r / 1000.0),
    ):
        if raw == INT16_MAX:
            continue
        if not lo <= raw <= hi:
            raise PilotError(f"Manual control: {axis.name.lower()} {raw} not {lo}..{hi}")
        out[axis] = value + 0.0  # -0.0 -> 0.0
    return out


def pwm_to_stick(channel: int, pwm: int) -> float:
    """PWM of channel 1-4 -> the PilotInput value (clamped to full travel)."""
    if channel == Axis.THROTTLE:
        return min(1.0, max(0.0, (pwm - 1000) / 1000.0))
    return min(1.0, max(-1.0, (pwm - 1500) / 500.0))


def rc_override_updates(raw: Sequence[int]) -> dict[int, int | None]:
    """The 18 chanN_raw fields of RC_CHANNELS_OVERRIDE -> {channel: pwm, or RELEASE}."""
    out: dict[int, int | None] = {}
    for i, v in enumerate(raw[:N_CHANNELS]):
        ch = i + 1
        if ch <= 8:
            if v == UINT16_MAX:
                continue
            if v == 0:
                out[ch] = RELEASE
                continue
        else:
            if v in (0, UINT16_MAX):
                continue
            if v == UINT16_MAX - 1:
                out[ch] = RELEASE
                continue
        if not PWM_ACCEPT[0] <= v <= PWM_ACCEPT[1]:
            raise PilotError(
                f"RC override: channel {ch} = {v} not {PWM_ACCEPT[0]}..{PWM_ACCEPT[1]}"
            )
        out[ch] = int(v)
    return out


@dataclass(slots=True)
class Overrides:
    """Channel overrides, each with the sim time it was last set (us); sticks normalized."""

    sticks: dict[int, float] = field(default_factory=dict)
    pwm: dict[int, int] = field(default_factory=dict)
    set_us: dict[int, int] = field(default_factory=dict)

    def update(self, updates: Mapping[int, float | int | None], now_us: int, as_pwm: bool) -> None:
        for ch, v in updates.items():
            if v is RELEASE:
                self.sticks.pop(ch, None)
                self.pwm.pop(ch, None)
                self.set_us.pop(ch, None)
                continue
            if ch <= 4:
                self.sticks[ch] = pwm_to_stick(ch, int(v)) if as_pwm else float(v)
            self.pwm[ch] = int(v) if as_pwm else _stick_to_pwm(ch, float(v))
            self.set_us[ch] = now_us

    def expire(self, now_us: int, timeout_us: int) -> bool:
        """Drop overrides older than timeout_us (negative: never). True when any was dropped."""
        if timeout_us < 0:
            return False
        old = [ch for ch, t in self.set_us.items() if now_us - t >= timeout_us]
        for ch in old:
            self.update({ch: RELEASE}, now_us, True)
        return bool(old)

    def next_expiry_us(self, timeout_us: int) -> int | None:
        if timeout_us < 0 or not self.set_us:
            return None
        return min(self.set_us.values()) + timeout_us

    def pilot(self) -> PilotInput | None:
        """The sticks in effect; None when none of channels 1-4 is overridden. Unset sticks: centred
        (throttle: down)."""
        if not self.sticks:
            return None
        s = self.sticks
        return PilotInput(
            roll=s.get(Axis.ROLL, 0.0),
            pitch=s.get(Axis.PITCH, 0.0),
            yaw=s.get(Axis.YAW, 0.0),
            throttle=s.get(Axis.THROTTLE, 0.0),
        )


def _stick_to_pwm(ch: int, v: float) -> int:
    return round(1000 + 1000 * v) if ch == Axis.THROTTLE else round(1500 + 500 * v)


# --- per-vehicle state and handlers ---------------------------------------------------------------


@dataclass(slots=True)
class _Pilot:
    overrides: Overrides = field(default_factory=Overrides)
    timeout_us: int = round(DEFAULT_OVERRIDE_TIME_S * 1e6)
    next_expiry_us: int | None = None
    source: str = "rc"
    in_effect: PilotInput | None = None
    switch: dict[str, float] = field(default_factory=lambda: dict(MODE_SWITCH_DEFAULTS))
    switch_slot: int | None = None  # the flight-mode switch's last position (1..6)


_STATE: weakref.WeakKeyDictionary[Any, _Pilot] = weakref.WeakKeyDictionary()


def _state(ctx: Context) -> _Pilot:
    st = _STATE.get(ctx.vehicle)
    if st is None:
        st = _STATE[ctx.vehicle] = _Pilot()
    return st


def _param(ctx: Context, name: str) -> float | None:
    try:
        v = ctx.vehicle.get_param(name)
    except Exception:  # a vehicle without that parameter table: the documented default applies
        return None
    return None if v is None else float(v)


SYSID_MYGCS_DEFAULT = 255  # ArduPilot's default: left there, any ground station is accepted


def accepted_from(ctx: Context, peer: Peer) -> bool:
    """SYSID_MYGCS filter: absent, 0 or its default 255 accepts any ground station, else only it."""
    mygcs = _param(ctx, "SYSID_MYGCS")
    if mygcs is None or mygcs != mygcs or int(mygcs) in (0, SYSID_MYGCS_DEFAULT):
        return True
    return int(mygcs) == peer.sysid


def _timeout_us(ctx: Context) -> int:
    t = _param(ctx, "RC_OVERRIDE_TIME")
    if t is None or t != t:
        t = DEFAULT_OVERRIDE_TIME_S
    return -1 if t < 0 else round(t * 1e6)


def _hand_over(ctx: Context, st: _Pilot) -> None:
    st.in_effect = st.overrides.pilot()
    st.next_expiry_us = st.overrides.next_expiry_us(st.timeout_us)
    ctx.set_pilot(st.in_effect, st.source)


def _take(
    ctx: Context, peer: Peer, updates: Mapping[int, float | int | None], as_pwm: bool, source: str
) -> None:
    st = _state(ctx)
    st.timeout_us = _timeout_us(ctx)
    st.overrides.update(updates, ctx.now_us(), as_pwm)
    st.source = source
    _hand_over(ctx, st)


@on_message("MANUAL_CONTROL")
def _manual_control(ctx: Context, msg: Any, peer: Peer) -> None:
    if msg.target not in (0, ctx.mav.srcSystem) or not accepted_from(ctx, peer):
        return
    try:
        updates = manual_control_axes(msg.x, msg.y, msg.z, msg.r)
    except PilotError as e:
        ctx.refuse(str(e), peer)
        return
    if updates is None:
        return
    _take(ctx, peer, updates, False, "manual_control")


@on_message("RC_CHANNELS_OVERRIDE")
def _rc_channels_override(ctx: Context, msg: Any, peer: Peer) -> None:
    if msg.target_system not in (0, ctx.mav.srcSystem) or not accepted_from(ctx, peer):
        return
    raw = [getattr(msg, f"chan{i}_raw", 0) for i in range(1, N_CHANNELS + 1)]
    try:
        updates = rc_override_updates(raw)
    except PilotError as e:
        ctx.refuse(str(e), peer)
        return
    _take(ctx, peer, updates, True, "rc")
    st = _state(ctx)
    ch = int(st.switch["FLTMODE_CH"])
    pwm = updates.get(ch) if ch else None
    if pwm is not None and pwm is not RELEASE:
        pos = switch_position(int(pwm))
        if pos != st.switch_slot:
            st.switch_slot = pos
            mode = flight_mode_of(st.switch[f"FLTMODE{pos}"])
            if mode is not None:
                r = ctx.apply(SetMode(mode))
                if not r.ok and r.reason:
                    ctx.statustext(r.reason, peer=peer)


def rc_channels_pwm(ctx: Context) -> tuple[int, ...]:
    """The 18 overridden channels as PWM (0: not overridden), e.g. for RC_CHANNELS."""
    st = _STATE.get(ctx.vehicle)
    pwm = st.overrides.pwm if st is not None else {}
    return tuple(pwm.get(ch, 0) for ch in range(1, N_CHANNELS + 1))


def poll(ctx: Context, events: Sequence[VehicleEvent] = ()) -> None:
    """Call once per loop pass: expires overrides RC_OVERRIDE_TIME (sim time) after a refresh."""
    st = _STATE.get(ctx.vehicle)
    if st is None or st.next_expiry_us is None:
        return
    now = ctx.now_us()
    if now < st.next_expiry_us:
        return
    if st.overrides.expire(now, st.timeout_us):
        if st.overrides.pilot() is None and st.in_effect is not None:
            ctx.statustext("Pilot input lost: overrides expired")
        _hand_over(ctx, st)
    else:
        st.next_expiry_us = st.overrides.next_expiry_us(st.timeout_us)
