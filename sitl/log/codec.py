"""How records cross the log: typed inputs as JSON, states as protobuf, MAVLink as both.

Three codecs, each with its encoder and decoder side by side:

- `input_to_dict` / `input_from_dict`: any typed input (a frozen dataclass of `sitl.inputs`,
  `sitl.physics.plant` or another `sitl` module, or None for "no pilot") to plain JSON data and back,
  exactly (floats keep every bit: JSON writes the shortest repr that reads back the same double;
  non-finite floats are written as the strings "inf", "-inf", "nan").
- `DataclassProto`: a protobuf message type built at run time from a dataclass's type hints
  (floats as double, ints as int64, enums by number or name, tuples as repeated fields, nested
  dataclasses as nested messages, `X | None` as proto2 presence), so a vehicle state record costs
  ~20 µs to encode instead of ~100 µs as JSON and takes ~20 % less space after compression
  (measured: see docs/logs.md). `decode_proto(schema_data, name, data)` reads any such record
  back from the schema stored in the log, as a dict.
- `MavlinkProto`: one protobuf type per MAVLink message (its fields with their wire types) inside
  a record with the raw frame, the direction and the peer.

Schemas are stored as a serialized `FileDescriptorSet` (MCAP schema encoding "protobuf"), which
is what Foxglove reads without configuration.

Each codec lives in a module of its own; this one re-exports them, so `sitl.log.codec` stays the
import path: `sitl.log.codec_inputs` (typed inputs <-> JSON), `sitl.log.codec_proto` (dataclass
schemas and their fast encoder), `sitl.log.codec_mavlink` (MAVLink records),
`sitl.log.codec_blocks` (the records of many frames at once) and `sitl.log.codec_decode` (reading
protobuf records back).
"""

from __future__ import annotations

from sitl.log.codec_blocks import BlockProgram, FrameBatch, write_blocks
from sitl.log.codec_decode import decode_proto, message_to_dict
from sitl.log.codec_inputs import LogFormatError, input_from_dict, input_to_dict
from sitl.log.codec_mavlink import MavlinkProto, mavlink_codec, mavlink_codec_of_id, peer_fields
from sitl.log.codec_proto import PACKAGE, DataclassProto, file_descriptor_set

__all__ = [
    "PACKAGE",
    "BlockProgram",
    "DataclassProto",
    "FrameBatch",
    "LogFormatError",
    "MavlinkProto",
    "decode_proto",
    "file_descriptor_set",
    "input_from_dict",
    "input_to_dict",
    "mavlink_codec",
    "mavlink_codec_of_id",
    "message_to_dict",
    "peer_fields",
    "write_blocks",
]
