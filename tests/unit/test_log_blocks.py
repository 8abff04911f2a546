"""Records made in blocks are the records made one by one.

The recorder writes the MAVLink messages of a channel that share a frame shape as one block
(`MavlinkProto.encode_many`, compiled in `sitl.log.codec_numba`) and its state samples in
batches made by numpy (`_StateBatch`): the bytes must be those of the one-by-one encoders, and
the protobuf runtime must read them back.
"""

from __future__ import annotations

import math
import random

import pytest
from google.protobuf.message import DecodeError
from pymavlink.dialects.v20 import all as dialect

from mavlink_bridge.wire import frame_v2, make_encoder, make_parser
from sitl.log.codec import decode_proto, mavlink_codec

PEER = ("127.0.0.1", 14550)


def _has_nan(msg):
    for name in msg.fieldnames:
        v = getattr(msg, name)
        for x in v if isinstance(v, list) else [v]:
            if isinstance(x, float) and math.isnan(x):
                return True
    return False


def _types():
    return [c for c in dialect.mavlink_map.values() if "char" not in c.fieldtypes]


@pytest.mark.parametrize("zeros", [False, True])
def test_a_block_of_frames_is_the_records_of_each_frame(zeros):
    """Every message type without character fields: random payloads (one frame length per
    block), and all-zero ones (cut to one byte by MAVLink 2's truncation)."""
    rng = random.Random(3)
    enc, dec = make_encoder(1, 1), make_parser()
    rows = 0
    for cls in _types():
        size = cls.unpacker.size
        raws = []
        for _ in range(4):
            payload = bytearray(size if zeros else [rng.randrange(256) for _ in range(size)])
            if not zeros:
                payload[-1] = 1 + rng.randrange(255)  # no truncation: one length
            raws.append(frame_v2(enc, cls.id, cls.crc_extra, bytes(payload)))
        msgs = [dec.decode(bytearray(r)) for r in raws]
        codec = mavlink_codec(msgs[0])
        block = codec.encode_many("out", PEER, raws)
        assert block is not None, cls.__name__
        for raw, msg, row in zip(raws, msgs, block, strict=True):
            data = row.tobytes()
            if not _has_nan(msg):  # a NaN's bits: the block copies them, struct may not
                assert data == codec.encode("out", PEER, raw, msg), cls.__name__
            back = decode_proto(codec.schema_data, codec.schema_name, data)
            assert bytes(back["raw"]) == raw
            assert back["peer"] == "127.0.0.1:14550" and back["direction"] == "out"
            assert back["msgid"] == cls.id and back["seq"] == raw[4]
            fields = back.get("fields", {})
            for name in msg.fieldnames:
                want, got = (
                    getattr(msg, name),
                    fields.get(name, 0 if not isinstance(getattr(msg, name), list) else []),
                )
                if isinstance(want, list):
                    got = list(got) or [0] * len(want)
                    assert len(got) == len(want)
                    for w, g in zip(want, got, strict=True):
                        assert g == w or (w != w and g != g), (cls.__name__, name)
                else:
                    assert got == want or (want != want and got != got), (cls.__name__, name)
            rows += 1
    assert rows == 4 * len(_types())


def test_frames_of_different_shapes_are_not_made_as_one_block():
    enc, dec = make_encoder(1, 1), make_parser()
    cls = dialect.MAVLink_global_position_int_message
    a = frame_v2(enc, cls.id, cls.crc_extra, bytes(range(1, cls.unpacker.size + 1)))
    b = frame_v2(enc, cls.id, cls.crc_extra, bytes(cls.unpacker.size))  # truncated
    codec = mavlink_codec(dec.decode(bytearray(a)))
    assert codec.encode_many("out", PEER, [a, b]) is None
    assert codec.encode_many("out", PEER, [b"\x00" * 5]) is None  # not a frame


def test_signed_8_and_16_bit_fields_keep_their_sign():
    """Negative int8/int16 values widen to sfixed32 with their sign (RAW_IMU's int16s)."""
    enc, dec = make_encoder(1, 1), make_parser()
    cls = dialect.MAVLink_raw_imu_message
    msgs = [
        enc.raw_imu_encode(1, -1, -32768, 32767, -2, 2, -300, 5, -6, 7, 9, -40) for _ in range(3)
    ]
    raws = [frame_v2(enc, cls.id, cls.crc_extra, m.pack(enc)[10:-2]) for m in msgs]
    codec = mavlink_codec(dec.decode(bytearray(raws[0])))
    for row in codec.encode_many("in", PEER, raws):
        try:
            back = decode_proto(codec.schema_data, codec.schema_name, row.tobytes())
        except DecodeError as exc:  # pragma: no cover - the assertion says what failed
            pytest.fail(f"unreadable record: {exc}")
        f = back["fields"]
        assert (f["xacc"], f["yacc"], f["zacc"]) == (-1, -32768, 32767)
        assert (f["zgyro"], f["ymag"], f["temperature"]) == (-300, -6, -40)
