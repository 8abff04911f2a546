"""MAVLink 2 message signing: the key, what must arrive signed, and signatures in and out.

As the MAVLink signing spec (https://mavlink.io/en/guide/message_signing.html) says: a signed
frame carries link id (1 byte), a timestamp (48 bits, units of 10 us since 2015-01-01 00:00 UTC)
and the first 6 bytes of SHA-256(key + header + payload + CRC + link id + timestamp). A frame is
accepted when its signature is right and its timestamp is newer than the last one accepted on
its stream (link id, system id, component id); the first frame of a new stream is accepted if it
is no more than one minute behind our own timestamp. Our timestamp follows the wall clock and
never goes back: it is the largest of the wall clock, the last we sent plus one and the newest
timestamp accepted from a peer.

The checks are done here, not by pymavlink's parser, for two reasons: its parser records a
stream's timestamp before it checks the signature (so a forged frame with a far-future timestamp
would lock the real sender out), and each bridge peer has its own parser (so a frame replayed
from another source port would start a "new stream"). Here the stream table is one for all
peers and is only updated by frames whose signature is right.

With a key, a message that would command the vehicle (`COMMANDING`: commands, parameter sets,
mission uploads and changes, manual control, RC override, guided and attitude targets, mode
changes, FTP) is refused unless it is signed and valid: unsigned, badly signed, replayed, too old
and MAVLink 1 frames alike. Other messages (heartbeats, parameter and mission reads, stream
requests, TIMESYNC) are accepted unsigned, as a ground station needs them before it has the key;
a frame that is signed but fails the check is dropped whatever its type. Everything we send is
signed (`sign_encoder`).

The key file holds 64 hex characters (the 32-byte key) or a passphrase, which is hashed with
SHA-256 as MAVProxy's `signing setup PASSPHRASE` does.
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sitl.errors import SitlError

log = logging.getLogger(__name__)

EPOCH_2015_S = 1420070400  # 2015-01-01 00:00:00 UTC, the signing epoch
ONE_MINUTE = 6_000_000  # in signing timestamp units (10 us)
_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = 13

COMMANDING = frozenset(
    {
        "COMMAND_LONG",
        "COMMAND_INT",
        "PARAM_SET",
        "PARAM_EXT_SET",
        "MISSION_COUNT",
        "MISSION_ITEM",
        "MISSION_ITEM_INT",
        "MISSION_CLEAR_ALL",
        "MISSION_SET_CURRENT",
        "MISSION_WRITE_PARTIAL_LIST",
        "MANUAL_CONTROL",
        "RC_CHANNELS_OVERRIDE",
        "SET_POSITION_TARGET_LOCAL_NED",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_ATTITUDE_TARGET",
        "SET_MODE",
        "FILE_TRANSFER_PROTOCOL",
        "SETUP_SIGNING",
        "SET_HOME_POSITION",
        "SET_GPS_GLOBAL_ORIGIN",
    }
)


def parse_key(text: str, source: str = "key") -> bytes:
    """The 32-byte key from 64 hex characters, or SHA-256 of a passphrase (MAVProxy's `signing setup`)."""
    text = text.strip()
    if not text:
        raise SitlError(f"{source}: empty: expected 64 hex characters or a passphrase")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    """The key in a file (see `parse_key`); a file that cannot be read is a clear error."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SitlError(f"--signing-key {path}: {getattr(exc, 'strerror', None) or exc}") from None
    return parse_key(text, f"--signing-key {path}")


def wall_timestamp(now_s: float | None = None) -> int:
    """The wall clock as a signing timestamp (10 us since 2015-01-01 UTC)."""
    return int(((time.time() if now_s is None else now_s) - EPOCH_2015_S) * 100_000)


def signature(key: bytes, frame_without_signature: bytes) -> bytes:
    """The 6 signature bytes of a frame (everything up to and including link id and timestamp)."""
    return hashlib.sha256(key + frame_without_signature).digest()[:6]


class _OutgoingSigning:
    """What pymavlink's encoder reads to sign a frame; its timestamp is the Signing's, never behind the wall clock."""

    def __init__(self, owner: Signing) -> None:
        self._owner = owner
        self.secret_key = owner.key
        self.link_id = owner.link_id
        self.sign_outgoing = True
        self.allow_unsigned_callback = None
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        self.sig_count = self.badsig_count = self.goodsig_count = self.unsigned_count = (
            self.reject_count
        ) = 0

    @property
    def timestamp(self) -> int:
        return self._owner.now()

    @timestamp.setter
    def timestamp(self, value: int) -> None:  # pymavlink adds 1 after each frame it signs
        self._owner.timestamp = max(self._owner.timestamp, int(value))


class Signing:
    """A key and the replay-protection state of every stream that has sent us a valid signed frame."""

    def __init__(
        self, key: bytes, link_id: int = 0, clock: Callable[[], float] = time.time
    ) -> None:
        if len(key) != 32:
            raise SitlError(f"signing key: {len(key)} bytes, expected 32")
        self.key = key
        self.link_id = link_id
        self._clock = clock
        self.timestamp = wall_timestamp(clock())
        self.streams: dict[tuple[int, int, int], int] = {}
        self.accepted = 0
        self.refused: dict[str, int] = {
            "unsigned": 0,
            "mavlink1": 0,
            "bad_signature": 0,
            "replay": 0,
            "stale": 0,
        }

    def now(self) -> int:
        """Our timestamp: the wall clock, or later if we have sent or accepted later ones."""
        self.timestamp = max(self.timestamp, wall_timestamp(self._clock()))
        return self.timestamp

    def sign_encoder(self, encoder: Any) -> None:
        """Make a pymavlink MAVLink 2 encoder sign every frame it packs, with our timestamps."""
        encoder.signing = _OutgoingSigning(self)

    def check(self, msg: Any) -> str:
        """ "" if the message may go on, else why it is refused (and counted)."""
        frame = bytes(msg.get_msgbuf())
        commanding = msg.get_type() in COMMANDING
        if not frame or frame[0] != 0xFD:
            return self._refuse("mavlink1", msg) if commanding else ""
        if len(frame) < 12 + _SIGNATURE_LEN or not frame[2] & _SIGNED:
            return self._refuse("unsigned", msg) if commanding else ""
        if signature(self.key, frame[:-6]) != frame[-6:]:
            return self._refuse("bad_signature", msg)
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[-13], msg.get_srcSystem(), msg.get_srcComponent())
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            return self._refuse("replay", msg)
        if last is None and stamp + ONE_MINUTE < self.now():
            return self._refuse("stale", msg)
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        self.accepted += 1
        return ""

    def _refuse(self, why: str, msg: Any) -> str:
        self.refused[why] += 1
        text = {
            "unsigned": "unsigned: refused (signing on)",
            "mavlink1": "MAVLink 1: refused (signing on)",
            "bad_signature": "bad signature: refused",
            "replay": "replayed signature: refused",
            "stale": "signature over 1 min old: refused",
        }[why]
        return f"{msg.get_type()} {text}"[:50]


def signing_from_file(path: str | Path | None) -> Signing | None:
    return None if path is None else Signing(load_key(path))
