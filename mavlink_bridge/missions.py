"""The MAVLink mission protocol, as ArduCopter speaks it (item 0 is home).

Upload: the client sends MISSION_COUNT(count); the vehicle asks for each item in turn with
MISSION_REQUEST_INT, the client answers with MISSION_ITEM_INT (the legacy MISSION_ITEM is accepted
too), and after the last item the vehicle answers MISSION_ACK. Item 0 is home, as ArduPilot keeps
it: whatever is uploaded as item 0 is not flown; items 1..N become the mission. An item is checked
as it arrives (command the executor knows, frame, finite numbers, latitude and longitude in
range): a bad one ends the upload at once with the MISSION_ACK error that names the field. A
request that goes unanswered is sent again after RETRY_S of wall-clock time (the client's pace,
not the simulation's), at most MAX_RETRIES times; then the upload is cancelled
(MAV_MISSION_OPERATION_CANCELLED). A repeated MISSION_COUNT from the same peer restarts the upload;
another peer's is DENIED while one is in progress. MISSION_COUNT 0 (or 1: home only) clears.

Download: MISSION_REQUEST_LIST -> MISSION_COUNT(N + 1); MISSION_REQUEST_INT(seq) ->
MISSION_ITEM_INT, MISSION_REQUEST(seq) -> MISSION_ITEM; seq 0 is the current home (frame GLOBAL,
altitude above MSL), items 1..N come back exactly as they were uploaded.

Fence and rally: this vehicle keeps neither as a list (its geofence is parameters), so an upload is
answered with MISSION_ACK MAV_MISSION_UNSUPPORTED and a download with MISSION_COUNT 0, both
carrying the mission_type asked for; MISSION_CLEAR_ALL of them is ACCEPTED (nothing to clear).

Progress: MISSION_ITEM_REACHED for each "mission_item_reached" event of the vehicle (its value is
the seq), MISSION_CURRENT when the current item changes and on MISSION_SET_CURRENT, and
`mission_current_message()` for the 1 Hz stream (seq, total = N, mission_state, mission_mode).
MAV_CMD_MISSION_START (param1 first item, 0 = from the start) hands `StartMission` to the vehicle.

Positions become local NED about home on the local tangent plane of `guided.py`. A zero latitude
and longitude (MAVProxy and QGC write them for NAV_TAKEOFF and "land here") and a zero altitude on
a waypoint keep the previous item's position or altitude, as ArduPilot reads them.
"""

from __future__ import annotations

import enum
import math
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.guided import (
    GLOBAL_FRAMES,
    MAX_ALT_M,
    Home,
    TargetError,
    addressed_to_us,
    check_latlon,
    current_home,
    global_position,
    guided_waypoint,
    home_of,
    telemetry,
)
from mavlink_bridge.handlers import (
    COMMAND_HANDLERS,
    CommandArgs,
    Context,
    Peer,
    on_command,
    on_message,
)
from sitl.inputs import (
    ClearMission,
    CommandResult,
    FlightMode,
    MissionCommand,
    MissionItem,
    Result,
    SetMissionCurrent,
    StartMission,
    UploadMission,
    VehicleEvent,
)


class MissionType(enum.IntEnum):
    """MAV_MISSION_TYPE numbers."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class Ack(enum.IntEnum):
    """MAV_MISSION_RESULT numbers used here."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


MAX_ITEMS = 700  # items 1..N; ArduCopter keeps about this many in SITL storage
RETRY_S = 1.0
MAX_RETRIES = 5
UINT16_MAX = 65535

NAV_WITH_POSITION = (
    MissionCommand.NAV_WAYPOINT,
    MissionCommand.NAV_LOITER_UNLIM,
    MissionCommand.NAV_LOITER_TIME,
    MissionCommand.NAV_LAND,
    MissionCommand.NAV_TAKEOFF,
)


class MissionError(ValueError):
    """An item that cannot be taken: `ack` is the MISSION_ACK result, the message the reason."""

    def __init__(self, ack: Ack, reason: str) -> None:
        super().__init__(reason)
        self.ack = ack


