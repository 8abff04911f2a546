"""The recorder's MAVLink batches write what the one-by-one encoder writes.

`McapRecorder.on_mavlink_frames` keeps a datagram as it comes (its bytes only, when the bridge
gave it a decoder and there are several frames) and `_mav_catch_up` splits the datagrams into
frames, names their channels and makes their records in one compiled pass. Each frame must come
back as `MavlinkProto.encode` makes it, on its channel, with its own log time, publish time and
sequence number; each STATUSTEXT also as a /log record, in the order they came.
"""

from __future__ import annotations

import random
import time

import numpy as np
import pytest
from pymavlink.dialects.v10 import common as dialect_v1
from pymavlink.dialects.v20 import all as dialect
from test_log_blocks import _has_nan  # tests/unit is on sys.path under pytest

from mavlink_bridge.bridge import decode_frame
from mavlink_bridge.wire import FrameMessage, frame_v2, make_encoder, make_parser
from sitl.log.codec_numba import split_datagrams
from sitl.log.reader import read_log
from sitl.log.recorder import McapRecorder
from sitl.vehicle.facade import Vehicle

PEERS = (("127.0.0.1", 14550), ("10.1.2.3", 14551))
# types of every kind: payload fields (float, signed 8/16-bit, arrays), character fields, a frame
# of more than 127 bytes (its length a 2-byte varint)
TYPES = (
    dialect.MAVLink_attitude_message,
    dialect.MAVLink_global_position_int_message,
    dialect.MAVLink_raw_imu_message,
    dialect.MAVLink_servo_output_raw_message,
    dialect.MAVLink_heartbeat_message,
    dialect.MAVLink_file_transfer_protocol_message,
    dialect.MAVLink_statustext_message,
    dialect.MAVLink_param_value_message,
)


class _Frames:
    """Random frames of TYPES: MAVLink 2 (some signed), MAVLink 1, payloads cut short."""

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)
        self.enc = make_encoder(1, 1)
        self.signed = make_encoder(1, 1)
        self.signed.signing.secret_key = bytes(range(32))
        self.signed.signing.sign_outgoing = True
        self.signed.signing.timestamp = 1
        self.v1 = dialect_v1.MAVLink(None, srcSystem=1, srcComponent=1)
        self.dec = make_parser()

    def frame(self, cls) -> tuple[bytes, object]:
        rng = self.rng
        while True:
            if cls.msgname in ("STATUSTEXT", "PARAM_VALUE"):
                if cls.msgname == "STATUSTEXT":
                    msg = self.enc.statustext_encode(
                        rng.randrange(8), b"text %d" % rng.randrange(99)
                    )
                else:
                    msg = self.enc.param_value_encode(b"P%d" % rng.randrange(9), 1.5, 9, 300, 2)
                enc = self.signed if rng.random() < 0.3 else self.enc
                raw = bytes(msg.pack(enc))
                return raw, self.dec.decode(bytearray(raw))  # a pymavlink message
            payload = bytearray(rng.randrange(256) for _ in range(cls.unpacker.size))
            if rng.random() < 0.4:  # trailing zeros: MAVLink 2 cuts the payload short
                cut = rng.randrange(1, cls.unpacker.size)
                payload[cut:] = bytes(len(payload) - cut)
            kind = rng.random()
            if kind < 0.15 and cls.id < 256:
                msg = self.dec.decode(
                    bytearray(frame_v2(self.enc, cls.id, cls.crc_extra, bytes(payload)))
                )
                v1 = self.v1_frame(msg)
                if v1 is None:
                    continue
                raw, msg = v1, self.dec.decode(bytearray(v1))
            else:
                enc = self.signed if kind < 0.3 else self.enc
                raw = frame_v2(enc, cls.id, cls.crc_extra, bytes(payload))
                msg = FrameMessage(cls.msgname, raw)  # the bridge's lazy message
            if not _has_nan(self.dec.decode(bytearray(raw))):  # a block keeps a NaN's bits
                return raw, msg

    def v1_frame(self, msg) -> bytes | None:
        cls = dialect_v1.mavlink_map.get(msg.get_msgId())
        if cls is None:
            return None
        v1msg = cls(*[getattr(msg, n) for n in cls.fieldnames])
        return bytes(v1msg.pack(self.v1))


