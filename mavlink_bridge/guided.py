"""GUIDED targets over MAVLink, read as ArduCopter reads them, and the local tangent plane.

Messages and commands handled here:

* SET_POSITION_TARGET_LOCAL_NED: frames LOCAL_NED (about home), LOCAL_OFFSET_NED (offset from the
  current position, NED axes), BODY_NED and BODY_OFFSET_NED (offset from the current position,
  axes turned by the current heading; yaw relative to the current heading), as ArduCopter's
  `handle_set_position_target_local_ned`.
* SET_POSITION_TARGET_GLOBAL_INT: frames GLOBAL / GLOBAL_INT (altitude above mean sea level) and
  GLOBAL_RELATIVE_ALT / GLOBAL_RELATIVE_ALT_INT (altitude above home); velocities in NED.
* type_mask as ArduCopter: a group (position 1|2|4, velocity 8|16|32, acceleration 64|128|256)
  counts as ignored when ANY of its bits is set; yaw 1024, yaw rate 2048. Position only is 3576,
  velocity only 3527. With nothing left to command the vehicle holds where it is (ArduCopter's
  "stop"). The velocity timeout (3 s) is the vehicle's, see `sitl.inputs.GuidedTarget`.
* SET_ATTITUDE_TARGET: a quaternion (w first) or body rates, with thrust 0..1; a packet whose
  throttle is marked ignored is refused, as ArduCopter ignores it.
* MISSION_ITEM_INT / MISSION_ITEM with current = 2: a guided waypoint (MAVProxy's `guided`),
  answered with MISSION_ACK (missions.py routes it here).
* COMMAND_INT MAV_CMD_DO_REPOSITION (MAVSDK's goto_location), MAV_CMD_DO_CHANGE_SPEED.
* POSITION_TARGET_LOCAL_NED / POSITION_TARGET_GLOBAL_INT: sent back at once to the peer whose
  target was taken, and once a second to everyone while the vehicle is in GUIDED.

Global positions become local NED about the NED origin (the parameter file's home, where the
vehicle boots) on the local tangent plane of `sitl.geo`, the same one the bridge's
GLOBAL_POSITION_INT uses; relative altitudes are above the current home (DO_SET_HOME may move it).

Every field is checked before anything reaches the vehicle: NaN or inf in a used field, an unknown
frame, a latitude beyond +-90 deg, an absurd speed: refused on the wire (`ctx.refuse`), never acted
on. Fields of ignored groups are not looked at (clients put anything there, NaN included).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.handlers import CommandArgs, Context, Peer, on_command, on_message
from sitl import geo
from sitl.inputs import (
    AttitudeTarget,
    ChangeSpeed,
    CommandResult,
    FlightMode,
    GuidedTarget,
    Result,
    SetMode,
    VehicleEvent,
)
from sitl.rotations import heading_to_ned, wrap_pi

# --- the local tangent plane ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Home:
    """Where global positions are measured from: the local NED origin (lat, lon deg; alt m above
    MSL) and home's altitude, which relative-altitude frames add to (they are the same until home
    is moved with DO_SET_HOME; the NED origin never moves)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    home_alt_m: float | None = None

    @property
    def rel_base_m(self) -> float:
        return self.alt_m if self.home_alt_m is None else self.home_alt_m

    def plane(self) -> geo.Home:
        return geo.Home(self.lat_deg, self.lon_deg, self.alt_m)


def _origin(ctx: Context) -> geo.Home:
    origin = getattr(ctx, "origin", None)
    if origin is None:
        h = ctx.vehicle.params.home
        origin = geo.Home(h.lat_deg, h.lon_deg, h.alt_m)
    return origin


def home_of(ctx: Context, tel: Any) -> Home:
    """The bridge's NED origin (the vehicle's parameter home) and the current home altitude."""
    origin = _origin(ctx)
    ned = getattr(tel, "home_ned_m", None)
    home_alt = origin.alt_m - ned[2] if ned is not None else float(tel.home_alt_m)
    return Home(origin.lat_deg, origin.lon_deg, origin.alt_m, home_alt)


