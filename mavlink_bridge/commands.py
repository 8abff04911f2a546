"""COMMAND_LONG and COMMAND_INT: the dispatcher, and the core MAV_CMD handlers.

Every command is answered with one COMMAND_ACK: UNSUPPORTED for a command nobody registered;
DENIED for bad parameters (NaN where a number is needed, an unknown mode, out of range), which are
never truncated or acted on; the vehicle's own answer otherwise (FAILED / TEMPORARILY_REJECTED with
a STATUSTEXT giving its reason, e.g. "Arm: throttle not low"). A retransmission (confirmation > 0)
of the command last handled for the same peer is answered with the same ACK and not applied again.
Messages a command asks for (REQUEST_MESSAGE, GET_HOME_POSITION, ...) follow its ACK.

Helper C registers MISSION_START, DO_REPOSITION and DO_CHANGE_SPEED in its own modules.
"""

from __future__ import annotations

import logging
from typing import Any

from mavlink_bridge.handlers import (
    COMMAND_HANDLERS,
    CommandArgs,
    Context,
    Peer,
    on_command,
    on_message,
)
from mavlink_bridge.identity import (
    MODE_OF_STANDARD,
    ProtocolVersionMessage,
    autopilot_version,
    available_modes,
    flight_mode_of,
)
from mavlink_bridge.streams import MAX_STREAM_HZ, ROTOR_OF_AP_MOTOR, STREAM_BY_ID
from mavlink_bridge.wire import is_finite, mavlink, to_int
from sitl.inputs import (
    Arm,
    CommandResult,
    Disarm,
    FlightMode,
    InjectMotorFailure,
    Land,
    MotorFailureType,
    Result,
    ReturnToLaunch,
    SetHome,
    SetMode,
    Takeoff,
)