def _feed(rec: McapRecorder, seed: int, datagrams: int):
    """Datagrams of 1 to 9 random frames to `rec`, by both entry points; returns what each frame
    must come back as: (sequence, direction, type, log time us, publish time window, raw, msg)."""
    frames = _Frames(seed)
    rng = frames.rng
    sent = []
    t_us = 0
    for d in range(datagrams):
        t_us += rng.randrange(0, 5000)
        direction = "out" if rng.random() < 0.8 else "in"
        peer = PEERS[rng.randrange(2)]
        n = 1 if rng.random() < 0.3 else rng.randrange(2, 10)
        # runs of one type, so that blocks of several frames form; now and then another
        kinds = [TYPES[rng.randrange(len(TYPES))]] * n
        for i in range(n):
            if rng.random() < 0.3:
                kinds[i] = TYPES[rng.randrange(len(TYPES))]
        pairs = [frames.frame(cls) for cls in kinds]
        before = time.time_ns()
        if n == 1 and rng.random() < 0.5:
            raw, msg = pairs[0]
            rec.on_mavlink(t_us, direction, peer, bytearray(raw), msg)  # bytes-like is copied
        elif rng.random() < 0.2:
            rec.on_mavlink_frames(t_us, direction, peer, pairs)  # no datagram bytes
        else:
            rec.on_mavlink_frames(t_us, direction, peer, pairs, b"".join(r for r, _ in pairs))
        after = time.time_ns()
        first = len(sent)
        for j, (raw, msg) in enumerate(pairs):
            sent.append(
                (first + j + 1, direction, peer, msg.get_type(), t_us, (before, after), raw, msg)
            )
        if d % 97 == 96:
            rec.flush()  # batches of different sizes
    return sent


@pytest.mark.parametrize("decoder", [True, False])
def test_batched_records_are_the_one_by_one_records(tmp_path, params, decoder):
    vehicle = Vehicle(params, seed=1)
    rec = McapRecorder(tmp_path / "mav.mcap")
    if decoder:
        rec.use_mavlink_decoder(decode_frame)
    rec.on_start(vehicle, [], 1)
    sent = _feed(rec, seed=4, datagrams=1500)  # > 4096 frames: a batch made on the way too
    rec.on_close()
    log = read_log(tmp_path / "mav.mcap")
    got = {}
    for topic in log.topics("/mavlink/"):
        seqs = [m.sequence for m in log.messages(topic)]
        assert seqs == sorted(seqs), topic  # each channel in order
        for m in log.messages(topic):
            got[m.sequence] = (topic, m)
    assert sorted(got) == [s[0] for s in sent]
    texts = []
    for seq, direction, peer, name, t_us, (before, after), raw, msg in sent:
        topic, m = got[seq]
        assert topic == f"/mavlink/{direction}/{name}"
        assert m.log_time_ns == t_us * 1000
        assert before <= m.publish_time_ns <= after
        codec = rec._mavlink[(direction, name)][1]
        assert m.data == codec.encode(direction, peer, raw, msg), (seq, name, len(raw))
        if name == "STATUSTEXT":
            texts.append((t_us * 1000, (before, after), f"STATUSTEXT {direction}", msg.text))
    logs = [(m, r) for m, r in log.decoded("/log") if r["name"].startswith("STATUSTEXT")]
    assert len(logs) == len(texts) > 10
    for (m, r), (t_ns, (before, after), name, text) in zip(logs, texts, strict=True):
        assert (m.log_time_ns, r["name"], r["message"]) == (t_ns, name, text)
        assert before <= m.publish_time_ns <= after  # the datagram's own publish time


def test_frames_that_are_not_whole_are_recorded_by_their_message(tmp_path, params):
    """A frame cut short, garbage with no message (BAD_DATA), and a whole frame with a message
    that has no type: recorded one by one, on the channel their message names."""
    vehicle = Vehicle(params, seed=1)
    rec = McapRecorder(tmp_path / "bad.mcap")
    rec.use_mavlink_decoder(decode_frame)
    rec.on_start(vehicle, [], 1)
    enc = make_encoder(1, 1)
    att = enc.attitude_encode(1, 0.5, 0.25, 0.0, 0.0, 0.0, 0.0)
    raw = bytes(att.pack(enc))
    rec.on_mavlink(10, "in", PEERS[0], raw[:-3], att)  # cut short: named by its message
    rec.on_mavlink(20, "in", PEERS[0], b"\x01\x02garbage", None)
    rec.on_mavlink_frames(30, "out", PEERS[1], [(raw, att), (b"\xfe\x00", None)])
    rec.on_close()
    log = read_log(tmp_path / "bad.mcap")
    assert [m.sequence for m in log.messages("/mavlink/in/ATTITUDE")] == [1]
    assert [m.sequence for m in log.messages("/mavlink/in/BAD_DATA")] == [2]
    assert [m.sequence for m in log.messages("/mavlink/out/ATTITUDE")] == [3]
    assert [m.sequence for m in log.messages("/mavlink/out/BAD_DATA")] == [4]
    ((_, r),) = log.decoded("/mavlink/in/BAD_DATA")
    assert bytes(r["raw"]) == b"\x01\x02garbage"
    ((_, r),) = log.decoded("/mavlink/in/ATTITUDE")
    assert bytes(r["raw"]) == raw[:-3] and r["fields"]["roll"] == 0.5


