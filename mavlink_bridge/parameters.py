"""The parameter protocol: PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by name or index), PARAM_SET.

The table is the vehicle's `param_table()` plus the bridge's own stream-rate parameters (`SR_*`,
Hz, 0 = off: the default rate of each stream for every peer that has not asked otherwise). It is
fixed at start-up, so indices 0..N-1 and param_count stay right for the whole run; it is sorted by
name. Values go out as floats (MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT), typed INT32 or REAL32.

PARAM_SET is validated (finite, whole for an integer, within the range) before it reaches the
vehicle: an accepted value is echoed to every peer; a refused one is answered with a PARAM_VALUE
holding the unchanged value and a STATUSTEXT giving the reason; an unknown name gets a STATUSTEXT
only. A list download is paced over the loop's polls so that a slow client does not lose half of it.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from mavlink_bridge.handlers import Context, Peer, PeerLink, on_message
from mavlink_bridge.pilot import MODE_SWITCH_DEFAULTS, set_switch_param, switch_param
from mavlink_bridge.streams import DEFAULT_HZ, MAX_STREAM_HZ, STREAMS
from mavlink_bridge.wire import mavlink
from sitl.inputs import ParamInfo, SetParam, Severity
from sitl.vehicle.simparams import SENSOR_FAULT_BY_NAME, fault_text

log = logging.getLogger(__name__)
_FLOAT32_MAX = 3.4028234663852886e38


LINK_LOSS_PARAM = "SIM_LINK_LOSS"  # the bridge's own: the link is the bridge's business


def _name_of(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]


class ParamServer:
    def __init__(self, bridge: Context) -> None:
        self.bridge = bridge
        infos: dict[str, ParamInfo] = {}
        for info in bridge.vehicle.param_table():
            if not 0 < len(info.name) <= 16 or info.name in infos:
                log.warning(
                    "vehicle parameter %r: not a valid MAVLink name, or a duplicate: left out",
                    info.name,
                )
                continue
            infos[info.name] = info
        self.own: set[str] = set()

        def own(name: str, default: float, is_int: bool, hi: float, text: str) -> None:
            """A parameter the bridge keeps itself, unless the vehicle has one of that name."""
            if name not in infos:
                infos[name] = ParamInfo(name, default, is_int, 0.0, hi, text)
                self.own.add(name)

        for name, hz in DEFAULT_HZ.items():
            own(name, hz, False, MAX_STREAM_HZ, "default rate of a telemetry stream (Hz, 0 off)")
        own(
            LINK_LOSS_PARAM,
            0.0,
            False,
            100.0,
            "simulated link loss: percentage of datagrams dropped each way",
        )
        for name, default in MODE_SWITCH_DEFAULTS.items():
            if name == "FLTMODE_CH":
                own(name, default, True, 18.0, "RC channel of the flight-mode switch (0: none)")
            else:
                own(
                    name,
                    default,
                    True,
                    255.0,
                    f"flight mode of switch position {name[-1]} (ArduCopter number)",
                )
        self.names: list[str] = sorted(infos)
        self.info = infos
        self.index = {n: i for i, n in enumerate(self.names)}
        self.changed: dict[str, float] = {}  # set over MAVLink this run (for --save-params)

    def value(self, name: str) -> float:
        if name == LINK_LOSS_PARAM and name in self.own:
            return self.bridge.link_loss_pct
        if name in MODE_SWITCH_DEFAULTS and name in self.own:
            return switch_param(self.bridge, name)
        if name in self.own:
            return self.bridge.stream_hz[name]
        v = self.bridge.vehicle.get_param(name)
        return self.info[name].value if v is None else float(v)

    def param_value(self, name: str) -> Any:
        info = self.info[name]
        v = self.value(name)
        if not math.isfinite(v) or abs(v) > _FLOAT32_MAX:
            v = math.copysign(_FLOAT32_MAX, v) if math.isinf(v) else 0.0
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if info.is_int else mavlink.MAV_PARAM_TYPE_REAL32
        return self.bridge.mav.param_value_encode(
            name.encode(), v, ptype, len(self.names), self.index[name]
        )

    def serve_queue(self, link: PeerLink, n: int) -> None:
        q = link.param_queue
        for _ in range(min(n, len(q))):
            self.bridge.send(self.param_value(self.names[q.popleft()]), link.peer)

    def set(self, name: str, value: float, peer: Peer | None) -> bool:
        """Validate and apply a PARAM_SET (also used for --save-params files); True if accepted."""
        b = self.bridge
        info = self.info.get(name)
        if info is None:
            b.refuse(f"PARAM_SET: unknown parameter {name}"[:50], peer)
            return False
        reason = ""
        if not math.isfinite(value):
            reason = f"{name}: {value!r} is not a number"
        elif info.is_int and value != math.floor(value):
            reason = f"{name}: {value:g} is not a whole number"
        elif not info.min_value <= value <= info.max_value:
            reason = f"{name}: {value:g} not in {info.min_value:g}..{info.max_value:g}"
        elif name == LINK_LOSS_PARAM and name in self.own:
            b.set_link_loss(float(value))
        elif name in MODE_SWITCH_DEFAULTS and name in self.own:
            reason = set_switch_param(b, name, float(value))
        elif name in self.own:
            b.stream_hz[name] = float(value)
            b.restart_streams(name)
        else:
            r = b.apply(SetParam(name, float(value)))
            if not r.ok:
                reason = r.reason or f"{name}: refused"
        if reason:
            if peer is not None:
                b.send(
                    self.param_value(name), peer
                )  # the unchanged value first: clients wait for it
            b.refuse(reason[:50], peer)
            return False
        self.changed[name] = self.value(name)
        b.send(self.param_value(name))
        if name in SENSOR_FAULT_BY_NAME:  # a sensor fault: told to every peer, as events are
            b.statustext(fault_text(name, float(value)), Severity.WARNING)
        return True


@on_message("PARAM_REQUEST_LIST")
def _request_list(ctx: Context, msg: Any, peer: Peer) -> None:
    link = ctx.link_of(peer)
    if link is not None:
        link.param_queue.clear()
        link.param_queue.extend(range(len(ctx.params.names)))


@on_message("PARAM_REQUEST_READ")
def _request_read(ctx: Context, msg: Any, peer: Peer) -> None:
    ps = ctx.params
    if msg.param_index >= 0:
        if msg.param_index < len(ps.names):
            ctx.send(ps.param_value(ps.names[msg.param_index]), peer)
        return
    name = _name_of(msg.param_id)
    if name in ps.info:
        ctx.send(ps.param_value(name), peer)


@on_message("PARAM_SET")
def _param_set(ctx: Context, msg: Any, peer: Peer) -> None:
    if msg.target_component not in (0, ctx.compid):
        return
    ctx.params.set(_name_of(msg.param_id), float(msg.param_value), peer)


__all__ = ["ParamServer", "STREAMS"]