@dataclass(frozen=True, slots=True)
class WireItem:
    """A mission item as MISSION_ITEM_INT carries it: x, y are degE7 for global frames."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0

    @classmethod
    def from_msg(cls, msg: Any, is_int: bool) -> WireItem:
        """From a MISSION_ITEM_INT (`is_int`) or a legacy MISSION_ITEM (x, y: float degrees)."""
        if is_int:
            x, y = int(msg.x), int(msg.y)
        else:
            scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1.0
            if not math.isfinite(msg.x):
                raise MissionError(Ack.INVALID_PARAM5_X, f"Mission: item {msg.seq} x not finite")
            if not math.isfinite(msg.y):
                raise MissionError(Ack.INVALID_PARAM6_Y, f"Mission: item {msg.seq} y not finite")
            x, y = round(msg.x * scale), round(msg.y * scale)
        return cls(
            int(msg.seq),
            int(msg.frame),
            int(msg.command),
            int(msg.current),
            int(msg.autocontinue),
            float(msg.param1),
            float(msg.param2),
            float(msg.param3),
            float(msg.param4),
            x,
            y,
            float(msg.z),
        )

    def encode(self, mav: Any, peer: Peer, is_int: bool) -> Any:
        """MISSION_ITEM_INT (`is_int`) or MISSION_ITEM addressed to `peer`."""
        if is_int:
            return mav.mission_item_int_encode(
                peer.sysid,
                peer.compid,
                self.seq,
                self.frame,
                self.command,
                self.current,
                self.autocontinue,
                self.param1,
                self.param2,
                self.param3,
                self.param4,
                self.x,
                self.y,
                self.z,
                MissionType.MISSION,
            )
        scale = 1e-7 if self.frame in GLOBAL_FRAMES else 1.0
        return mav.mission_item_encode(
            peer.sysid,
            peer.compid,
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x * scale,
            self.y * scale,
            self.z,
            MissionType.MISSION,
        )


def home_item(home: Home) -> WireItem:
    """Item 0 as ArduPilot sends it: NAV_WAYPOINT at the current home, frame GLOBAL, above MSL."""
    return WireItem(
        0,
        mavlink.MAV_FRAME_GLOBAL,
        MissionCommand.NAV_WAYPOINT,
        0,
        1,
        0.0,
        0.0,
        0.0,
        0.0,
        round(home.lat_deg * 1e7),
        round(home.lon_deg * 1e7),
        float(home.alt_m),
    )


def check_item(item: WireItem) -> None:
    """Raise MissionError unless item (seq >= 1) is one the executor can fly."""
    where = f"Mission: item {item.seq}"
    try:
        cmd = MissionCommand(item.command)
    except ValueError:
        raise MissionError(Ack.UNSUPPORTED, f"{where} command {item.command} unsupported") from None
    for i, p in enumerate((item.param1, item.param2, item.param3, item.param4)):
        if math.isinf(p):
            raise MissionError(Ack(Ack.INVALID_PARAM1 + i), f"{where} param{i + 1} not finite")
    if cmd in NAV_WITH_POSITION:
        if item.frame not in GLOBAL_FRAMES:
            raise MissionError(Ack.UNSUPPORTED_FRAME, f"{where} frame {item.frame} unsupported")
        try:
            check_latlon(item.x, item.y)
        except TargetError as e:
            ack = Ack.INVALID_PARAM5_X if "latitude" in str(e) else Ack.INVALID_PARAM6_Y
            raise MissionError(ack, f"{where} {e}") from None
        if not math.isfinite(item.z) or abs(item.z) > MAX_ALT_M:
            raise MissionError(Ack.INVALID_PARAM7, f"{where} altitude out of range")
    if cmd is MissionCommand.NAV_LOITER_TIME and not (
        math.isnan(item.param1) or 0.0 <= item.param1 <= 86400.0
    ):
        raise MissionError(Ack.INVALID_PARAM1, f"{where} loiter time out of range")
    if cmd is MissionCommand.DO_CHANGE_SPEED and not (
        math.isnan(item.param2) or item.param2 in (-1.0, -2.0) or 0.0 < item.param2 <= 100.0
    ):
        raise MissionError(Ack.INVALID_PARAM2, f"{where} speed out of range")
    if cmd is MissionCommand.DO_CHANGE_SPEED and not (
        math.isnan(item.param1) or item.param1 in (0.0, 1.0)
    ):  # 0 air / 1 ground speed: the horizontal speed; 2 climb / 3 descent: not here
        raise MissionError(Ack.INVALID_PARAM1, f"{where} only air/ground speed")


def _p(v: float) -> float:
    return 0.0 if math.isnan(v) else v  # NaN = "default" in MAVLink params: the executor's default


def to_mission_items(items: Sequence[WireItem], home: Home) -> tuple[MissionItem, ...]:
    """Items 1..N (already checked) -> MissionItem records in local NED about `home`."""
    out = []
    prev = (0.0, 0.0, 0.0)
    have_prev = False  # a position earlier in the mission stands for "here" (lat/lon 0)
    for it in items:
        cmd = MissionCommand(it.command)
        pos = (0.0, 0.0, 0.0)
        land_here = False
        if cmd in NAV_WITH_POSITION:
            here = (it.x == 0 and it.y == 0) or cmd is MissionCommand.NAV_TAKEOFF
            land_here = cmd is MissionCommand.NAV_LAND and here and not have_prev
            x, y = (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7)) if here else (it.x, it.y)
            try:
                n, e, d = global_position(it.frame, x, y, it.z, home)
            except TargetError as err:
                raise MissionError(Ack.INVALID, f"Mission: item {it.seq} {err}") from None
            if here:
                n, e = prev[0], prev[1]
            if it.z == 0.0 and cmd is not MissionCommand.NAV_LAND and not GLOBAL_FRAMES[it.frame]:
                d = prev[2]
            pos = (n, e, d)
            prev = pos
            have_prev = have_prev or cmd is not MissionCommand.NAV_TAKEOFF
        elif cmd is MissionCommand.NAV_RETURN_TO_LAUNCH:
            prev = (0.0, 0.0, prev[2])
            have_prev = True
        out.append(
            MissionItem(
                seq=it.seq,
                command=cmd,
                pos_ned_m=pos,
                param1=_p(it.param1),
                param2=_p(it.param2),
                param3=_p(it.param3),
                param4=_p(it.param4),
                here=land_here,
                autocontinue=bool(it.autocontinue),
            )
        )
    return tuple(out)


# --- the upload state machine (pure: wall time passed in, replies returned) -----------------------


@dataclass(frozen=True, slots=True)
class RequestItem:
    """Ask the uploading peer for item `seq` (MISSION_REQUEST_INT)."""

    seq: int


@dataclass(frozen=True, slots=True)
class Finish:
    """The upload is over: send MISSION_ACK `ack` (and `reason` as STATUSTEXT when not ACCEPTED)."""

    ack: Ack
    reason: str = ""
    items: tuple[WireItem, ...] = ()  # items 1..N when every item arrived


Reply = RequestItem | Finish


@dataclass(slots=True)
class Upload:
    """One upload in progress from `peer`: items `first` .. `first + count - 1` arriving in turn.

    A whole mission (MISSION_COUNT) has first = 0: its `Finish` carries items 1..N (home dropped).
    A partial write (MISSION_WRITE_PARTIAL_LIST) has first >= 1: its `Finish` carries the items
    received, which replace (or extend) the mission at their seq.
    """

    peer: Peer
    count: int
    now_s: float
    retry_s: float = RETRY_S
    max_retries: int = MAX_RETRIES
    first: int = 0
    received: list[WireItem] = field(default_factory=list)
    retries: int = 0
    done: bool = False

    @property
    def next_seq(self) -> int:
        return self.first + len(self.received)

    def start(self) -> list[Reply]:
        return [RequestItem(self.first)]

    def item(self, item: WireItem, now_s: float) -> list[Reply]:
        """An item arrived. Out of order: the one wanted is asked again (duplicates: harmless)."""
        if self.done:
            return []
        if item.seq != self.next_seq:
            self.now_s = now_s
            return [RequestItem(self.next_seq)]
        if item.seq > 0:
            try:
                check_item(item)
            except MissionError as e:
                self.done = True
                return [Finish(e.ack, str(e))]
        self.received.append(item)
        self.now_s, self.retries = now_s, 0
        if len(self.received) < self.count:
            return [RequestItem(self.next_seq)]
        self.done = True
        got = tuple(self.received)
        return [Finish(Ack.ACCEPTED, items=got[1:] if self.first == 0 else got)]

    def poll(self, now_s: float) -> list[Reply]:
        """Wall clock advanced: ask again after retry_s; give up after max_retries."""
        if self.done or now_s - self.now_s < self.retry_s:
            return []
        if self.retries >= self.max_retries:
            self.done = True
            return [
                Finish(Ack.OPERATION_CANCELLED, f"Mission upload timed out at item {self.next_seq}")
            ]
        self.retries += 1
        self.now_s = now_s
        return [RequestItem(self.next_seq)]


# --- per-vehicle state ----------------------------------------------------------------------------


@dataclass(slots=True)
class _Missions:
    items: tuple[WireItem, ...] = ()  # 1..N as uploaded
    upload: Upload | None = None
    last_reported: tuple[int, int] = (-1, -1)  # (seq, mission_state) last sent on a change
    reached_last: bool = False
    started: bool = False
    next_check_us: int = 0


_STATE: weakref.WeakKeyDictionary[Any, _Missions] = weakref.WeakKeyDictionary()
CHECK_INTERVAL_US = 1_000_000
WALL_CLOCK: Callable[[], float] = time.monotonic  # the transfer's timeouts follow the client's pace


def _state(ctx: Context) -> _Missions:
    st = _STATE.get(ctx.vehicle)
    if st is None:
        st = _STATE[ctx.vehicle] = _Missions()
    return st


def _ack(ctx: Context, peer: Peer, ack: int, mission_type: int = MissionType.MISSION) -> None:
    ctx.send(ctx.mav.mission_ack_encode(peer.sysid, peer.compid, int(ack), int(mission_type)), peer)


def _mission_type(msg: Any) -> int:
    return int(getattr(msg, "mission_type", 0) or 0)


def _run_replies(ctx: Context, st: _Missions, replies: list[Reply]) -> None:
    up = st.upload
    if up is None:
        return
    for r in replies:
        if isinstance(r, RequestItem):
            ctx.send(
                ctx.mav.mission_request_int_encode(
                    up.peer.sysid, up.peer.compid, r.seq, MissionType.MISSION
                ),
                up.peer,
            )
            continue
        st.upload = None
        if r.ack is not Ack.ACCEPTED:
            _ack(ctx, up.peer, r.ack)
            ctx.refuse(r.reason, up.peer)
            continue
        _finish_upload(ctx, st, up.peer, r.items if up.first == 0 else splice(st.items, r.items))


def splice(items: tuple[WireItem, ...], part: Sequence[WireItem]) -> tuple[WireItem, ...]:
    """Items 1..N with the partial write `part` (seq >= 1, consecutive) put in at their seq."""
    out = list(items)
    for it in part:
        if it.seq - 1 < len(out):
            out[it.seq - 1] = it
        else:
            out.append(it)
    return tuple(out)


def _finish_upload(ctx: Context, st: _Missions, peer: Peer, items: tuple[WireItem, ...]) -> None:
    if not items:
        result = ctx.apply(ClearMission())
    else:
        try:
            records = to_mission_items(items, home_of(ctx, telemetry(ctx)))
        except MissionError as e:
            _ack(ctx, peer, e.ack)
            ctx.refuse(str(e), peer)
            return
        result = ctx.apply(UploadMission(records))
    if not result.ok:
        _ack(ctx, peer, Ack.DENIED if result.result is Result.DENIED else Ack.ERROR)
        ctx.refuse(result.reason or "Mission upload refused", peer)
        return
    st.items = items
    st.reached_last = st.started = False
    st.next_check_us = ctx.now_us() + 1  # report the new mission from the next tick on
    _ack(ctx, peer, Ack.ACCEPTED)
    ctx.statustext(f"Mission: {len(items)} items received")


@on_message("MISSION_COUNT")
def _mission_count(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    mtype = _mission_type(msg)
    if mtype != MissionType.MISSION:
        _ack(ctx, peer, Ack.UNSUPPORTED, mtype)
        ctx.refuse(f"Mission type {mtype} not supported", peer)
        return
    st = _state(ctx)
    if st.upload is not None and st.upload.peer.addr != peer.addr:
        _ack(ctx, peer, Ack.DENIED)
        ctx.refuse("Mission upload already in progress", peer)
        return
    count = int(msg.count)
    if count - 1 > MAX_ITEMS:
        st.upload = None
        _ack(ctx, peer, Ack.NO_SPACE)
        ctx.refuse(f"Mission: {count - 1} items, at most {MAX_ITEMS}", peer)
        return
    if count <= 1:
        st.upload = Upload(peer, count, WALL_CLOCK())
        _run_replies(ctx, st, [Finish(Ack.ACCEPTED)])
        return
    st.upload = Upload(peer, count, WALL_CLOCK())
    _run_replies(ctx, st, st.upload.start())


@on_message("MISSION_WRITE_PARTIAL_LIST")
def _mission_write_partial_list(ctx: Context, msg: Any, peer: Peer) -> None:
    """Replace items start..end (MAVProxy's `wp update` / `wp move`), as ArduPilot: end may be the
    next free seq (one item appended); item 0 (home) cannot be written this way."""
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    mtype = _mission_type(msg)
    if mtype != MissionType.MISSION:
        _ack(ctx, peer, Ack.UNSUPPORTED, mtype)
        ctx.refuse(f"Mission type {mtype} not supported", peer)
        return
    st = _state(ctx)
    n = len(st.items)
    start, end = int(msg.start_index), int(msg.end_index)
    if end == -1:
        end = start
    if not 1 <= start <= end <= n + 1:
        _ack(ctx, peer, Ack.INVALID_SEQUENCE)
        ctx.refuse(f"Mission: partial write {start}..{end} of 1..{n}", peer)
        return
    if st.upload is not None and st.upload.peer.addr != peer.addr:
        _ack(ctx, peer, Ack.DENIED)
        ctx.refuse("Mission upload already in progress", peer)
        return
    st.upload = Upload(peer, end - start + 1, WALL_CLOCK(), first=start)
    _run_replies(ctx, st, st.upload.start())


def _mission_item(ctx: Context, msg: Any, peer: Peer, is_int: bool) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    if msg.current == 2:
        guided_waypoint(ctx, msg, peer, is_int)
        return
    if msg.current == 3:
        _ack(ctx, peer, Ack.UNSUPPORTED)
        ctx.refuse("Guided altitude change not supported", peer)
        return
    mtype = _mission_type(msg)
    st = _state(ctx)
    up = st.upload
    if mtype != MissionType.MISSION or up is None or up.peer.addr != peer.addr:
        return  # a late duplicate after the upload ended, or not ours: ArduPilot ignores these too
    try:
        item = WireItem.from_msg(msg, is_int)
    except MissionError as e:
        up.done = True
        _run_replies(ctx, st, [Finish(e.ack, str(e))])
        return
    _run_replies(ctx, st, up.item(item, WALL_CLOCK()))


@on_message("MISSION_ITEM_INT")
def _mission_item_int(ctx: Context, msg: Any, peer: Peer) -> None:
    _mission_item(ctx, msg, peer, True)


@on_message("MISSION_ITEM")
def _mission_item_float(ctx: Context, msg: Any, peer: Peer) -> None:
    _mission_item(ctx, msg, peer, False)


@on_message("MISSION_ACK")
def _mission_ack(ctx: Context, msg: Any, peer: Peer) -> None:
    """A client's ACK ends a download (nothing to do); an error ACK cancels its upload."""
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    st = _state(ctx)
    if st.upload is not None and st.upload.peer.addr == peer.addr and msg.type != Ack.ACCEPTED:
        st.upload = None


@on_message("MISSION_REQUEST_LIST")
def _mission_request_list(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    mtype = _mission_type(msg)
    count = len(_state(ctx).items) + 1 if mtype == MissionType.MISSION else 0
    ctx.send(ctx.mav.mission_count_encode(peer.sysid, peer.compid, count, mtype), peer)


def _mission_request(ctx: Context, msg: Any, peer: Peer, is_int: bool) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    mtype = _mission_type(msg)
    st = _state(ctx)
    if mtype != MissionType.MISSION:
        _ack(ctx, peer, Ack.UNSUPPORTED, mtype)
        return
    seq = int(msg.seq)
    if not 0 <= seq <= len(st.items):
        _ack(ctx, peer, Ack.INVALID_SEQUENCE)
        ctx.refuse(f"Mission: no item {seq}", peer)
        return
    if seq == 0:
        item = home_item(current_home(ctx, telemetry(ctx)))
    else:
        item = st.items[seq - 1]
    ctx.send(item.encode(ctx.mav, peer, is_int), peer)


@on_message("MISSION_REQUEST_INT")
def _mission_request_int(ctx: Context, msg: Any, peer: Peer) -> None:
    _mission_request(ctx, msg, peer, True)


@on_message("MISSION_REQUEST")
def _mission_request_float(ctx: Context, msg: Any, peer: Peer) -> None:
    _mission_request(ctx, msg, peer, False)


@on_message("MISSION_CLEAR_ALL")
def _mission_clear_all(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    mtype = _mission_type(msg)
    if mtype in (MissionType.FENCE, MissionType.RALLY):
        _ack(ctx, peer, Ack.ACCEPTED, mtype)
        return
    if mtype not in (MissionType.MISSION, MissionType.ALL):
        _ack(ctx, peer, Ack.UNSUPPORTED, mtype)
        return
    result = ctx.apply(ClearMission())
    if not result.ok:
        _ack(ctx, peer, Ack.DENIED, mtype)
        ctx.refuse(result.reason or "Mission clear refused", peer)
        return
    st = _state(ctx)
    st.items, st.upload = (), None
    st.reached_last = st.started = False
    _ack(ctx, peer, Ack.ACCEPTED, mtype)


@on_message("MISSION_SET_CURRENT")
def _mission_set_current(ctx: Context, msg: Any, peer: Peer) -> None:
    if not addressed_to_us(ctx, msg.target_system, msg.target_component):
        return
    st = _state(ctx)
    seq = max(1, int(msg.seq))  # 0 is home: ArduPilot starts at the first item
    if seq > len(st.items):
        ctx.refuse(f"Mission: no item {msg.seq}", peer)
    else:
        result = ctx.apply(SetMissionCurrent(seq))
        if result.ok:
            st.reached_last = False
        else:
            ctx.refuse(result.reason or "Mission set current refused", peer)
    ctx.send(mission_current_message(ctx), peer)


def _do_set_mission_current(ctx: Context, cmd: CommandArgs, peer: Peer) -> CommandResult:
    """MAV_CMD_DO_SET_MISSION_CURRENT (the command form of MISSION_SET_CURRENT): param1 seq
    (-1: the current one, 0: the first), param2 1 = reset the mission's progress."""
    seq, reset = cmd.params[0], cmd.params[1]
    st = _state(ctx)
    n = len(st.items)
    if not (
        math.isfinite(seq) and seq == int(seq) and math.isfinite(reset) and reset in (0.0, 1.0)
    ):
        return CommandResult(Result.DENIED, "Mission current: bad parameters")
    if n == 0:
        return CommandResult(Result.FAILED, "Mission current: no mission")
    if seq == -1:
        seq = max(1, int(telemetry(ctx).mission_current))
    if not 0 <= seq <= n:
        return CommandResult(Result.DENIED, f"Mission current: no item {seq:g}")
    result = ctx.apply(SetMissionCurrent(max(1, int(seq))))
    if result.ok:
        st.reached_last = False
        if reset:
            st.started = False
        st.next_check_us = ctx.now_us() + 1  # MISSION_CURRENT from the next tick on
    return result


if mavlink.MAV_CMD_DO_SET_MISSION_CURRENT not in COMMAND_HANDLERS:  # the bridge may serve it itself
    on_command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT)(_do_set_mission_current)


@on_command(mavlink.MAV_CMD_MISSION_START)
def _mission_start(ctx: Context, cmd: CommandArgs, peer: Peer) -> CommandResult:
    """MISSION_START: param1 first item (0: from the start), param2 last item (0: to the end)."""
    first, last = cmd.params[0], cmd.params[1]
    n = len(_state(ctx).items)
    for v in (first, last):
        if not math.isfinite(v) or v != int(v) or not 0 <= v <= max(n, 1):
            return CommandResult(Result.DENIED, f"Mission start: bad item {v:g}")
    if n == 0:
        return CommandResult(Result.FAILED, "Mission start: no mission")
    result = ctx.apply(StartMission(max(1, int(first))))
    if result.ok:
        st = _state(ctx)
        st.reached_last, st.started = False, True
    return result


# --- progress -------------------------------------------------------------------------------------


def _mission_state(st: _Missions, tel: Any) -> int:
    if tel.mission_count == 0 and not st.items:
        return mavlink.MISSION_STATE_NO_MISSION
    if st.reached_last:
        return mavlink.MISSION_STATE_COMPLETE
    if tel.mode is FlightMode.AUTO:
        return mavlink.MISSION_STATE_ACTIVE
    return mavlink.MISSION_STATE_PAUSED if st.started else mavlink.MISSION_STATE_NOT_STARTED


def mission_current_message(ctx: Context, tel: Any = None) -> Any:
    """MISSION_CURRENT: seq of the active item, total N (UINT16_MAX: no mission), state and mode."""
    tel = tel if tel is not None else telemetry(ctx)
    st = _state(ctx)
    total = tel.mission_count or len(st.items)
    return ctx.mav.mission_current_encode(
        max(0, min(int(tel.mission_current), UINT16_MAX)),
        total if total else UINT16_MAX,
        _mission_state(st, tel),
        1 if tel.mode is FlightMode.AUTO else 2,
    )


def poll(ctx: Context, events: Sequence[VehicleEvent] = ()) -> None:
    """Call once per loop pass with the events drained this pass: upload retries and timeouts,
    MISSION_ITEM_REACHED, MISSION_CURRENT on change."""
    st = _STATE.get(ctx.vehicle)
    if st is None:
        return  # no mission message seen yet: nothing to do
    if st.upload is not None:
        _run_replies(ctx, st, st.upload.poll(WALL_CLOCK()))
    check = False
    for e in events:
        if e.kind == "mission_item_reached":
            seq = int(e.value)
            ctx.send(ctx.mav.mission_item_reached_encode(seq))
            if st.items and seq >= len(st.items):
                st.reached_last = True
            check = True
        elif e.kind == "mission_complete":
            st.reached_last = check = True
        elif e.kind.startswith("mission"):
            check = True
    now = ctx.now_us()
    if not check and now < st.next_check_us:
        return
    st.next_check_us = now + CHECK_INTERVAL_US
    tel = telemetry(ctx)
    if tel.mode is FlightMode.AUTO:
        st.started = True
    now_state = (int(tel.mission_current), _mission_state(st, tel))
    if now_state != st.last_reported:
        st.last_reported = now_state
        ctx.send(mission_current_message(ctx, tel))
