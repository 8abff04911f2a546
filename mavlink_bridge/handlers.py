"""How the bridge dispatches what arrives: one registry for messages, one for MAV_CMD commands.

A protocol module (heartbeat, parameters, missions, guided targets, pilot input, ...) registers
its handlers at import time:

    @on_message("MISSION_COUNT")
    def _mission_count(ctx: Context, msg, peer: Peer) -> None: ...

    @on_command(mavutil.mavlink.MAV_CMD_MISSION_START)
    def _start(ctx: Context, cmd: CommandArgs, peer: Peer) -> CommandResult: ...

A message handler answers on the wire itself (through `ctx`); a command handler returns a
`sitl.inputs.CommandResult` and the command dispatcher sends the COMMAND_ACK (and, for a refusal,
the STATUSTEXT with its reason). Handlers never raise on bad input: they refuse it with
`ctx.refuse(...)`, which answers and counts it. Typed inputs reach the vehicle only through
`ctx.apply(...)`, so that every input is recorded with its tick (for re-simulation).

This module lies below every protocol module (only `geo` is lower): the bridge (`bridge.Bridge`)
implements `Context`, and the protocol modules (commands, parameters, streams, ...) type against
`Context` and `PeerLink` here, never against the bridge, so that imports go one way
(bridge -> protocol modules -> handlers).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from sitl.geo import Home
from sitl.inputs import Command, CommandResult, ParamInfo, PilotInput, Severity


@dataclass(frozen=True, slots=True)
class Peer:
    """A MAVLink peer: where its datagrams came from, and who it says it is."""

    host: str
    port: int
    sysid: int = 0
    compid: int = 0

    @property
    def addr(self) -> tuple[str, int]:
        return (self.host, self.port)


@dataclass(frozen=True, slots=True)
class CommandArgs:
    """A COMMAND_LONG or COMMAND_INT, its fields validated as far as the frame goes.

    params 1-7 as floats (for COMMAND_INT, x and y arrive as the integers of params 5 and 6,
    kept exact in `x_int`, `y_int`); `frame` is the COMMAND_INT frame (None for COMMAND_LONG).
    """

    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0
    frame: int | None = None
    x_int: int | None = None
    y_int: int | None = None
    is_int: bool = False


@dataclass(slots=True)
class PeerLink:
    """One link: where it is, its parser, its stream schedule (sim ticks), its parameter download queue."""

    peer: Peer
    permanent: bool
    parser: Any  # a pymavlink MAVLink parser of this peer's datagrams
    last_heard_s: float = 0.0  # time.monotonic() of the last valid frame (wall clock)
    heard: bool = False
    overrides: dict[int, int] = field(default_factory=dict)  # msg id -> interval ticks (0: off)
    next_due: dict[int, int] = field(default_factory=dict)  # msg id -> tick
    intervals: dict[int, int] = field(default_factory=dict)  # msg id -> interval ticks, cached
    param_queue: deque[int] = field(default_factory=deque)
    last_command: tuple[Any, CommandResult] | None = None  # (key, answer), for retransmissions


class ParamTable(Protocol):
    """The parameter table the handlers see (`parameters.ParamServer` implements it)."""

    names: list[str]  # sorted: a name's index is its MAVLink param_index
    info: dict[str, ParamInfo]

    def value(self, name: str) -> float: ...

    def param_value(self, name: str) -> Any:
        """The PARAM_VALUE message of one parameter."""
        ...

    def serve_queue(self, link: PeerLink, n: int) -> None:
        """Send up to `n` PARAM_VALUE messages of the link's list download."""
        ...

    def set(self, name: str, value: float, peer: Peer | None) -> bool:
        """Validate and apply a PARAM_SET; True if accepted."""
        ...