def current_home(ctx: Context, tel: Any) -> Home:
    """Where home is now (lat, lon, alt above MSL), on the tangent plane HOME_POSITION uses."""
    ned = getattr(tel, "home_ned_m", None)
    if ned is None:
        return Home(tel.home_lat_deg, tel.home_lon_deg, tel.home_alt_m)
    lat, lon, alt = _origin(ctx).to_geodetic(ned[0], ned[1], ned[2])
    return Home(lat, lon, alt)


def global_to_ned(
    lat_deg: float, lon_deg: float, alt_amsl_m: float, home: Home
) -> tuple[float, float, float]:
    """Geodetic position -> local NED (m) about the origin (the tangent plane of `geo`)."""
    return home.plane().to_ned(lat_deg, lon_deg, alt_amsl_m)


def ned_to_global(pos_ned_m: Sequence[float], home: Home) -> tuple[float, float, float]:
    """Local NED (m) about the origin -> (lat deg, lon deg, altitude above MSL m)."""
    return home.plane().to_geodetic(pos_ned_m[0], pos_ned_m[1], pos_ned_m[2])


# --- type_mask and frames -------------------------------------------------------------------------

POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11

LOCAL_FRAMES = {
    mavlink.MAV_FRAME_LOCAL_NED: "LOCAL_NED",
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
    mavlink.MAV_FRAME_BODY_NED: "BODY_NED",
    mavlink.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED",
}
_BODY_FRAMES = (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
_OFFSET_FRAMES = (mavlink.MAV_FRAME_LOCAL_OFFSET_NED, *_BODY_FRAMES)
# frame -> True when the altitude is above MSL, False when above home
GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL: True,
    mavlink.MAV_FRAME_GLOBAL_INT: True,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: False,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: False,
}

MAX_LOCAL_M = 100_000.0  # a target farther than 100 km from home is a mistake, not a flight plan
MAX_SPEED_M_S = 100.0
MAX_ACCEL_M_S2 = 100.0
MAX_ALT_M = 10_000.0


class TargetError(ValueError):
    """A target that cannot be taken; the message is the STATUSTEXT that says why."""


@dataclass(frozen=True, slots=True)
class TypeMask:
    """Which parts of a SET_POSITION_TARGET_* are commanded (ArduCopter's reading of type_mask)."""

    pos: bool
    vel: bool
    acc: bool
    yaw: bool
    yaw_rate: bool

    @classmethod
    def decode(cls, mask: int) -> TypeMask:
        return cls(
            pos=not mask & POS_IGNORE,
            vel=not mask & VEL_IGNORE,
            acc=not mask & ACC_IGNORE,
            yaw=not mask & YAW_IGNORE,
            yaw_rate=not mask & YAW_RATE_IGNORE,
        )

    def encode(self) -> int:
        """The type_mask that reports exactly these parts (for POSITION_TARGET_*)."""
        return (
            (0 if self.pos else POS_IGNORE)
            | (0 if self.vel else VEL_IGNORE)
            | (0 if self.acc else ACC_IGNORE)
            | (0 if self.yaw else YAW_IGNORE)
            | (0 if self.yaw_rate else YAW_RATE_IGNORE)
        )


def _vec(name: str, v: Sequence[float], limit: float) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    for c in (x, y, z):
        if not math.isfinite(c):
            raise TargetError(f"{name} not finite")
    if math.sqrt(x * x + y * y + z * z) > limit:
        raise TargetError(f"{name} beyond {limit:g}")
    return x, y, z


def _angle(name: str, v: float) -> float:
    v = float(v)
    if not math.isfinite(v) or abs(v) > 100.0:  # rad or rad/s: 1e30 is finite but absurd
        raise TargetError(f"{name} {v:g}: expected a finite value within +-100")
    return v