def test_a_type_is_named_by_its_message_id_not_by_a_field_called_id(tmp_path, params):
    """BATTERY_STATUS has a field `id` (the battery's): its codec is known by message id 147,
    and a HEARTBEAT (id 0) seen after it in a batch of bytes is still a HEARTBEAT."""
    from sitl.log.codec import mavlink_codec, mavlink_codec_of_id

    enc = make_encoder(1, 1)
    battery = enc.battery_status_encode(0, 1, 2, 3, [4] * 10, 5, 6, 7, 8)
    assert battery.id == 0 and mavlink_codec_of_id(147) in (None, mavlink_codec(battery))
    mavlink_codec(battery)
    assert mavlink_codec_of_id(147).msg_name == "BATTERY_STATUS"
    assert mavlink_codec_of_id(0) is None or mavlink_codec_of_id(0).msg_name == "HEARTBEAT"
    vehicle = Vehicle(params, seed=1)
    rec = McapRecorder(tmp_path / "ids.mcap")
    rec.use_mavlink_decoder(decode_frame)
    rec.on_start(vehicle, [], 1)
    pairs = [(bytes(m.pack(enc)), m) for m in (battery, enc.heartbeat_encode(2, 3, 0, 0, 4))]
    rec.on_mavlink_frames(0, "out", PEERS[0], pairs, b"".join(r for r, _ in pairs))
    rec.on_close()
    log = read_log(tmp_path / "ids.mcap")
    assert log.count("/mavlink/out/BATTERY_STATUS") == log.count("/mavlink/out/HEARTBEAT") == 1


def test_datagrams_split_into_their_frames():
    enc = make_encoder(1, 1)
    signed = make_encoder(1, 1)
    signed.signing.secret_key = bytes(32)
    signed.signing.sign_outgoing = True
    v1 = dialect_v1.MAVLink(None, srcSystem=1, srcComponent=1)
    frames = [
        bytes(enc.heartbeat_encode(2, 3, 0, 0, 4).pack(enc)),
        bytes(signed.attitude_encode(1, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0).pack(signed)),
        bytes(v1.heartbeat_encode(2, 3, 0, 0, 4).pack(v1)),
    ]
    datagrams = [frames, frames[:1], [b"junk"], [frames[0], b"junk"], [frames[0][:-1], frames[1]]]
    blobs = [b"".join(d) for d in datagrams]
    buf = np.frombuffer(b"".join(blobs) + bytes(10), dtype=np.uint8)
    size = np.array([len(b) for b in blobs])
    at = np.cumsum(size) - size
    count = np.array([len(d) for d in datagrams])
    first = np.cumsum(count) - count
    start, length = np.zeros(count.sum(), np.int64), np.zeros(count.sum(), np.int64)
    ok = split_datagrams(buf, at, size, count, first, start, length)
    assert ok.tolist() == [1, 1, 1, 0, 0]  # one frame: whatever its bytes
    assert length[:4].tolist() == [len(f) for f in frames] + [len(frames[0])]
    assert length[0] == 21 and length[2] == 17  # MAVLink 2 and 1 heartbeats
    assert length[1] > 12 + 13 and start[:3].tolist() == [0, 21, 21 + length[1]]


def test_the_bridge_gives_its_hooks_a_decoder(params):
    from mavlink_bridge.bridge import Bridge

    class Hook:
        decoder = None

        def use_mavlink_decoder(self, decode):
            self.decoder = decode

        def on_mavlink(self, *args):
            pass

    hook = Hook()
    bridge = Bridge(Vehicle(params, seed=1), listen=("127.0.0.1", 0), hooks=[hook])
    try:
        enc = make_encoder(1, 1)
        raw = bytes(enc.heartbeat_encode(2, 3, 0, 0, 4).pack(enc))
        assert hook.decoder(raw).get_type() == "HEARTBEAT"
        assert hook.decoder(b"junk") is None and hook.decoder(raw[:-1]) is None
    finally:
        bridge.close()
