"""`dodeca-sitl replay LOG [--out udp:HOST:PORT] [--speed N]`: the recorded telemetry, sent again.

Every outgoing MAVLink frame of the log (`/mavlink/out/*`) is sent, in its recorded order, at its
recorded sim time divided by `--speed`, so a ground station sees the flight again. Signed frames
cannot be sent as they were (their old timestamps would be refused as replays): they are
re-signed with `--signing-key` (the current key) or sent unsigned. Frames are re-framed with the
same dialect as the runner's (pymavlink's `all`, MAVLink 2), chosen explicitly here.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import socket
import struct
import time
from typing import Any

from sitl.errors import SitlError

HELP = "re-send a log's outgoing MAVLink at its recorded timing (to a ground station)"

_SIGNED = 0x01
_SIG_LEN = 13
_EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 us from 2015-01-01 UTC


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="an MCAP log written by `dodeca-sitl run`")
    p.add_argument(
        "--out",
        default="udp:127.0.0.1:14550",
        metavar="udp:HOST:PORT",
        help="where to send (default udp:127.0.0.1:14550, where ground stations listen)",
    )
    p.add_argument(
        "--speed", default="1", metavar="N", help="replay N times faster than recorded (default 1)"
    )
    p.add_argument(
        "--signing-key",
        default=None,
        metavar="KEY",
        help="re-sign signed frames: 64 hex digits, or a passphrase (its SHA-256, as MAVProxy)",
    )


def parse_out(text: str) -> tuple[str, int]:
    kind, _, rest = text.partition(":")
    host, _, port = rest.rpartition(":")
    if kind != "udp" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SitlError(f"--out {text!r}: expected udp:HOST:PORT, e.g. udp:127.0.0.1:14550")
    return host, int(port)


def parse_speed(text: str) -> float:
    try:
        speed = float(text)
    except ValueError:
        speed = math.nan
    if not math.isfinite(speed) or speed <= 0:
        raise SitlError(f"--speed {text!r}: expected a positive number")
    return speed


def parse_key(text: str | None) -> bytes | None:
    if text is None:
        return None
    try:
        if len(text) == 64:
            return bytes.fromhex(text)
    except ValueError:
        pass
    if not text:
        raise SitlError("--signing-key '': expected 64 hex digits or a passphrase")
    return hashlib.sha256(text.encode("utf-8")).digest()


def _dialect() -> Any:
    from pymavlink.dialects.v20 import all as dialect  # the runner's dialect, chosen explicitly

    return dialect


class Reframer:
    """Strips or renews the signature of MAVLink 2 frames; other frames pass unchanged."""

    def __init__(self, key: bytes | None, link_id: int = 0) -> None:
        self.key = key
        self.link_id = link_id
        self._dialect = _dialect()
        self._last_stamp = 0

    def _crc(self, body: bytes, msgid: int) -> bytes | None:
        cls = self._dialect.mavlink_map.get(msgid)
        if cls is None:
            return None
        crc = self._dialect.x25crc(body)
        crc.accumulate(struct.pack("B", cls.crc_extra))
        return struct.pack("<H", crc.crc)

    def __call__(self, raw: bytes) -> bytes | None:
        if len(raw) < 12 or raw[0] != 0xFD or not raw[2] & _SIGNED:
            return raw
        n = raw[1]
        msgid = raw[7] | raw[8] << 8 | raw[9] << 16
        end = 10 + n
        if len(raw) < end + 2 + _SIG_LEN:
            return None  # a torn frame: nothing to send
        if self.key is None:
            header = bytes([raw[0], raw[1], raw[2] & ~_SIGNED]) + raw[3:10]
            crc = self._crc(header[1:] + raw[10:end], msgid)
            return None if crc is None else header + raw[10:end] + crc
        frame = raw[: end + 2]
        stamp = max(int((time.time() - _EPOCH_2015) * 1e5), self._last_stamp + 1)
        self._last_stamp = stamp
        tail = struct.pack("<B", self.link_id) + stamp.to_bytes(6, "little")
        sig = hashlib.sha256(self.key + frame + tail).digest()[:6]
        return frame + tail + sig


def outgoing(run_log: Any) -> list[tuple[int, int, bytes]]:
    """(log time ns, sequence, raw frame) of every recorded outgoing message, in order."""
    from sitl.log.codec import decode_proto

    out = []
    for topic in run_log.topics("/mavlink/out/"):
        ch = run_log.channels[topic]
        for m in ch.messages:
            rec = decode_proto(ch.schema_data, ch.schema_name, m.data)
            out.append((m.log_time_ns, m.sequence, rec["raw"]))
    out.sort(key=lambda r: (r[0], r[1]))
    return out


def replay(
    frames: list[tuple[int, int, bytes]], addr: tuple[str, int], speed: float, reframe: Reframer
) -> tuple[int, float]:
    """Send the frames paced at `speed`; returns (frames sent, wall seconds)."""
    if not frames:
        return 0, 0.0
    try:
        infos = socket.getaddrinfo(addr[0], addr[1], type=socket.SOCK_DGRAM)
    except OSError as exc:
        raise SitlError(f"--out {addr[0]}:{addr[1]}: cannot resolve ({exc})") from None
    family, _, _, _, sockaddr = infos[0]
    sent = 0
    t0 = frames[0][0]
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        wall0 = time.perf_counter()
        for log_ns, _, raw in frames:
            due = wall0 + (log_ns - t0) * 1e-9 / speed
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            data = reframe(raw)
            if data is None:
                continue
            try:
                sock.sendto(data, sockaddr)
                sent += 1
            except OSError:
                pass  # nobody listening (ICMP): a replay is best effort, like live telemetry
        return sent, time.perf_counter() - wall0


def run(args: argparse.Namespace) -> int:
    from sitl.log.reader import read_log

    addr = parse_out(args.out)
    speed = parse_speed(args.speed)
    reframe = Reframer(parse_key(args.signing_key))
    log = read_log(args.log)
    frames = outgoing(log)
    if not frames:
        raise SitlError(
            f"{args.log}: no outgoing MAVLink recorded (/mavlink/out/*): nothing to replay"
        )
    span = (frames[-1][0] - frames[0][0]) * 1e-9
    print(
        f"replaying {len(frames)} messages ({span:.3f} s recorded) "
        f"to udp:{addr[0]}:{addr[1]} at {speed:g}x",
        flush=True,
    )
    try:
        sent, wall = replay(frames, addr, speed, reframe)
    except KeyboardInterrupt:
        print("replay interrupted")
        return 130
    print(f"sent {sent} messages in {wall:.3f} s")
    return 0