def _here(pos: Sequence[float]) -> tuple[float, float, float]:
    return float(pos[0]), float(pos[1]), float(pos[2])


def _rotate_yaw(v: tuple[float, float, float], yaw_rad: float) -> tuple[float, float, float]:
    """A body-heading vector (forward, right, down) in NED (`rotations.heading_to_ned`)."""
    n, e = heading_to_ned(v[0], v[1], yaw_rad)
    return n, e, v[2]


def local_target(
    frame: int,
    type_mask: int,
    pos: Sequence[float],
    vel: Sequence[float],
    acc: Sequence[float],
    yaw_rad: float,
    yaw_rate_rad_s: float,
    current_pos_ned_m: Sequence[float],
    current_yaw_rad: float,
) -> GuidedTarget:
    """SET_POSITION_TARGET_LOCAL_NED fields -> a GuidedTarget in local NED about home.

    Raises TargetError (its text says why) for an unknown frame or a bad value in a used field.
    An all-ignored mask gives a hold at the current position, as ArduCopter stops.
    """
    if frame not in LOCAL_FRAMES:
        raise TargetError(f"frame {frame} not supported")
    use = TypeMask.decode(type_mask)
    body = frame in _BODY_FRAMES
    p = v = a = None
    if use.pos:
        p = _vec("position", pos, MAX_LOCAL_M)
        if body:
            p = _rotate_yaw(p, current_yaw_rad)
        if frame in _OFFSET_FRAMES:
            p = (
                p[0] + current_pos_ned_m[0],
                p[1] + current_pos_ned_m[1],
                p[2] + current_pos_ned_m[2],
            )
    if use.vel:
        v = _vec("velocity", vel, MAX_SPEED_M_S)
        if body:
            v = _rotate_yaw(v, current_yaw_rad)
    if use.acc:
        a = _vec("acceleration", acc, MAX_ACCEL_M_S2)
        if body:
            a = _rotate_yaw(a, current_yaw_rad)
    yaw = _angle("yaw", yaw_rad) + (current_yaw_rad if body else 0.0) if use.yaw else None
    yaw_rate = _angle("yaw rate", yaw_rate_rad_s) if use.yaw_rate else None
    if p is None and v is None and a is None:
        p = _here(current_pos_ned_m)  # ArduCopter: nothing valid -> stop
    return GuidedTarget(
        pos_ned_m=p,
        vel_ned_m_s=v,
        accel_ned_m_s2=a,
        yaw_rad=None if yaw is None else wrap_pi(yaw),
        yaw_rate_rad_s=yaw_rate,
    )


def check_latlon(lat_e7: int, lon_e7: int) -> tuple[float, float]:
    """degE7 integers -> degrees; TargetError beyond +-90 / +-180."""
    if not (-900_000_000 <= lat_e7 <= 900_000_000):
        raise TargetError(f"latitude {lat_e7 / 1e7:g} out of range")
    if not (-1_800_000_000 <= lon_e7 <= 1_800_000_000):
        raise TargetError(f"longitude {lon_e7 / 1e7:g} out of range")
    return lat_e7 / 1e7, lon_e7 / 1e7


def global_position(
    frame: int, lat_e7: int, lon_e7: int, alt_m: float, home: Home
) -> tuple[float, float, float]:
    """A global position in one of GLOBAL_FRAMES -> local NED about home."""
    if frame not in GLOBAL_FRAMES:
        raise TargetError(f"frame {frame} not supported")
    lat, lon = check_latlon(lat_e7, lon_e7)
    alt = float(alt_m)
    if not math.isfinite(alt) or abs(alt) > MAX_ALT_M:
        raise TargetError(f"altitude {alt:g} out of range")
    amsl = alt if GLOBAL_FRAMES[frame] else home.rel_base_m + alt
    pos = global_to_ned(lat, lon, amsl, home)
    if math.hypot(pos[0], pos[1]) > MAX_LOCAL_M:
        raise TargetError("position beyond 100 km from home")
    return pos


