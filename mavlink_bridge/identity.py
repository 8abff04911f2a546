"""Who we are on the wire: HEARTBEAT fields, AUTOPILOT_VERSION, the standard modes protocol, SET_MODE, TIMESYNC.

The vehicle is ArduCopter-compatible: MAV_AUTOPILOT_ARDUPILOTMEGA with ArduCopter's custom_mode
numbers and base_mode flags. QGroundControl files MAV_TYPE_DODECAROTOR under its generic
plugin, which knows modes only through the standard modes protocol (AVAILABLE_MODES on
REQUEST_MESSAGE, CURRENT_MODE, AVAILABLE_MODES_MONITOR); `--mav-type hexarotor` selects its
ArduCopter plugin instead.
"""

from __future__ import annotations

import struct
from typing import Any

from mavlink_bridge.handlers import Context, Peer, on_message
from mavlink_bridge.wire import frame_v2, mavlink, to_int
from sitl.inputs import FlightMode, SetMode
from sitl.machine import package_version

_STD = mavlink
# (mode, standard mode, properties): every mode the vehicle flies, in ArduCopter's order.
MODES: tuple[tuple[FlightMode, int, int], ...] = (
    (FlightMode.STABILIZE, _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    (FlightMode.ALT_HOLD, _STD.MAV_STANDARD_MODE_ALTITUDE_HOLD, 0),
    (FlightMode.AUTO, _STD.MAV_STANDARD_MODE_MISSION, 0),
    (FlightMode.GUIDED, _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    (FlightMode.LOITER, _STD.MAV_STANDARD_MODE_POSITION_HOLD, 0),
    (FlightMode.RTL, _STD.MAV_STANDARD_MODE_SAFE_RECOVERY, 0),
    (FlightMode.LAND, _STD.MAV_STANDARD_MODE_LAND, 0),
)
_STANDARD_OF = {mode: std for mode, std, _ in MODES}
MODE_OF_STANDARD = {
    std: mode for mode, std, _ in MODES if std != _STD.MAV_STANDARD_MODE_NON_STANDARD
}

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)


def standard_mode_of(mode: FlightMode) -> int:
    return _STANDARD_OF.get(mode, _STD.MAV_STANDARD_MODE_NON_STANDARD)


def flight_mode_of(custom_mode: float) -> FlightMode | None:
    """An ArduCopter custom_mode number (sent as float or int) as a FlightMode; None if unknown or not whole."""
    n = to_int(custom_mode, 0, 255)
    if n is None:
        return None
    try:
        return FlightMode(n)
    except ValueError:
        return None


def sw_version() -> int:
    """flight_sw_version from the package version: major, minor, patch, type (bytes 3..0)."""
    ver = package_version()
    parts = []
    for piece in ver.split("+")[0].split(".")[:3]:
        digits = "".join(ch for ch in piece if ch.isdigit())
        parts.append(min(int(digits or 0), 255))
    while len(parts) < 3:
        parts.append(0)
    dev = "dev" in ver or "+" in ver
    kind = mavlink.FIRMWARE_VERSION_TYPE_DEV if dev else mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
    return (parts[0] << 24) | (parts[1] << 16) | (parts[2] << 8) | kind


def autopilot_version(b: Context) -> Any:
    return b.mav.autopilot_version_encode(
        CAPABILITIES,
        sw_version(),
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        b.sysid,
    )


def available_modes(b: Context, index: int) -> list[Any]:
    """AVAILABLE_MODES for one mode (index 1..N) or all of them (index 0)."""
    out = []
    for i, (mode, std, props) in enumerate(MODES, start=1):
        if index in (0, i):
            out.append(
                b.mav.available_modes_encode(
                    len(MODES), i, std, int(mode), props, mode.name.encode()
                )
            )
    return out


@on_message("SET_MODE")
def _set_mode(ctx: Context, msg: Any, peer: Peer) -> None:
    """The SET_MODE message (QGroundControl's generic plugin): answered with COMMAND_ACK for id 11, as ArduPilot does."""
    if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        ctx.refuse(f"SET_MODE: base_mode {msg.base_mode} without custom mode", peer)
        result = mavlink.MAV_RESULT_DENIED
    else:
        mode = flight_mode_of(msg.custom_mode)
        if mode is None:
            ctx.refuse(f"Mode change: unknown mode {msg.custom_mode}", peer)
            result = mavlink.MAV_RESULT_DENIED
        else:
            r = ctx.apply(SetMode(mode))
            if not r.ok and r.reason:
                ctx.statustext(r.reason, peer=peer)
            result = mavlink.MAV_RESULT_FAILED if r.result.name == "DENIED" else r.result.value
    ctx.send(
        ctx.mav.command_ack_encode(
            mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, peer.sysid, peer.compid
        ),
        peer,
    )


@on_message("TIMESYNC")
def _timesync(ctx: Context, msg: Any, peer: Peer) -> None:
    """A request (tc1 == 0) is answered with our sim time in nanoseconds and the requester's ts1."""
    if msg.tc1 == 0:
        ctx.send(ctx.mav.timesync_encode(ctx.now_us() * 1000, msg.ts1), peer)


class ProtocolVersionMessage:
    """PROTOCOL_VERSION (#300), which pymavlink 2.4.50 does not define: framed here, MAVLink 2 only.

    version / min / max = 200 (MAVLink 2.0); the hashes are zeros (unknown). Duck-types the parts
    of a pymavlink message that the bridge and the recorder use.
    """

    msg_id = 300
    crc_extra = 217  # from the message definition (checked against pymavlink's rule in the tests)
    fieldnames = [
        "version",
        "min_version",
        "max_version",
        "spec_version_hash",
        "library_version_hash",
    ]
    ordered_fieldnames = fieldnames
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    array_lengths = [0, 0, 0, 8, 8]

    def __init__(self) -> None:
        self.version = self.min_version = self.max_version = 200
        self.spec_version_hash = [0] * 8
        self.library_version_hash = [0] * 8

    def get_type(self) -> str:
        return "PROTOCOL_VERSION"

    def get_msgId(self) -> int:
        return self.msg_id

    def to_dict(self) -> dict[str, Any]:
        return {
            "mavpackettype": "PROTOCOL_VERSION",
            **{n: getattr(self, n) for n in self.fieldnames},
        }

    def pack(self, mav: Any) -> bytes:
        """The frame through `wire.frame_v2`: sequenced, and signed when the encoder signs."""
        payload = struct.pack(
            "<HHH8B8B",
            self.version,
            self.min_version,
            self.max_version,
            *self.spec_version_hash,
            *self.library_version_hash,
        )
        return frame_v2(mav, self.msg_id, self.crc_extra, payload)
