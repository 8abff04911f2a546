"""The bridge's own MAVLink 2 framing against pymavlink's, and what happens to rejected datagrams.

`wire.pack` must give, byte for byte, the frame pymavlink's `msg.pack(encoder)` gives at the same
sequence number, signed or not, for every stream and the replies the bridge sends; then advance
the sequence number. PROTOCOL_VERSION (framed by hand) is signed when signing is on. Every
datagram or frame the bridge rejects is counted in errors_comm and told to `on_bad_packet`.
Streams built from the cheap `StreamView` are the frames built from the full telemetry.
"""

from __future__ import annotations

import random
import socket
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.generator.mavcrc import x25crc_slow

from mavlink_bridge.bridge import Bridge
from mavlink_bridge.identity import ProtocolVersionMessage
from mavlink_bridge.signing import Signing, signature
from mavlink_bridge.streams import STREAMS, StreamView
from mavlink_bridge.wire import _crc_hqx_reflected, make_encoder, make_parser, mavlink, pack, x25crc
from sitl.inputs import FlightMode, GuidedTarget
from sitl.params import load_params
from sitl.vehicle.facade import Vehicle

KEY = bytes(range(32))


def test_crc_matches_pymavlink_reference() -> None:
    rng = random.Random(7)
    for _ in range(300):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))
        start = rng.randrange(0x10000)
        ref = x25crc_slow()
        ref.crc = start
        ref.accumulate(data)
        assert x25crc(data, start) == ref.crc
        assert _crc_hqx_reflected(data, start) == ref.crc


@pytest.fixture(scope="module")
def bridge() -> Any:
    vehicle = Vehicle(load_params(None), seed=0)
    vehicle.start_hover(10.0, FlightMode.GUIDED)
    for _ in range(137):  # off the round numbers: fields not zero, time not a whole second
        vehicle.step()
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[])
    yield b
    b.close()


def _replies(enc: Any) -> list[Any]:
    return [
        enc.command_ack_encode(mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 255, 190),
        enc.timesync_encode(123_456_789_000, 42),
        enc.param_value_encode(b"SR_ATTITUDE", 25.0, mavlink.MAV_PARAM_TYPE_REAL32, 300, 7),
        enc.statustext_encode(4, b"Guided: not armed"),
        enc.mission_count_encode(255, 190, 3, 0),
        enc.mission_item_int_encode(
            255, 190, 1, 6, 16, 0, 1, 0.0, 2.0, 0.0, float("nan"), 473_977_420, 85_455_940, 15.0, 0
        ),
        enc.heartbeat_encode(13, 3, 0, 0, 0),  # every field zero but one: the payload is cut
    ]


def _pairs(bridge: Bridge, enc: Any) -> list[Any]:
    t = bridge.telemetry()
    msgs = [s.build(bridge, t) for s in STREAMS]
    assert all(m is not None for m in msgs)
    return msgs + _replies(enc)


def test_pack_is_byte_identical_to_pymavlink_and_advances_the_sequence(bridge: Bridge) -> None:
    ref = make_encoder(1, 1)
    names = []
    start = bridge.mav.seq = 250  # through the wrap at 256
    msgs = _pairs(bridge, bridge.mav)
    for i, msg in enumerate(msgs):
        ref.seq = bridge.mav.seq
        expected = bytes(msg.pack(ref))
        assert pack(msg, bridge.mav) == expected, msg.get_type()
        assert bridge.mav.seq == (start + i + 1) % 256
        names.append(msg.get_type())
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "BATTERY_STATUS", "SYSTEM_TIME"} <= set(names)
    # and pymavlink's parser reads our frames back to the same fields
    parser = make_parser()
    enc = make_encoder(1, 1)
    for msg in msgs:
        got = parser.parse_buffer(pack(msg, enc))
        assert got and got[0].get_type() == msg.get_type()


def test_signed_frames_are_byte_identical_to_pymavlink_signing(bridge: Bridge) -> None:
    clock = 1_800_000_000.0
    ours = make_encoder(1, 1)
    Signing(KEY, link_id=3, clock=lambda: clock).sign_encoder(ours)
    ref = make_encoder(1, 1)
    ref.signing.secret_key, ref.signing.sign_outgoing, ref.signing.link_id = KEY, True, 3
    for msg in _pairs(bridge, ours):
        stamp = ours.signing.timestamp
        ref.seq, ref.signing.timestamp = ours.seq, stamp
        frame = pack(msg, ours)
        assert frame == bytes(msg.pack(ref)), msg.get_type()
        assert frame[2] & 1 and signature(KEY, frame[:-6]) == frame[-6:]
        assert ours.signing.timestamp > stamp  # never the same timestamp twice


