"""Streams packed straight from their fields, and several frames to a datagram.

Each stream's payload, packed by `wire.args_packer` from its fields with no pymavlink object, is
byte for byte the payload pymavlink packs from the message `Stream.build` makes (so the frame is
too), over a flight and for every message class at its fields' limits (integers at both ends of
their type, floats as float32 rounds them: huge, tiny, infinite, NaN, negative zero); a value
that does not fit fails the same way in both. The frames of one tick leave in one datagram per
peer (at most `DATAGRAM_MAX` bytes, in order); the hooks still see one frame at a time, with a
message that has its name and its fields.
"""

from __future__ import annotations

import math
import socket
import struct
from typing import Any

import pytest
from test_wire_frames import flight_phases  # tests/unit is on sys.path under pytest

from mavlink_bridge.bridge import DATAGRAM_MAX, Bridge
from mavlink_bridge.streams import STREAMS, StreamView
from mavlink_bridge.wire import (
    FrameMessage,
    args_packer,
    frame_v2,
    make_encoder,
    make_parser,
    mavlink,
    payload,
)
from sitl.app.commands.fuzz import _INT_RANGES
from sitl.inputs import FlightMode
from sitl.params import load_params
from sitl.vehicle.facade import Vehicle

_INT_LIMITS = _INT_RANGES  # each MAVLink integer type's range (the fuzzer's own table)
_FLOATS = (3.4028234e38, -3.4028234e38, 1e-45, -0.0, math.inf, -math.inf, 0.1, 1 / 3)


def _packed_classes() -> list[type]:
    return [mavlink.mavlink_map[s.msg_id] for s in STREAMS if s.packer is not None]


def _limit_fields(cls: type, k: int) -> list[Any]:
    """Fields of `cls` in its encode order, each at a limit of its type (k picks which)."""
    out: list[Any] = []
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # type: ignore[attr-defined]
    for i, (name, ftype) in enumerate(zip(cls.fieldnames, cls.fieldtypes, strict=True)):  # type: ignore[attr-defined]
        j = k + i
        if ftype in ("float", "double"):
            vals: list[Any] = [
                _FLOATS[(j + n) % len(_FLOATS)] for n in range(max(1, lengths[name]))
            ]
        else:
            lo, hi = _INT_LIMITS[ftype]
            vals = [(lo, hi)[(j + n) % 2] for n in range(max(1, lengths[name]))]
        out.append(vals if lengths[name] else vals[0])
    return out


def _pymavlink_payload(cls: type, fields: list[Any]) -> bytes:
    p = payload(cls(*fields))
    assert p is not None
    return p[2]


def test_every_stream_is_packed_straight_from_its_fields_but_mission_current() -> None:
    direct = {s.name for s in STREAMS if s.packer is not None}
    assert direct == {s.name for s in STREAMS} - {"MISSION_CURRENT"}
    assert {"ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW"} <= direct


@pytest.mark.parametrize("cls", _packed_classes(), ids=lambda c: c.msgname)
def test_packed_payload_equals_pymavlink_at_the_field_limits(cls: type) -> None:
    packer = args_packer(cls)
    assert packer is not None
    for k in range(4):
        fields = _limit_fields(cls, k)
        assert packer(*fields) == _pymavlink_payload(cls, fields), (cls.msgname, k)  # type: ignore[attr-defined]
    # NaN packs to the same float32 NaN bytes (NaN != NaN: compare the bytes)
    fields = [
        v if t != "float" else [math.nan] * len(v) if isinstance(v, list) else math.nan
        for v, t in zip(_limit_fields(cls, 0), cls.fieldtypes, strict=True)  # type: ignore[attr-defined]
    ]
    assert packer(*fields) == _pymavlink_payload(cls, fields)


@pytest.mark.parametrize("cls", _packed_classes(), ids=lambda c: c.msgname)
def test_a_value_that_does_not_fit_fails_as_pymavlink_fails(cls: type) -> None:
    packer = args_packer(cls)
    assert packer is not None
    for i, ftype in enumerate(cls.fieldtypes):  # type: ignore[attr-defined]
        fields = _limit_fields(cls, 0)
        bad: Any = 1e39 if ftype in ("float", "double") else _INT_LIMITS[ftype][1] + 1
        if ftype == "double":
            continue  # a double takes any float
        fields[i] = [bad] * len(fields[i]) if isinstance(fields[i], list) else bad
        with pytest.raises((struct.error, OverflowError)) as ours:
            packer(*fields)
        with pytest.raises((struct.error, OverflowError)) as theirs:
            _pymavlink_payload(cls, fields)
        assert type(ours.value) is type(theirs.value), (cls.msgname, cls.fieldnames[i])  # type: ignore[attr-defined]


