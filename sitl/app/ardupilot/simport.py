"""The physics side's own MAVLink port in a JSON backend run: our SIM_* parameters (wind,
turbulence, rotor faults, battery) read and set by any MAVLink client while ArduCopter flies.

It is a separate system, so that it never mixes with ArduCopter's: sysid 101 + N by default
(N the instance; ArduCopter's own vehicles are 1.., ground stations 255), HEARTBEAT as
MAV_TYPE_ONBOARD_CONTROLLER with MAV_AUTOPILOT_INVALID (a ground station shows no vehicle for
it), on udp:127.0.0.1:14555 + 10 N (the port our own runs listen on). It answers
PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET for the SIM_* parameters only (a PARAM_SET
out of range or of another name is refused: PARAM_VALUE with the value unchanged and a
STATUSTEXT saying why, as ArduPilot answers a refused set), and COMMAND_LONG with
UNSUPPORTED. Every accepted set is a `SetParam` input of the vehicle at its tick (the recorder
logs it, `rerun` applies it at the same tick). Heartbeats go every wall second to the peers
heard from and the --out addresses.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from typing import Any

from mavlink_bridge.wire import make_encoder, make_parser, mavlink
from sitl.inputs import CommandResult, SetParam
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.simparams import SIM_PARAMS

LISTEN_PORT = 14555  # + 10 per instance
SYSID_BASE = 101  # + the instance
_NAMES = tuple(p[0] for p in SIM_PARAMS)
_IS_INT = {p[0]: p[1] for p in SIM_PARAMS}
_FLOAT = mavlink.MAV_PARAM_TYPE_REAL32
_INT = mavlink.MAV_PARAM_TYPE_INT32


class SimPort:
    """The SIM_* parameters of `vehicle()` over MAVLink (module docstring)."""

    def __init__(
        self,
        vehicle: Callable[[], Vehicle],
        instance: int = 0,
        sysid: int | None = None,
        outs: tuple[tuple[str, int], ...] = (),
        on_input: Callable[[int, Any, Any], None] | None = None,
        host: str = "127.0.0.1",
    ) -> None:
        self._vehicle = vehicle
        self.sysid = SYSID_BASE + instance if sysid is None else sysid
        self._enc = make_encoder(self.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1)
        self._parser = make_parser()
        self._on_input = on_input
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, LISTEN_PORT + 10 * instance))
        self.sock.setblocking(False)
        self.addr: tuple[str, int] = self.sock.getsockname()
        self._peers: set[tuple[str, int]] = set(outs)
        self._next_hb = 0.0
        self.sets = 0  # accepted PARAM_SETs
        self.refused = 0

    def poll(self) -> None:
        """Answer what has arrived; a heartbeat when one is due (wall time)."""
        now = time.monotonic()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            hb = self._enc.heartbeat_encode(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE,
            )  # fmt: skip
            for peer in self._peers:
                self._send(hb, peer)
        while True:
            try:
                data, peer = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self._peers.add(peer)
            for msg in self._parser.parse_buffer(data) or []:
                self._handle(msg, peer)

    def _send(self, msg: Any, peer: tuple[str, int]) -> None:
        try:
            self.sock.sendto(msg.pack(self._enc), peer)
        except OSError:
            pass

    def _value(self, name: str) -> Any:
        v = self._vehicle().get_param(name)
        return self._enc.param_value_encode(
            name.encode(),
            float(v if v is not None else math.nan),
            _INT if _IS_INT[name] else _FLOAT,
            len(_NAMES),
            _NAMES.index(name),
        )

    def _handle(self, msg: Any, peer: tuple[str, int]) -> None:
        kind = msg.get_type()
        mine = getattr(msg, "target_system", self.sysid) in (self.sysid, 0)
        if kind == "PARAM_REQUEST_LIST" and mine:
            for name in _NAMES:
                self._send(self._value(name), peer)
        elif kind == "PARAM_REQUEST_READ" and mine:
            name = _name(msg.param_id)
            if msg.param_index >= 0 and msg.param_index < len(_NAMES):
                name = _NAMES[msg.param_index]
            if name in _NAMES:
                self._send(self._value(name), peer)
        elif kind == "PARAM_SET" and mine:
            name = _name(msg.param_id)
            if name not in _NAMES:
                self.refused += 1
                self._text(f"{name}: not a SIM_ parameter of this port", peer)
                return
            v = self._vehicle()
            item = SetParam(name, float(msg.param_value))
            result = v.handle(item)
            if self._on_input is not None:
                self._on_input(v.tick, item, result)  # refused ones too: rerun checks answers
            if isinstance(result, CommandResult) and result.ok:
                self.sets += 1
            else:
                self.refused += 1
                self._text(getattr(result, "reason", "") or f"{name}: refused", peer)
            self._send(self._value(name), peer)
        elif kind == "COMMAND_LONG" and mine:
            self._send(
                self._enc.command_ack_encode(
                    msg.command,
                    mavlink.MAV_RESULT_UNSUPPORTED,
                    0,
                    0,
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                ),  # fmt: skip
                peer,
            )

    def _text(self, text: str, peer: tuple[str, int]) -> None:
        self._send(self._enc.statustext_encode(mavlink.MAV_SEVERITY_WARNING, text.encode()), peer)

    def close(self) -> None:
        self.sock.close()


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return str(raw).split("\x00", 1)[0].strip()