class Context(Protocol):
    """What a handler, a stream builder or the parameter server may use. The bridge implements it."""

    vehicle: Any  # sitl.Vehicle
    mav: Any  # a pymavlink MAVLink encoder (ardupilotmega, MAVLink 2): ctx.mav.<name>_encode(...)
    sysid: int  # our MAVLink system id
    compid: int  # our component id (MAV_COMP_ID_AUTOPILOT1)
    mav_type: int  # HEARTBEAT.type (MAV_TYPE_DODECAROTOR by default)
    epoch_us: int  # UNIX time of sim time 0 (us): SYSTEM_TIME.time_unix_usec
    origin: Home  # the local NED frame's origin
    dt_us: int  # physics tick (us)
    physics_hz: int  # physics ticks a second
    stream_hz: dict[str, float]  # SR_* parameter -> default rate of its streams (Hz, 0 off)
    link_loss_pct: float  # SIM_LINK_LOSS: datagrams dropped each way (%)
    errors_comm: int  # bad frames and refused inputs (SYS_STATUS errors_comm)
    handler_errors: int  # handlers that raised (SYS_STATUS errors_count1: expected 0)
    encode_errors: int  # messages that could not be encoded (SYS_STATUS errors_count2)

    @property
    def params(self) -> ParamTable:
        """The parameter table (the vehicle's and the bridge's own)."""
        ...

    def now_us(self) -> int:
        """Sim time of the current tick (microseconds)."""
        ...

    def telemetry(self) -> Any:
        """The vehicle's `VehicleTelemetry` at this tick (built once per tick)."""
        ...

    def send(self, msg: Any, peer: Peer | None = None) -> None:
        """Send an encoded message to one peer (None: every peer and --out address)."""
        ...

    def send_after_ack(self, msg: Any, peer: Peer | None) -> None:
        """Send `msg` right after the COMMAND_ACK of the command being handled."""
        ...

    def discard_deferred(self) -> None:
        """Forget what `send_after_ack` queued (a command handler failed half-way)."""
        ...

    def flush_deferred(self) -> None:
        """Send what `send_after_ack` queued, in order."""
        ...

    def statustext(
        self, text: str, severity: Severity = Severity.INFO, peer: Peer | None = None
    ) -> None:
        """STATUSTEXT (rate-limited by the bridge); at most 50 characters are sent."""
        ...

    def refuse(
        self, reason: str, peer: Peer | None = None, severity: Severity = Severity.WARNING
    ) -> None:
        """Count a refused input and tell the peer why (STATUSTEXT)."""
        ...

    def apply(self, cmd: Command) -> CommandResult:
        """Hand a typed input to the vehicle at the current tick (recorded); return its answer."""
        ...

    def set_pilot(self, pilot: PilotInput | None, source: str) -> None:
        """Hand the pilot input in effect to the vehicle (recorded); source "manual_control" or "rc"."""
        ...

    def link_of(self, peer: Peer) -> PeerLink | None:
        """The link of a peer we know (None: not a peer)."""
        ...

    def interval_ticks(self, link: PeerLink, msg_id: int) -> int:
        """The peer's interval for a stream in ticks (0: off)."""
        ...

    def set_interval(self, link: PeerLink, msg_id: int, ticks: int | None) -> None:
        """Override one stream for one peer (None: back to the default rate)."""
        ...

    def restart_streams(self, param: str) -> None:
        """A default rate (SR_* parameter) changed: the peers that follow it pick it up."""
        ...

    def set_link_loss(self, pct: float) -> None:
        """SIM_LINK_LOSS: drop `pct` % of the datagrams each way from now on."""
        ...


MessageHandler = Callable[[Context, Any, Peer], None]
CommandHandler = Callable[[Context, CommandArgs, Peer], CommandResult]

MESSAGE_HANDLERS: dict[str, MessageHandler] = {}
COMMAND_HANDLERS: dict[int, CommandHandler] = {}


def on_message(msg_type: str) -> Callable[[MessageHandler], MessageHandler]:
    def register(fn: MessageHandler) -> MessageHandler:
        if msg_type in MESSAGE_HANDLERS:
            raise RuntimeError(f"two handlers for {msg_type}")
        MESSAGE_HANDLERS[msg_type] = fn
        return fn

    return register


def on_command(command_id: int) -> Callable[[CommandHandler], CommandHandler]:
    def register(fn: CommandHandler) -> CommandHandler:
        if command_id in COMMAND_HANDLERS:
            raise RuntimeError(f"two handlers for MAV_CMD {command_id}")
        COMMAND_HANDLERS[command_id] = fn
        return fn

    return register
