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
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from sitl.inputs import Command, CommandResult, PilotInput, Severity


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


class Context(Protocol):
    """What a handler may use. The bridge implements it."""

    vehicle: Any  # sitl.Vehicle
    mav: Any  # a pymavlink MAVLink encoder (ardupilotmega, MAVLink 2): ctx.mav.<name>_encode(...)

    def now_us(self) -> int:
        """Sim time of the current tick (microseconds)."""
        ...

    def send(self, msg: Any, peer: Peer | None = None) -> None:
        """Send an encoded message to one peer (None: every peer and --out address)."""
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