def global_target(
    frame: int,
    type_mask: int,
    lat_e7: int,
    lon_e7: int,
    alt_m: float,
    vel: Sequence[float],
    acc: Sequence[float],
    yaw_rad: float,
    yaw_rate_rad_s: float,
    home: Home,
    current_pos_ned_m: Sequence[float],
) -> GuidedTarget:
    """SET_POSITION_TARGET_GLOBAL_INT fields -> a GuidedTarget in local NED about home."""
    if frame not in GLOBAL_FRAMES:
        raise TargetError(f"frame {frame} not supported")
    use = TypeMask.decode(type_mask)
    p = global_position(frame, lat_e7, lon_e7, alt_m, home) if use.pos else None
    v = _vec("velocity", vel, MAX_SPEED_M_S) if use.vel else None
    a = _vec("acceleration", acc, MAX_ACCEL_M_S2) if use.acc else None
    yaw = wrap_pi(_angle("yaw", yaw_rad)) if use.yaw else None
    yaw_rate = _angle("yaw rate", yaw_rate_rad_s) if use.yaw_rate else None
    if p is None and v is None and a is None:
        p = _here(current_pos_ned_m)
    return GuidedTarget(
        pos_ned_m=p, vel_ned_m_s=v, accel_ned_m_s2=a, yaw_rad=yaw, yaw_rate_rad_s=yaw_rate
    )


ATT_ROLL_RATE_IGNORE = 1
ATT_PITCH_RATE_IGNORE = 2
ATT_YAW_RATE_IGNORE = 4
ATT_THROTTLE_IGNORE = 64
ATT_ATTITUDE_IGNORE = 128
MAX_RATE_RAD_S = 10.0


def attitude_target(
    type_mask: int, q: Sequence[float], rates: Sequence[float], thrust: float
) -> AttitudeTarget:
    """SET_ATTITUDE_TARGET fields -> AttitudeTarget (q w first, body to NED; FRD rad/s; 0..1).

    Ignored rates count as zero when at least one rate is commanded; with the attitude commanded
    the given rates are passed along (the vehicle may use them as feed-forward).
    """
    if type_mask & ATT_THROTTLE_IGNORE:
        raise TargetError("Attitude target: thrust required")
    t = float(thrust)
    if not math.isfinite(t) or not 0.0 <= t <= 1.0:
        raise TargetError(f"Attitude target: thrust {t:g} not 0..1")
    quat = None
    if not type_mask & ATT_ATTITUDE_IGNORE:
        w, x, y, z = (float(c) for c in q)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not math.isfinite(norm) or not 0.9 <= norm <= 1.1:
            raise TargetError("Attitude target: quaternion not unit")
        quat = (w / norm, x / norm, y / norm, z / norm)
    ignored = (
        type_mask & ATT_ROLL_RATE_IGNORE,
        type_mask & ATT_PITCH_RATE_IGNORE,
        type_mask & ATT_YAW_RATE_IGNORE,
    )
    rate_vals = None
    if not all(ignored):
        vals = []
        for ign, r in zip(ignored, rates, strict=True):
            r = 0.0 if ign else float(r)
            if not math.isfinite(r) or abs(r) > MAX_RATE_RAD_S:
                raise TargetError("Attitude target: body rate out of range")
            vals.append(r)
        rate_vals = (vals[0], vals[1], vals[2])
    if quat is None and rate_vals is None:
        raise TargetError("Attitude target: nothing commanded")
    return AttitudeTarget(q_body_to_ned=quat, rates_frd_rad_s=rate_vals, thrust=t)


# --- per-vehicle state: the last target taken, for POSITION_TARGET_* ------------------------------


@dataclass(slots=True)
class _Guided:
    target: GuidedTarget | None = None
    last_report_us: int = -(10**12)


_STATE: weakref.WeakKeyDictionary[Any, _Guided] = weakref.WeakKeyDictionary()
REPORT_INTERVAL_US = 1_000_000