C = mavlink
log = logging.getLogger(__name__)
ARM_FORCE_MAGIC = 2989.0  # MAVProxy / QGC "arm force"
DISARM_FORCE_MAGIC = 21196.0  # ArduPilot: forces arming and disarming
MAX_TAKEOFF_ALT_M = 1000.0
_GLOBAL_AMSL_FRAMES = (C.MAV_FRAME_GLOBAL, C.MAV_FRAME_GLOBAL_INT)
_GLOBAL_REL_FRAMES = (C.MAV_FRAME_GLOBAL_RELATIVE_ALT, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


def denied(reason: str) -> CommandResult:
    return CommandResult(Result.DENIED, reason)


def _now_not_possible(result: CommandResult) -> CommandResult:
    """The vehicle's refusal of a command whose parameters we checked: FAILED (as ArduCopter answers)."""
    if result.result is Result.DENIED:
        return CommandResult(Result.FAILED, result.reason)
    return result


# --- the dispatcher ------------------------------------------------------------------------


@on_message("COMMAND_LONG")
def _command_long(ctx: Context, msg: Any, peer: Peer) -> None:
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    args = CommandArgs(msg.command, params, confirmation=msg.confirmation)
    dispatch(ctx, args, peer, msg.target_component)


@on_message("COMMAND_INT")
def _command_int(ctx: Context, msg: Any, peer: Peer) -> None:
    params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
    args = CommandArgs(msg.command, params, frame=msg.frame, x_int=msg.x, y_int=msg.y, is_int=True)
    dispatch(ctx, args, peer, msg.target_component)


def _key(args: CommandArgs) -> tuple[Any, ...]:
    return (args.command, repr(args.params), args.frame, args.x_int, args.y_int)


def dispatch(ctx: Context, args: CommandArgs, peer: Peer, target_component: int) -> None:
    if target_component not in (0, ctx.compid):
        return  # for another component of this system (a camera, a gimbal): not ours to answer
    link = ctx.link_of(peer)
    last = link.last_command if link is not None else None
    if args.confirmation > 0 and last is not None and last[0] == _key(args):
        result = last[
            1
        ]  # a retransmission of what we just handled: the same answer, not applied again
    else:
        handler = COMMAND_HANDLERS.get(args.command)
        if handler is None:
            result = CommandResult(Result.UNSUPPORTED)
        else:
            try:
                result = handler(ctx, args, peer)
            except Exception:  # a handler bug: answered FAILED and counted, the loop goes on
                log.exception("command %d failed", args.command)
                ctx.handler_errors += 1
                ctx.discard_deferred()  # nothing half-built follows the ACK
                result = CommandResult(Result.FAILED, f"command {args.command}: internal error")
        if result.result is Result.DENIED:
            ctx.errors_comm += 1
        if link is not None:
            link.last_command = (_key(args), result)
    ctx.send(
        ctx.mav.command_ack_encode(
            args.command, result.result.value, 0, 0, peer.sysid, peer.compid
        ),
        peer,
    )
    if not result.ok and result.reason:
        ctx.statustext(result.reason, peer=peer)
    ctx.flush_deferred()


# --- arming, flight --------------------------------------------------------------------------


@on_command(C.MAV_CMD_COMPONENT_ARM_DISARM)
def _arm(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    p1, p2 = args.params[0], args.params[1]
    force = p2 in (ARM_FORCE_MAGIC, DISARM_FORCE_MAGIC)
    if p1 == 1.0:
        return _now_not_possible(ctx.apply(Arm(force=force)))
    if p1 == 0.0:
        return _now_not_possible(ctx.apply(Disarm(force=p2 == DISARM_FORCE_MAGIC)))
    return denied(f"Arm: param1 {p1!r}: expected 0 or 1")


def _relative_alt(ctx: Context, args: CommandArgs, z: float) -> float:
    """An altitude parameter as metres above home, from the COMMAND_INT frame (COMMAND_LONG: relative)."""
    if args.is_int and args.frame in _GLOBAL_AMSL_FRAMES:
        return z - ctx.telemetry().home_alt_m
    return z


@on_command(C.MAV_CMD_NAV_TAKEOFF)
def _takeoff(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    z = args.params[6]
    if not is_finite(z):
        return denied(f"Takeoff: altitude {z!r}: expected a number")
    alt = _relative_alt(ctx, args, z)
    if not 0.0 < alt <= MAX_TAKEOFF_ALT_M:
        return denied(f"Takeoff: altitude {alt:g} m: expected 0..{MAX_TAKEOFF_ALT_M:g}")
    return _now_not_possible(ctx.apply(Takeoff(alt)))


@on_command(C.MAV_CMD_NAV_LAND)
def _land(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    return _now_not_possible(ctx.apply(Land()))


@on_command(C.MAV_CMD_DO_LAND_START)
def _land_start(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    """MAVProxy's `land`. ArduCopter jumps to a mission's landing sequence; we have none: land here."""
    return _now_not_possible(ctx.apply(Land()))


@on_command(C.MAV_CMD_NAV_RETURN_TO_LAUNCH)
def _rtl(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    return _now_not_possible(ctx.apply(ReturnToLaunch()))


@on_command(C.MAV_CMD_NAV_LOITER_UNLIM)
def _loiter(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    return _now_not_possible(ctx.apply(SetMode(FlightMode.LOITER)))


@on_command(C.MAV_CMD_DO_SET_MODE)
def _do_set_mode(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    base = to_int(args.params[0], 0, 255)
    if base is None or not base & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return denied(f"Mode change: base mode {args.params[0]!r} without custom mode")
    mode = flight_mode_of(args.params[1])
    if mode is None:
        return denied(f"Mode change: unknown mode {args.params[1]!r}")
    return _now_not_possible(ctx.apply(SetMode(mode)))


@on_command(C.MAV_CMD_DO_SET_STANDARD_MODE)
def _do_set_standard_mode(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    std = to_int(args.params[0], 0, 255)
    mode = MODE_OF_STANDARD.get(std) if std is not None else None
    if mode is None:
        return denied(f"Mode change: standard mode {args.params[0]!r} not available")
    return _now_not_possible(ctx.apply(SetMode(mode)))


@on_command(C.MAV_CMD_DO_SET_HOME)
def _set_home(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    p = args.params
    if p[0] == 1.0:
        return _now_not_possible(ctx.apply(SetHome(None)))
    if p[0] != 0.0:
        return denied(f"Set home: param1 {p[0]!r}: expected 0 or 1")
    if args.is_int:
        lat, lon = (args.x_int or 0) * 1e-7, (args.y_int or 0) * 1e-7
    else:
        lat, lon = p[4], p[5]
    alt = p[6]
    if not is_finite(lat, lon, alt) or not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return denied(f"Set home: position {lat!r}, {lon!r}, {alt!r} out of range")
    if args.is_int and args.frame in _GLOBAL_REL_FRAMES:
        alt += ctx.telemetry().home_alt_m
    if not -1000.0 <= alt <= 10000.0:
        return denied(f"Set home: altitude {alt:g} m out of range")
    return _now_not_possible(ctx.apply(SetHome(ctx.origin.to_ned(lat, lon, alt))))


# --- failure injection ---------------------------------------------------------------------------


@on_command(C.MAV_CMD_INJECT_FAILURE)
def _inject_failure(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    """MAV_CMD_INJECT_FAILURE (MAVSDK's failure plugin; PX4 acts on it, ArduCopter ignores it):
    param1 the unit (only FAILURE_UNIT_SYSTEM_MOTOR is simulated), param2 the FAILURE_TYPE (OK,
    OFF, STUCK, SLOW; the others UNSUPPORTED), param3 the ArduPilot motor number 1..12 as in the
    ESC telemetry slots (0: all). It writes the vehicle's one per-rotor failure state."""
    unit, ftype, instance = args.params[0], args.params[1], args.params[2]
    if not is_finite(unit, ftype, instance):
        return denied(f"Inject failure: {unit!r}, {ftype!r}, {instance!r} not numbers")
    if unit != C.FAILURE_UNIT_SYSTEM_MOTOR:
        return CommandResult(Result.UNSUPPORTED, f"Inject failure: unit {unit:g} not simulated")
    kind = to_int(ftype, 0, 255)
    if kind is None or kind not in MotorFailureType._value2member_map_:
        return CommandResult(Result.UNSUPPORTED, f"Inject failure: type {ftype:g} not simulated")
    motor = to_int(instance, 0, len(ROTOR_OF_AP_MOTOR))
    if motor is None:
        return denied(f"Inject failure: motor {instance:g} not in 0 (all)..12")
    rotors = ROTOR_OF_AP_MOTOR if motor == 0 else (ROTOR_OF_AP_MOTOR[motor - 1],)
    return _now_not_possible(ctx.apply(InjectMotorFailure(MotorFailureType(kind), rotors)))


# --- messages on request -----------------------------------------------------------------------


@on_command(C.MAV_CMD_GET_HOME_POSITION)
def _get_home(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    home = STREAM_BY_ID[C.MAVLINK_MSG_ID_HOME_POSITION]  # the stream's own message
    ctx.send_after_ack(home.build(ctx, ctx.telemetry()), peer)
    return CommandResult(Result.ACCEPTED)


@on_command(C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)
def _capabilities(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    ctx.send_after_ack(autopilot_version(ctx), peer)
    return CommandResult(Result.ACCEPTED)


def _msg_id(value: float) -> int | None:
    return to_int(value, 0, 2**24 - 1)


@on_command(C.MAV_CMD_REQUEST_MESSAGE)
def _request_message(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    msg_id = _msg_id(args.params[0])
    if msg_id is None:
        return denied(f"Request message: id {args.params[0]!r}: expected a message id")
    if msg_id == C.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        ctx.send_after_ack(autopilot_version(ctx), peer)
    elif msg_id == C.MAVLINK_MSG_ID_AVAILABLE_MODES:
        index = to_int(args.params[1], 0, 255) if is_finite(args.params[1]) else 0
        msgs = available_modes(ctx, index or 0) if index is not None else []
        if not msgs:
            return denied(f"Request message: mode index {args.params[1]!r} out of range")
        for m in msgs:
            ctx.send_after_ack(m, peer)
    elif msg_id == ProtocolVersionMessage.msg_id:
        ctx.send_after_ack(ProtocolVersionMessage(), peer)
    elif msg_id == C.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
        return _get_interval(
            ctx, CommandArgs(C.MAV_CMD_GET_MESSAGE_INTERVAL, (args.params[1],) + (0.0,) * 6), peer
        )
    elif msg_id in STREAM_BY_ID:
        ctx.send_after_ack(STREAM_BY_ID[msg_id].build(ctx, ctx.telemetry()), peer)
    else:
        return CommandResult(Result.UNSUPPORTED, "")
    return CommandResult(Result.ACCEPTED)


@on_command(C.MAV_CMD_REQUEST_PROTOCOL_VERSION)
def _protocol_version(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    ctx.send_after_ack(ProtocolVersionMessage(), peer)
    return CommandResult(Result.ACCEPTED)


@on_command(C.MAV_CMD_SET_MESSAGE_INTERVAL)
def _set_interval(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    msg_id = _msg_id(args.params[0])
    if msg_id is None or msg_id not in STREAM_BY_ID:
        return denied(f"Message interval: message {args.params[0]!r} is not a stream")
    interval_us, target = args.params[1], args.params[2]
    if is_finite(target) and target != 0.0:
        return denied("Message interval: only the requester's link (param3 = 0)")
    if not is_finite(interval_us):
        return denied(f"Message interval: {interval_us!r}: expected microseconds")
    link = ctx.link_of(peer)
    if link is None:
        return CommandResult(Result.FAILED, "Message interval: unknown link")
    if interval_us == -1.0:
        ctx.set_interval(link, msg_id, 0)
    elif interval_us == 0.0:
        ctx.set_interval(link, msg_id, None)
    elif interval_us < 1e6 / MAX_STREAM_HZ or interval_us > 2**31 - 1:
        return denied(f"Message interval: {interval_us:g} us out of range")
    else:
        ctx.set_interval(link, msg_id, max(1, round(interval_us / ctx.dt_us)))
    return CommandResult(Result.ACCEPTED)


@on_command(C.MAV_CMD_GET_MESSAGE_INTERVAL)
def _get_interval(ctx: Context, args: CommandArgs, peer: Peer) -> CommandResult:
    msg_id = to_int(args.params[0], 0, 65535)  # MESSAGE_INTERVAL.message_id is a uint16
    if msg_id is None:
        return denied(f"Message interval: message {args.params[0]!r}: expected a message id")
    link = ctx.link_of(peer)
    if msg_id not in STREAM_BY_ID or link is None:
        interval = 0  # not available
    else:
        ticks = ctx.interval_ticks(link, msg_id)
        interval = ticks * ctx.dt_us if ticks > 0 else -1
    ctx.send_after_ack(ctx.mav.message_interval_encode(msg_id, interval), peer)
    return CommandResult(Result.ACCEPTED)


@on_message("REQUEST_DATA_STREAM")
def _request_data_stream(ctx: Context, msg: Any, peer: Peer) -> None:
    """ArduPilot's stream groups (MAVProxy asks ALL at 4 Hz): the peer's rate for each message in the group."""
    link = ctx.link_of(peer)
    if link is None:
        return
    group, rate_hz = msg.req_stream_id, msg.req_message_rate
    if group != C.MAV_DATA_STREAM_ALL and group not in {s.group for s in STREAM_BY_ID.values()}:
        ctx.refuse(f"Data stream {group}: unknown", peer)
        return
    if rate_hz > MAX_STREAM_HZ:
        rate_hz = MAX_STREAM_HZ
    for msg_id, s in STREAM_BY_ID.items():
        if s.group < 0 or (group != C.MAV_DATA_STREAM_ALL and s.group != group):
            continue
        if msg.start_stop == 0 or rate_hz == 0:
            ctx.set_interval(link, msg_id, 0)
        else:
            ctx.set_interval(link, msg_id, max(1, round(ctx.physics_hz / rate_hz)))