def test_protocol_version_is_signed_when_signing_is_on() -> None:
    enc = make_encoder(1, 1)
    plain = ProtocolVersionMessage().pack(enc)
    assert not plain[2] & 1 and len(plain) == 10 + 5 + 2  # header, 200/200/200 (zeros cut), CRC
    assert int.from_bytes(plain[7:10], "little") == 300
    Signing(KEY).sign_encoder(enc)
    signed = ProtocolVersionMessage().pack(enc)
    assert signed[2] & 1 and len(signed) == len(plain) + 13
    assert signed[4] == (plain[4] + 1) % 256  # sequenced
    assert signature(KEY, signed[:-6]) == signed[-6:]
    assert signed[10:15] == plain[10:15]


class BadPackets:
    """A run hook with only the optional `on_bad_packet` (the bridge must not need the others)."""

    def __init__(self) -> None:
        self.seen: list[tuple[int, tuple[str, int], bytes, str]] = []

    def on_bad_packet(self, time_us: int, peer: tuple[str, int], raw: bytes, reason: str) -> None:
        self.seen.append((time_us, peer, raw, reason))

    def on_mavlink(self, *args: Any) -> None:
        pass

    def on_input(self, *args: Any) -> None:
        pass


def test_every_rejected_datagram_is_counted_and_told_to_on_bad_packet() -> None:
    hook = BadPackets()
    vehicle = Vehicle(load_params(None), seed=0)
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[], hooks=[hook])  # type: ignore[list-item]
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sender.bind(("127.0.0.1", 0))
    try:
        enc = make_encoder(255, 190)
        good = bytes(enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc))
        bad_crc = good[:-2] + bytes([good[-2] ^ 0xFF, good[-1]])
        unknown = bytearray(good)
        unknown[7:10] = (59_999).to_bytes(3, "little")  # no such message
        datagrams = [bad_crc, good[:7], bytes(unknown), b"\xfd\x01", good]
        for d in datagrams:
            sender.sendto(d, b.listen_addr)
        deadline_polls = 10_000
        while b.messages_in == 0 and deadline_polls:
            b.poll()
            deadline_polls -= 1
        assert b.messages_in == 1  # the good heartbeat
        reasons = [r for _, _, _, r in hook.seen]
        assert len(reasons) == b.errors_comm >= 4
        assert all(peer == sender.getsockname()[:2] for _, peer, _, _ in hook.seen)
        assert all(isinstance(raw, bytes) and raw for _, _, raw, _ in hook.seen)
        assert any("crc" in r.lower() for r in reasons)
        assert any("cut short" in r for r in reasons)
        assert all(t == vehicle.time_us for t, _, _, _ in hook.seen)
    finally:
        sender.close()
        b.close()


def flight_phases(vehicle: Vehicle, ticks: int) -> Iterator[str]:
    """Landed, hovering at 10 m, then flying to a target: each phase three times, `ticks`
    steps apart; yields the phase's name after each."""
    for phase in ("landed", "hover", "moving"):
        if phase == "hover":
            vehicle.start_hover(10.0, FlightMode.GUIDED)
        elif phase == "moving":
            vehicle.handle(GuidedTarget(pos_ned_m=(30.0, -20.0, -15.0)))
        for _ in range(3):
            for _ in range(ticks):
                vehicle.step()
            yield phase


def test_streams_built_from_the_stream_view_equal_those_from_the_full_telemetry() -> None:
    vehicle = Vehicle(load_params(None), seed=0)
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[])
    try:
        checked = 0
        for phase in flight_phases(vehicle, 377):
            view, full = StreamView(b), b.telemetry()
            for s in STREAMS:
                a, c = make_encoder(1, 1), make_encoder(1, 1)
                assert pack(s.build(b, view), a) == pack(s.build(b, full), c), (phase, s.name)
                checked += 1
        assert max(abs(v) for v in vehicle.plant.state().vel_ned_m_s) > 1.0  # it was moving
        assert checked == 9 * len(STREAMS)
    finally:
        b.close()
