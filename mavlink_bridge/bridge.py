"""The bridge: one UDP socket, its peers, and the `handlers.Context` that protocol modules use.

What arrives is parsed per peer (a peer is an address: each is its own link, as ArduPilot's serial
ports are), filtered by target, and dispatched to `handlers.MESSAGE_HANDLERS`; COMMAND_LONG and
COMMAND_INT go through `commands.dispatch`. Typed inputs reach the vehicle only through
`apply()` / `set_pilot()`, which tell the run hooks (the recorder) the tick they were applied at.
Nothing that arrives can stop the loop: a handler that raises is caught, logged and counted.

Peers: every `--out` address is a permanent peer (it receives telemetry whether or not it is
heard from); any other address that sends us a valid frame becomes a peer, and is dropped after
`peer_timeout_s` of wall-clock silence. Each peer has its own stream schedule in sim ticks.
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mavlink_bridge import commands, ftp, handlers, identity  # noqa: F401  (commands, ftp, identity register handlers)
from mavlink_bridge.handlers import Peer, PeerLink
from mavlink_bridge.parameters import ParamServer
from mavlink_bridge.streams import DEFAULT_HZ, STREAM_BY_ID, STREAMS, Stream, StreamView
from mavlink_bridge.wire import (
    FrameMessage,
    decode_frame,
    frame_v2,
    make_encoder,
    make_parser,
    mavlink,
    pack,
    payload,
)
from sitl.geo import Home
from sitl.inputs import Command, CommandResult, GcsHeartbeat, PilotInput, Severity, VehicleEvent
from sitl.vehicle.runhooks import RunHooks

log = logging.getLogger(__name__)

MAV_TYPES = {"dodecarotor": mavlink.MAV_TYPE_DODECAROTOR, "hexarotor": mavlink.MAV_TYPE_HEXAROTOR}
_STATUSTEXT_MAX_PER_S = 20  # sim time, all peers together
# polls (autopilot ticks) between calls of the protocol modules' poll() when there are no events
_PROTOCOL_POLL_EVERY = 5
_MAX_DATAGRAMS_PER_POLL = 64  # per autopilot tick: 16,000 a second at 250 Hz
_PARAMS_PER_POLL = 25  # PARAM_VALUE messages of a list download per poll (one autopilot tick)
# telemetry frames due at one tick for one peer share datagrams of at most this many bytes (a
# frame longer than that goes alone): below a 1500-byte Ethernet MTU with IP and UDP headers
DATAGRAM_MAX = 1400


class Bridge:
    """MAVLink endpoint of one vehicle. Implements `mavlink_bridge.handlers.Context`."""

    def __init__(
        self,
        vehicle: Any,
        *,
        listen: tuple[str, int] = ("127.0.0.1", 14555),
        outs: Sequence[tuple[str, int]] = (),
        sysid: int = 1,
        mav_type: str = "dodecarotor",
        hooks: Sequence[RunHooks] = (),
        peer_timeout_s: float = 10.0,
        epoch_us: int | None = None,
        signing: Any = None,  # a mavlink_bridge.signing.Signing: refuse unsigned commanding frames, sign ours
    ) -> None:
        self._pollers = [m.poll for m in PROTOCOL_MODULES if callable(getattr(m, "poll", None))]
        self.vehicle = vehicle
        self.sysid = sysid
        self.compid = mavlink.MAV_COMP_ID_AUTOPILOT1
        self.mav = make_encoder(sysid, self.compid)
        self.signing = signing
        if signing is not None:
            signing.sign_encoder(self.mav)
        self.mav_type = MAV_TYPES[mav_type]
        self.hooks = list(hooks)
        self._out_hooks = [
            (getattr(h, "on_mavlink_frames", None), h.on_mavlink) for h in self.hooks
        ]
        # a hook that keeps a datagram's bytes may decode a frame later: with only such hooks,
        # telemetry packed straight from its fields goes to them without a message object
        self._hooks_want_messages = False
        for h in self.hooks:
            use = getattr(h, "use_mavlink_decoder", None)
            if callable(use):
                use(decode_frame)
            else:
                self._hooks_want_messages = True
        self._bad_packet_hooks = [
            f for h in self.hooks if callable(f := getattr(h, "on_bad_packet", None))
        ]
        self.peer_timeout_s = peer_timeout_s
        self.epoch_us = int(time.time() * 1e6) if epoch_us is None else epoch_us
        home = vehicle.params.home
        self.origin = Home(home.lat_deg, home.lon_deg, home.alt_m)  # the local NED frame's origin
        self.dt_us = vehicle.params.rates.dt_us
        self.physics_hz = vehicle.params.rates.physics_hz
        self.errors_comm = 0  # bad frames and refused inputs (SYS_STATUS errors_comm)
        self.encode_errors = 0
        self.handler_errors = 0
        self.statustext_dropped = 0
        self.messages_in = 0
        self.messages_out = 0
        self._text_window = (0, 0)  # (sim second, texts sent in it)
        self._deferred: list[tuple[Any, Peer | None]] = []  # sent after the COMMAND_ACK being built
        self._last_home: tuple[float, float, float] | None = None
        self._telem: Any = None
        self._telem_tick = -1
        self.stream_hz: dict[str, float] = dict(DEFAULT_HZ)
        # SIM_LINK_LOSS: datagrams dropped each way, from a random stream of the run's seed of its
        # own (spawn key 1000, apart from the vehicle's spawned streams), so a lossy link does not
        # change the gusts; what is dropped never reaches the vehicle, so reruns stay exact
        self.link_loss_pct = 0.0
        self.dropped_in = 0
        self.dropped_out = 0
        self._loss_rng = np.random.default_rng(
            np.random.SeedSequence(int(getattr(vehicle, "seed", 0)), spawn_key=(1000,))
        )
        self.params = ParamServer(self)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self.sock.bind(listen)
        self.sock.setblocking(False)
        self._epoll = select.epoll() if hasattr(select, "epoll") else None
        if self._epoll is not None:
            self._epoll.register(self.sock.fileno(), select.EPOLLIN)
        self._polls = 0
        self._changes = 0  # inputs applied and schedule changes (see change_key)
        self._pending_events: list[VehicleEvent] = []
        self.listen_addr: tuple[str, int] = self.sock.getsockname()[:2]
        self.peers: dict[tuple[str, int], PeerLink] = {}
        self.next_due_min = 0  # the earliest tick at which any peer's stream is due
        for host, port in outs:
            self._add_peer(Peer(host, port), permanent=True)

    # --- Context --------------------------------------------------------------------------

    def now_us(self) -> int:
        return int(self.vehicle.time_us)

    def tick(self) -> int:
        return int(self.vehicle.tick)

    def telemetry(self) -> Any:
        """The vehicle's telemetry at this tick (built once per tick)."""
        tick = self.vehicle.tick
        if tick != self._telem_tick:
            self._telem = self.vehicle.telemetry()
            self._telem_tick = tick
        return self._telem

    def send(self, msg: Any, peer: Peer | None = None) -> None:
        try:
            raw = pack(msg, self.mav)
        except Exception as exc:  # a field that does not fit: counted, reported, never fatal
            self.encode_errors += 1
            log.warning("encoding %s failed: %s", msg.get_type(), exc)
            return
        frames = ((raw, msg),)
        if peer is None:
            for link in self.peers.values():
                self._sendto(raw, link.peer.addr, frames)
        else:
            self._sendto(raw, peer.addr, frames)

    def send_after_ack(self, msg: Any, peer: Peer | None) -> None:
        """Send `msg` right after the COMMAND_ACK of the command being handled (REQUEST_MESSAGE)."""
        self._deferred.append((msg, peer))

    def statustext(
        self, text: str, severity: Severity = Severity.INFO, peer: Peer | None = None
    ) -> None:
        second = self.vehicle.time_us // 1_000_000
        sec, count = self._text_window
        if sec != second:
            sec, count = second, 0
        if count >= _STATUSTEXT_MAX_PER_S:
            self.statustext_dropped += 1
            return
        self._text_window = (sec, count + 1)
        data = text.encode("utf-8", "replace")[:50]
        self.send(self.mav.statustext_encode(int(severity), data), peer)

    def refuse(
        self, reason: str, peer: Peer | None = None, severity: Severity = Severity.WARNING
    ) -> None:
        self.errors_comm += 1
        log.info("refused: %s", reason)
        self.statustext(reason, severity, peer)

    def apply(self, cmd: Command) -> CommandResult:
        self._changes += 1
        result: CommandResult = self.vehicle.handle(cmd)
        tick = self.vehicle.tick
        for h in self.hooks:
            h.on_input(tick, cmd, result)
        return result

    def set_pilot(self, pilot: PilotInput | None, source: str) -> None:
        self._changes += 1
        self.vehicle.set_pilot(pilot)
        tick = self.vehicle.tick
        for h in self.hooks:
            h.on_input(tick, pilot, source)

    # --- sockets and peers ----------------------------------------------------------------

    def set_link_loss(self, pct: float) -> None:
        self.link_loss_pct = pct
        notify = getattr(self.vehicle, "notify", None)
        if notify is not None:  # a fault: an event, so the log and the ground station hear of it
            notify(
                "fault_link_loss", f"SIM_LINK_LOSS: {pct:g} % of packets dropped", Severity.WARNING
            )

    def _lost(self) -> bool:
        """One draw: is this datagram lost? (Callers test `link_loss_pct` first: no draw at 0.)"""
        return self._loss_rng.random() * 100.0 < self.link_loss_pct

    def _sendto(
        self, data: bytes, addr: tuple[str, int], frames: Sequence[tuple[bytes, Any]]
    ) -> None:
        """One datagram to `addr`: `data`, the concatenation of `frames` ((frame bytes, message)
        pairs, in order; a telemetry frame's message is None unless a hook wants one); then, once
        sent, the datagram to the hooks' `on_mavlink_frames` (its frames and `data`), or each
        frame to their `on_mavlink`."""
        if self.link_loss_pct and self._lost():
            self.dropped_out += 1
            return
        try:
            self.sock.sendto(data, addr)
        except OSError:  # an unreachable peer (ICMP), a full buffer: telemetry is best effort
            return
        self.messages_out += len(frames)
        if self.hooks:
            t = self.vehicle.time_us
            for batch, each in self._out_hooks:
                if batch is not None:  # the datagram's frames and bytes in one call
                    batch(t, "out", addr, frames, data)
                else:
                    for raw, msg in frames:
                        each(t, "out", addr, raw, msg)

    def _add_peer(self, peer: Peer, permanent: bool) -> PeerLink:
        link = PeerLink(peer, permanent, make_parser(), last_heard_s=time.monotonic())
        tick = self.vehicle.tick
        for s in STREAMS:
            # in phase: one telemetry snapshot serves every stream due
            link.next_due[s.msg_id] = tick
        self.peers[peer.addr] = link
        self.next_due_min = min(self.next_due_min, tick)
        self._changes += 1
        return link

    def close(self) -> None:
        if self._epoll is not None:
            self._epoll.close()
        self.sock.close()

    def wait_readable(self, timeout_s: float) -> None:
        """Block up to `timeout_s` wall seconds for a datagram (the pacer's sleep, kept responsive)."""
        try:
            select.select([self.sock], [], [], timeout_s)
        except (OSError, ValueError):
            pass

    def poll(self, budget_s: float | None = None) -> None:
        """Read the datagrams waiting, dispatch them, then serve parameter downloads and events.

        At most _MAX_DATAGRAMS_PER_POLL, and (`budget_s`, wall seconds) no longer than the pacer
        allows, so that a flood cannot stop the loop nor, paced, make it fall behind wall time:
        the rest waits in the kernel's buffer (and UDP drops what does not fit, as a radio would).
        """
        sock = self.sock
        deadline = None if budget_s is None else time.perf_counter() + budget_s
        for i in range(_MAX_DATAGRAMS_PER_POLL):
            if deadline is not None and i and time.perf_counter() > deadline:
                break
            # a readiness check without an exception costs a third of a failing recvfrom
            if self._epoll is not None and not self._epoll.poll(0):
                break
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable reported on a later call: ignore
                continue
            self._receive(data, addr[:2])
        events = self.vehicle.drain_events()
        for e in events:
            self._event(e)
        self._polls += 1
        if events:
            self._pending_events.extend(events)
        if self._pending_events or self._polls % _PROTOCOL_POLL_EVERY == 0:
            # helper C's protocols: retries, expiries, MISSION_ITEM_REACHED (every event reaches them)
            events, self._pending_events = self._pending_events, []
            for poll in self._pollers:
                try:
                    poll(self, events)
                except Exception:
                    self.handler_errors += 1
                    log.exception("polling %s failed", getattr(poll, "__module__", poll))
        for link in self.peers.values():
            if link.param_queue:
                self.params.serve_queue(link, _PARAMS_PER_POLL)

    def drop_silent_peers(self) -> None:
        now = time.monotonic()
        for addr in [
            a
            for a, lk in self.peers.items()
            if not lk.permanent and now - lk.last_heard_s > self.peer_timeout_s
        ]:
            log.info("peer %s:%d silent for %.0f s: dropped", addr[0], addr[1], self.peer_timeout_s)
            del self.peers[addr]
            self._changes += 1

    def _receive(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.link_loss_pct and self._lost():
            self.dropped_in += 1
            return
        link = self.peers.get(addr)
        parser = link.parser if link is not None else make_parser()
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # robust parsing should not raise; a frame that makes it do is bad data
            msgs = []
            self._bad_packet(addr, data, "unparsable datagram")
        # a frame never continues in the next datagram: what is left of a cut one is bad data
        if parser.buf_len():
            rest = bytes(parser.buf[parser.buf_index :])
            parser.buf, parser.buf_index, parser.expected_length = bytearray(), 0, 8
            self._bad_packet(addr, rest, "frame cut short at the end of the datagram")
        for msg in msgs:
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                self._bad_packet(
                    addr, bytes(msg.get_msgbuf()), str(getattr(msg, "reason", "bad data"))
                )
                continue
            if mtype.startswith("UNKNOWN"):
                self._bad_packet(
                    addr, bytes(msg.get_msgbuf()), f"unknown message id {msg.get_msgId()}"
                )
                continue
            if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
                continue  # our own messages echoed back by a router
            if link is None:
                link = self._add_peer(
                    Peer(addr[0], addr[1], msg.get_srcSystem(), msg.get_srcComponent()), False
                )
                link.parser = parser
            elif not link.heard or link.peer.sysid != msg.get_srcSystem():
                link.peer = replace(
                    link.peer, sysid=msg.get_srcSystem(), compid=msg.get_srcComponent()
                )
            link.heard = True
            link.last_heard_s = time.monotonic()
            self.messages_in += 1
            if self.hooks:
                t = self.vehicle.time_us
                for h in self.hooks:
                    h.on_mavlink(t, "in", addr, msg.get_msgbuf(), msg)
            if self.signing is not None and (why := self.signing.check(msg)):
                self.refuse(why, link.peer)
                self._tell_bad_packet(addr, bytes(msg.get_msgbuf()), why)
                continue
            self._dispatch(msg, mtype, link)

    def _bad_packet(self, addr: tuple[str, int], raw: bytes, reason: str) -> None:
        """A rejected datagram or frame: counted (SYS_STATUS errors_comm) and told to the hooks."""
        self.errors_comm += 1
        self._tell_bad_packet(addr, raw, reason)

    def _tell_bad_packet(self, addr: tuple[str, int], raw: bytes, reason: str) -> None:
        """`on_bad_packet(time_us, peer, raw, reason)` on each hook that has it (the log records it)."""
        for f in self._bad_packet_hooks:
            try:
                f(self.vehicle.time_us, addr, raw, reason)
            except Exception:  # an observer's failure must not stop the vehicle
                log.exception("on_bad_packet failed")

    def _dispatch(self, msg: Any, mtype: str, link: PeerLink) -> None:
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return  # for another vehicle
        if mtype == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                self.apply(GcsHeartbeat(msg.get_srcSystem()))
            return
        handler = handlers.MESSAGE_HANDLERS.get(mtype)
        if handler is None:
            return  # a message we do not act on (ArduPilot ignores them too)
        try:
            handler(self, msg, link.peer)
        except Exception:  # a handler bug must not stop the vehicle
            self.handler_errors += 1
            self.errors_comm += 1
            log.exception("handler for %s failed", mtype)

    def discard_deferred(self) -> None:
        self._deferred.clear()

    def flush_deferred(self) -> None:
        deferred, self._deferred = self._deferred, []
        for msg, peer in deferred:
            self.send(msg, peer)

    def _event(self, e: VehicleEvent) -> None:
        self.statustext(e.text, e.severity)

    # --- streams --------------------------------------------------------------------------

    def interval_ticks(self, link: PeerLink, msg_id: int) -> int:
        """The peer's interval for a stream in ticks (0: off); cached until set_interval or
        restart_streams (the only ways an override or a default rate changes)."""
        iv = link.intervals.get(msg_id)
        if iv is None:
            if msg_id in link.overrides:
                iv = link.overrides[msg_id]
            else:
                hz = self.stream_hz[STREAM_BY_ID[msg_id].param]
                iv = max(1, round(self.physics_hz / hz)) if hz > 0 else 0
            link.intervals[msg_id] = iv
        return iv

    def set_interval(self, link: PeerLink, msg_id: int, ticks: int | None) -> None:
        """Override one stream for one peer (None: back to the default rate)."""
        if ticks is None:
            link.overrides.pop(msg_id, None)
        else:
            link.overrides[msg_id] = ticks
        link.intervals.pop(msg_id, None)
        tick = self.vehicle.tick
        link.next_due[msg_id] = tick + 1
        self.next_due_min = min(self.next_due_min, tick + 1)
        self._changes += 1

    def restart_streams(self, param: str) -> None:
        """A default rate changed: every peer that follows the default picks it up at the next tick."""
        tick = self.vehicle.tick
        for link in self.peers.values():
            link.intervals.clear()
            for s in STREAMS:
                if s.param == param and s.msg_id not in link.overrides:
                    link.next_due[s.msg_id] = tick + 1
        self.next_due_min = min(self.next_due_min, tick + 1)
        self._changes += 1

    def link_of(self, peer: Peer) -> PeerLink | None:
        return self.peers.get(peer.addr)

    def change_key(self) -> tuple[int, ...]:
        """Changes since which prepared streams are stale: inputs applied, schedules, counters."""
        return (self._changes, self.errors_comm, self.handler_errors, self.encode_errors)

    def prepare(self) -> Prepared | None:
        """Build (not send) the streams due at this tick: the costly part of `publish`, which a
        paced loop does before it waits for the tick's wall time (None: nothing is due)."""
        tick = self.vehicle.tick
        if tick < self.next_due_min:
            return None
        next_min = tick + self.physics_hz
        if not self.peers:  # a peer that appears is due at once (_add_peer)
            return Prepared(tick, self.change_key(), [], [], next_min, self._last_home, None)
        t = StreamView(self)  # the full telemetry only if a stream due reads beyond it
        home = t.home_ned_m  # the origin is fixed: home moves only with the vehicle's NED home
        home_msg = None
        if home != self._last_home and self._last_home is not None:
            home_msg = self._build(STREAM_BY_ID[mavlink.MAVLINK_MSG_ID_HOME_POSITION], t)
        built: dict[int, tuple[Built | None, list[tuple[str, int]]]] = {}
        updates: list[tuple[dict[int, int], dict[int, int]]] = []
        off = tick + self.physics_hz  # a stream that is off: look again in a second
        build = self._build
        for link in self.peers.values():
            nd = link.next_due
            intervals = link.intervals
            addr = link.peer.addr
            changes: dict[int, int] = {}
            for msg_id, due in nd.items():
                if due > tick:
                    if due < next_min:
                        next_min = due
                    continue
                interval = intervals.get(msg_id)
                if interval is None:
                    interval = self.interval_ticks(link, msg_id)
                if interval <= 0:
                    changes[msg_id] = off
                    continue
                entry = built.get(msg_id)
                if entry is None:
                    built[msg_id] = (build(STREAM_BY_ID[msg_id], t), [addr])
                else:
                    entry[1].append(addr)
                due += interval
                if due <= tick:
                    due = tick + interval
                changes[msg_id] = due
                if due < next_min:
                    next_min = due
            if changes:
                updates.append((nd, changes))
        return Prepared(
            tick, self.change_key(), list(built.values()), updates, next_min, home, home_msg
        )

    def publish(self, prepared: Prepared | None = None) -> None:
        """Send every stream that is due at this tick, to each peer on its own schedule; from
        `prepared` (this tick's `prepare()`) unless an input or a schedule changed since.

        Each frame is framed once (sequence number and signature in build order) and the frames
        for one peer leave in as few datagrams as DATAGRAM_MAX allows, in that order (several
        frames to a datagram, as ArduPilot sends them: every MAVLink parser reads them in turn)."""
        tick = self.vehicle.tick
        if tick < self.next_due_min:
            return
        if prepared is None or prepared.tick != tick or prepared.key != self.change_key():
            prepared = self.prepare()
            if prepared is None:
                return
        self._last_home = prepared.home
        for nd, changes in prepared.updates:
            nd.update(changes)
        self.next_due_min = prepared.next_min
        sends = prepared.sends
        if prepared.home_msg is not None:
            sends = [(prepared.home_msg, [lk.peer.addr for lk in self.peers.values()]), *sends]
        out: dict[tuple[str, int], list[tuple[bytes, Any]]] = {}
        mav, want_msgs = self.mav, self._hooks_want_messages
        for b, addrs in sends:
            if b is None:
                continue
            name, msg_id, crc_extra, pl, msg = b
            if pl is not None:
                raw = frame_v2(mav, msg_id, crc_extra, pl)
                if msg is None and want_msgs:  # only an observer needs a message object
                    msg = FrameMessage(name, raw)
            else:
                try:
                    raw = pack(msg, mav)
                except Exception as exc:
                    self.encode_errors += 1
                    log.warning("encoding %s failed: %s", name, exc)
                    continue
            for addr in addrs:
                frames = out.get(addr)
                if frames is None:
                    out[addr] = [(raw, msg)]
                else:
                    frames.append((raw, msg))
        for addr, frames in out.items():
            self._send_frames(addr, frames)

    def _send_frames(self, addr: tuple[str, int], frames: list[tuple[bytes, Any]]) -> None:
        """`frames` to `addr` in order, as few datagrams of at most DATAGRAM_MAX bytes as fit."""
        if len(frames) == 1:
            raw = frames[0][0]
            self._sendto(raw, addr, frames)
            return
        start, size = 0, 0
        for i, (raw, _) in enumerate(frames):
            n = len(raw)
            if size + n > DATAGRAM_MAX and i > start:
                part = frames[start:i]
                self._sendto(b"".join([f[0] for f in part]), addr, part)
                start, size = i, 0
            size += n
        part = frames[start:] if start else frames
        self._sendto(b"".join([f[0] for f in part]), addr, part)

    def _build(self, stream: Stream, t: Any) -> Built | None:
        """The stream's message ready to frame (see `Built`), or None if it failed."""
        try:
            if stream.packer is not None:  # straight from the fields: no pymavlink object
                pl = stream.packer(*stream.fields(self, t))  # type: ignore[misc]
                return (stream.name, stream.msg_id, stream.crc_extra, pl, None)
            msg = stream.build(self, t)
            p = payload(msg)
            if p is None:
                return (stream.name, stream.msg_id, 0, None, msg)
            return (stream.name, p[0], p[1], p[2], msg)
        except Exception as exc:
            self.encode_errors += 1
            log.warning("building %s failed: %s", stream.name, exc)
            return None


# A stream's message built, not yet framed: (message name, id, CRC extra, payload, pymavlink
# message). The payload is None where pymavlink's own pack frames the message; the message is
# None where the payload was packed straight from the stream's fields (the hooks then get a
# wire.FrameMessage of the frame).
Built = tuple[str, int, int, "bytes | None", Any]


@dataclass(slots=True)
class Prepared:
    """The streams of one tick, built: what `Bridge.publish` sends and the schedule it leaves."""

    tick: int
    key: tuple[int, ...]  # Bridge.change_key() when built
    sends: list[tuple[Built | None, list[tuple[str, int]]]]  # (built message, peer addresses)
    updates: list[tuple[dict[int, int], dict[int, int]]]  # (a peer's next_due, its new entries)
    next_min: int
    home: Any  # the vehicle's NED home when built
    home_msg: Built | None  # HOME_POSITION to every peer (home moved), or None


def _import_optional_protocols() -> list[Any]:
    """Helper C's protocol modules (missions, guided targets, pilot input), those that exist."""
    import importlib

    mods = []
    for name in ("missions", "guided", "pilot"):
        try:
            mods.append(importlib.import_module(f"mavlink_bridge.{name}"))
        except ModuleNotFoundError as exc:
            if exc.name != f"mavlink_bridge.{name}":
                log.exception(
                    "mavlink_bridge.%s could not be imported: its protocol is not served", name
                )
        except Exception:  # a broken protocol module must not take the whole bridge down
            log.exception(
                "mavlink_bridge.%s could not be imported: its protocol is not served", name
            )
    return mods


PROTOCOL_MODULES: list[Any] = _import_optional_protocols()