def _state(ctx: Context) -> _Guided:
    st = _STATE.get(ctx.vehicle)
    if st is None:
        st = _STATE[ctx.vehicle] = _Guided()
    return st


def telemetry(ctx: Context) -> Any:
    """The vehicle's telemetry at this tick (the bridge's per-tick copy when it keeps one)."""
    cached = getattr(ctx, "telemetry", None)
    return cached() if callable(cached) else ctx.vehicle.telemetry()


def addressed_to_us(ctx: Context, target_system: int, target_component: int | None = None) -> bool:
    """True when a message is for this vehicle (its system id or broadcast 0)."""
    if target_system not in (0, ctx.mav.srcSystem):
        return False
    return target_component is None or target_component in (0, ctx.mav.srcComponent)


def take_target(ctx: Context, target: GuidedTarget, peer: Peer | None) -> CommandResult:
    """Hand a GuidedTarget to the vehicle; on success remember it and report it back to `peer`."""
    result = ctx.apply(target)
    if result.ok:
        _state(ctx).target = target
        if peer is not None:
            for msg in (
                position_target_local_ned_message(ctx, target),
                position_target_global_int_message(ctx, target),
            ):
                if msg is not None:
                    ctx.send(msg, peer)
    return result


def _refuse_result(ctx: Context, result: CommandResult, peer: Peer) -> None:
    ctx.refuse(result.reason or f"Guided target {result.result.name.lower()}", peer)