def test_streams_packed_over_a_flight_equal_pymavlink_frames() -> None:
    vehicle = Vehicle(load_params(None), seed=0)
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[])
    try:
        checked = 0
        for phase in flight_phases(vehicle, 411):
            for t in (StreamView(b), b.telemetry()):
                for s in STREAMS:
                    msg = s.build(b, t)
                    ours = s.payload(b, t)
                    assert ours == payload(msg)[2], (phase, s.name)  # type: ignore[index]
                    ref = make_encoder(1, 1)
                    built = b._build(s, t)
                    assert built is not None and built[0] == s.name
                    b.mav.seq = ref.seq = 17
                    name, msg_id, crc_extra, pl, _ = built
                    assert pl is not None
                    frame = frame_v2(b.mav, msg_id, crc_extra, pl)
                    assert frame == bytes(msg.pack(ref)), s.name
                    checked += 1
        assert checked == 9 * 2 * len(STREAMS)
    finally:
        b.close()


class Frames:
    """A run hook keeping every frame it is told of."""

    def __init__(self) -> None:
        self.seen: list[tuple[str, tuple[str, int], bytes, Any]] = []

    def on_mavlink(self, time_us: int, direction: str, peer: Any, raw: bytes, msg: Any) -> None:
        self.seen.append((direction, peer, raw, msg))

    def on_input(self, *args: Any) -> None:
        pass


def test_one_tick_goes_out_in_one_datagram_and_the_hooks_see_each_frame() -> None:
    hook = Frames()
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    vehicle = Vehicle(load_params(None), seed=0)
    vehicle.start_hover(10.0, FlightMode.GUIDED)
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[sink.getsockname()[:2]], hooks=[hook])  # type: ignore[list-item]
    try:
        b.publish()  # tick 0: every stream
        data = sink.recv(65535)
        assert len(data) <= DATAGRAM_MAX
        msgs = make_parser().parse_buffer(data)
        assert [m.get_type() for m in msgs] == [s.name for s in STREAMS]
        assert b"".join(raw for _, _, raw, _ in hook.seen) == data
        for (direction, peer, raw, msg), parsed in zip(hook.seen, msgs, strict=True):
            assert direction == "out" and peer == sink.getsockname()[:2]
            assert raw == bytes(parsed.get_msgbuf())  # exactly one frame
            assert msg.get_type() == parsed.get_type()
            for name in parsed.get_fieldnames():
                assert getattr(msg, name) == getattr(parsed, name), (parsed.get_type(), name)
        att = next(m for _, _, _, m in hook.seen if m.get_type() == "ATTITUDE")
        assert isinstance(att, FrameMessage) and att.get_seq() == msgs[1].get_seq()
        # an immediate answer goes out at once, in a datagram of its own
        b.send(b.mav.timesync_encode(0, 5))
        (only,) = make_parser().parse_buffer(sink.recv(65535))
        assert only.get_type() == "TIMESYNC" and only.get_seq() == (msgs[-1].get_seq() + 1) % 256
    finally:
        b.close()
        sink.close()


def test_frames_beyond_the_datagram_size_start_a_new_datagram() -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    vehicle = Vehicle(load_params(None), seed=0)
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[])
    try:
        enc = make_encoder(1, 1)
        frames = [(bytes(enc.statustext_encode(6, b"x" * 50).pack(enc)), None) for _ in range(40)]
        size = len(frames[0][0])
        b._send_frames(sink.getsockname()[:2], frames)  # type: ignore[arg-type]
        per = DATAGRAM_MAX // size
        got: list[bytes] = []
        while sum(len(d) for d in got) < size * len(frames):
            got.append(sink.recv(65535))
        assert [len(d) for d in got] == [per * size] * (len(frames) // per) + (
            [len(frames) % per * size] if len(frames) % per else []
        )
        assert b"".join(got) == b"".join(f for f, _ in frames)
        assert b.messages_out == len(frames)
    finally:
        b.close()
        sink.close()


class _Plant:
    def __init__(self, vbus: float, volts: list[float]) -> None:
        self.battery_v = vbus
        self.motor_voltage_v = tuple(volts)


class _Tel:
    def __init__(self, armed: bool, vbus: float, volts: list[float]) -> None:
        self.armed = armed
        self.plant = _Plant(vbus, volts)


def test_servo_pwm_is_clamp_int_of_the_duty_in_ardupilot_motor_order() -> None:
    from mavlink_bridge.streams import ROTOR_OF_AP_MOTOR, _pwm
    from mavlink_bridge.wire import clamp_int

    volts = [
        0.0,
        10.0,
        49.9996,
        50.0004,
        99.9,
        100.0,
        150.0,
        -5.0,
        math.nan,
        math.inf,
        0.0004,
        75.5,
    ]
    for armed in (True, False):
        for vbus in (100.0, 0.0, -1.0, math.nan, 1e-300):
            got = _pwm(_Tel(armed, vbus, volts))  # type: ignore[arg-type]
            want = []
            for rotor in ROTOR_OF_AP_MOTOR:  # the formula as it was written before it was inlined
                duty = volts[rotor - 1] / vbus if vbus > 0 else 0.0
                want.append(clamp_int(1000.0 + 1000.0 * duty, 1000, 2000, 1000) if armed else 1000)
            assert got == want, (armed, vbus)