@on_message("SET_POSITION_TARGET_LOCAL_NED")
def _set_position_target_local_ned(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    tel = telemetry(ctx)
    try:
        target = local_target(
            msg.coordinate_frame,
            msg.type_mask,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
            tel.plant.pos_ned_m,
            tel.plant.euler_rad[2],
        )
    except (TargetError, ValueError) as e:
        ctx.refuse(f"Guided: {e}", peer)
        return
    result = take_target(ctx, target, peer)
    if not result.ok:
        _refuse_result(ctx, result, peer)


@on_message("SET_POSITION_TARGET_GLOBAL_INT")
def _set_position_target_global_int(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    tel = telemetry(ctx)
    try:
        target = global_target(
            msg.coordinate_frame,
            msg.type_mask,
            msg.lat_int,
            msg.lon_int,
            msg.alt,
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
            home_of(ctx, tel),
            tel.plant.pos_ned_m,
        )
    except (TargetError, ValueError) as e:
        ctx.refuse(f"Guided: {e}", peer)
        return
    result = take_target(ctx, target, peer)
    if not result.ok:
        _refuse_result(ctx, result, peer)


@on_message("SET_ATTITUDE_TARGET")
def _set_attitude_target(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    try:
        target = attitude_target(
            msg.type_mask,
            msg.q,
            (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate),
            msg.thrust,
        )
    except (TargetError, ValueError) as e:
        ctx.refuse(str(e), peer)
        return
    result = ctx.apply(target)
    if not result.ok:
        _refuse_result(ctx, result, peer)


def guided_waypoint(ctx: Context, msg: Any, peer: Peer, is_int: bool) -> None:
    """MISSION_ITEM_INT / MISSION_ITEM with current = 2: fly to it in GUIDED; answer MISSION_ACK."""
    tel = telemetry(ctx)
    ack = mavlink.MAV_MISSION_ACCEPTED
    reason = ""
    try:
        if is_int:
            lat_e7, lon_e7 = int(msg.x), int(msg.y)
        else:
            if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
                raise TargetError("latitude/longitude not finite")
            lat_e7, lon_e7 = round(msg.x * 1e7), round(msg.y * 1e7)
        if msg.frame not in GLOBAL_FRAMES:
            ack = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
            raise TargetError(f"frame {msg.frame} not supported")
        pos = global_position(msg.frame, lat_e7, lon_e7, msg.z, home_of(ctx, tel))
    except (TargetError, ValueError) as e:
        if ack == mavlink.MAV_MISSION_ACCEPTED:
            ack = mavlink.MAV_MISSION_INVALID
        reason = f"Guided WP: {e}"
    else:
        result = take_target(ctx, GuidedTarget(pos_ned_m=pos), peer)
        if not result.ok:
            ack = mavlink.MAV_MISSION_ERROR
            reason = result.reason or "Guided WP refused"
    ctx.send(
        ctx.mav.mission_ack_encode(peer.sysid, peer.compid, ack, mavlink.MAV_MISSION_TYPE_MISSION),
        peer,
    )
    if reason:  # the answer first, then why
        ctx.refuse(reason, peer)


# --- commands -------------------------------------------------------------------------------------

DENIED = Result.DENIED


@on_command(mavlink.MAV_CMD_DO_REPOSITION)
def _do_reposition(ctx: Context, cmd: CommandArgs, peer: Peer) -> CommandResult:
    """DO_REPOSITION as COMMAND_INT (MAVSDK's goto_location): p1 speed (-1: unchanged), p2 flags
    (1: switch to GUIDED), p4 yaw rad (NaN: unchanged), x/y degE7, z altitude in `frame`.
    A zero latitude and longitude keep the current horizontal position (ArduPilot's sanitize)."""
    if not cmd.is_int or cmd.x_int is None or cmd.y_int is None or cmd.frame is None:
        return CommandResult(Result.UNSUPPORTED, "Reposition: send it as COMMAND_INT")
    speed, flags, _, yaw, _, _, alt = cmd.params
    if not math.isfinite(flags) or flags < 0 or flags != int(flags):
        return CommandResult(DENIED, "Reposition: bad flags")
    change_mode = int(flags) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    tel = telemetry(ctx)
    home = home_of(ctx, tel)
    try:
        if cmd.x_int == 0 and cmd.y_int == 0:
            if cmd.frame not in GLOBAL_FRAMES or not math.isfinite(alt) or abs(alt) > MAX_ALT_M:
                raise TargetError("bad frame or altitude")
            cur = tel.plant.pos_ned_m
            amsl = alt if GLOBAL_FRAMES[cmd.frame] else home.rel_base_m + alt
            pos = (cur[0], cur[1], home.alt_m - amsl)
        else:
            pos = global_position(cmd.frame, cmd.x_int, cmd.y_int, alt, home)
    except TargetError as e:
        return CommandResult(DENIED, f"Reposition: {e}")
    if not (math.isnan(yaw) or math.isfinite(yaw)):
        return CommandResult(DENIED, "Reposition: bad yaw")
    if not (math.isnan(speed) or math.isfinite(speed)):
        return CommandResult(DENIED, "Reposition: bad speed")
    if tel.mode is not FlightMode.GUIDED:
        if not change_mode:
            return CommandResult(DENIED, "Reposition: not in GUIDED")
        r = ctx.apply(SetMode(FlightMode.GUIDED))
        if not r.ok:
            return CommandResult(Result.FAILED, r.reason or "Reposition: GUIDED refused")
    if math.isfinite(speed) and speed > 0.0:
        r = ctx.apply(ChangeSpeed(float(speed)))
        if not r.ok:
            return r
    target = GuidedTarget(pos_ned_m=pos, yaw_rad=None if math.isnan(yaw) else wrap_pi(yaw))
    return take_target(ctx, target, peer)


@on_command(mavlink.MAV_CMD_DO_CHANGE_SPEED)
def _do_change_speed(ctx: Context, cmd: CommandArgs, peer: Peer) -> CommandResult:
    """DO_CHANGE_SPEED: p1 speed type (0 air, 1 ground: both horizontal here; 2 climb and 3 descent
    are not supported), p2 speed m/s (-1 or -2: no change)."""
    kind, speed = cmd.params[0], cmd.params[1]
    if not (math.isfinite(kind) and math.isfinite(speed)):
        return CommandResult(DENIED, "Change speed: value not finite")
    if kind not in (0.0, 1.0):
        return CommandResult(DENIED, "Change speed: only air/ground speed")
    if speed in (-1.0, -2.0):
        return CommandResult(Result.ACCEPTED)
    if speed <= 0.0 or speed > MAX_SPEED_M_S:
        return CommandResult(DENIED, f"Change speed: {speed:g} m/s out of range")
    return ctx.apply(ChangeSpeed(float(speed)))


# --- POSITION_TARGET_* reports --------------------------------------------------------------------


def _reported_target(ctx: Context, tel: Any) -> GuidedTarget | None:
    """In GUIDED: the target last taken here, else the position controller's target."""
    if tel.mode is not FlightMode.GUIDED:
        return None
    target = _state(ctx).target
    if target is not None:
        return target
    pos = tel.target_pos_ned_m
    return None if pos is None else GuidedTarget(pos_ned_m=tuple(pos))


def _mask_of(t: GuidedTarget) -> int:
    return TypeMask(
        t.pos_ned_m is not None,
        t.vel_ned_m_s is not None,
        t.accel_ned_m_s2 is not None,
        t.yaw_rad is not None,
        t.yaw_rate_rad_s is not None,
    ).encode()


def position_target_local_ned_message(
    ctx: Context, target: GuidedTarget | None = None
) -> Any | None:
    """POSITION_TARGET_LOCAL_NED of `target` or the target in effect (None outside GUIDED)."""
    t = target if target is not None else _reported_target(ctx, telemetry(ctx))
    if t is None:
        return None
    p = t.pos_ned_m or (0.0, 0.0, 0.0)
    v = t.vel_ned_m_s or (0.0, 0.0, 0.0)
    a = t.accel_ned_m_s2 or (0.0, 0.0, 0.0)
    return ctx.mav.position_target_local_ned_encode(
        (ctx.now_us() // 1000) & 0xFFFFFFFF,
        mavlink.MAV_FRAME_LOCAL_NED,
        _mask_of(t),
        p[0],
        p[1],
        p[2],
        v[0],
        v[1],
        v[2],
        a[0],
        a[1],
        a[2],
        t.yaw_rad or 0.0,
        t.yaw_rate_rad_s or 0.0,
    )


def position_target_global_int_message(
    ctx: Context, target: GuidedTarget | None = None
) -> Any | None:
    """POSITION_TARGET_GLOBAL_INT (frame GLOBAL_INT, altitude above MSL), as the one above."""
    tel = telemetry(ctx)
    t = target if target is not None else _reported_target(ctx, tel)
    if t is None:
        return None
    home = home_of(ctx, tel)
    lat, lon, alt = ned_to_global(t.pos_ned_m, home) if t.pos_ned_m is not None else (0.0, 0.0, 0.0)
    v = t.vel_ned_m_s or (0.0, 0.0, 0.0)
    a = t.accel_ned_m_s2 or (0.0, 0.0, 0.0)
    return ctx.mav.position_target_global_int_encode(
        (ctx.now_us() // 1000) & 0xFFFFFFFF,
        mavlink.MAV_FRAME_GLOBAL_INT,
        _mask_of(t),
        round(lat * 1e7),
        round(lon * 1e7),
        alt,
        v[0],
        v[1],
        v[2],
        a[0],
        a[1],
        a[2],
        t.yaw_rad or 0.0,
        t.yaw_rate_rad_s or 0.0,
    )


def poll(ctx: Context, events: Sequence[VehicleEvent] = ()) -> None:
    """Call once per loop pass: reports the target in effect to everyone once a second in GUIDED."""
    st = _state(ctx)
    now = ctx.now_us()
    if now - st.last_report_us < REPORT_INTERVAL_US:
        return
    st.last_report_us = now
    for make in (position_target_local_ned_message, position_target_global_int_message):
        msg = make(ctx)
        if msg is not None:
            ctx.send(msg)
