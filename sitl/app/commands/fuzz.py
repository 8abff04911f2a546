"""`dodeca-sitl fuzz`: a campaign of hostile packets over UDP against a simulator, then a health check.

The packets (`HostilePackets`) are what a broken radio, a buggy script or an attacker could send:
random datagrams; MAVLink 1 and 2 frames with a bad CRC, a wrong length byte, truncated or with
an unknown message id; and every message type the bridge handles (MANUAL_CONTROL,
RC_CHANNELS_OVERRIDE, SET_POSITION_TARGET_*, SET_ATTITUDE_TARGET, COMMAND_LONG / COMMAND_INT for
every registered command and unknown ones, PARAM_SET, the mission protocol in and out of order,
...) with NaN, +-inf, huge and out-of-range fields, in MAVLink 2 and (ids < 256) MAVLink 1.
PARAM_SET values are always ones the parameter must refuse, so a campaign leaves every
parameter as it was (which the tests check).

The command starts a simulator in this process (a `Runner` at --speed max on a thread, loopback
only), sends the packets from a socket of its own in bursts, each closed by a TIMESYNC whose
answer says the simulator has read the burst (the back-pressure that keeps the kernel's receive
buffer from dropping packets), and then checks from a second, well-behaved client that the
vehicle still streams at its rates in sim time, with finite numbers, and that SYS_STATUS counts
the bad packets. It prints one line of figures and exits 0 if everything held, 1 otherwise.
"""

from __future__ import annotations

import argparse
import logging
import math
import random
import socket
import struct
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from sitl.errors import SitlError

HELP = "send N hostile packets over UDP to a simulator in this process, then check it still flies and streams"

# values that break naive code: NaN, infinities, float32 extremes, signed zero, huge, tiny
HOSTILE_FLOATS: tuple[float, ...] = (
    math.nan,
    math.inf,
    -math.inf,
    3.4e38,
    -3.4e38,
    1e30,
    -1e30,
    1e9,
    -1e9,
    65536.0,
    -1.0,
    -0.0,
    0.0,
    0.5,
    1.0,
    2.0,
    1e-45,
    4294967296.0,
    2147483648.0,
    -2147483649.0,
    1e6,
    1000.0,
    180.0,
    -90.0,
)
_INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint8_t_mavlink_version": (0, 255),
}
# the messages the bridge acts on (mavlink_bridge.handlers.MESSAGE_HANDLERS) and the commands
HANDLED = (
    "MANUAL_CONTROL",
    "RC_CHANNELS_OVERRIDE",
    "SET_POSITION_TARGET_LOCAL_NED",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "SET_ATTITUDE_TARGET",
    "COMMAND_LONG",
    "COMMAND_INT",
    "PARAM_SET",
    "PARAM_REQUEST_READ",
    "PARAM_REQUEST_LIST",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_REQUEST_LIST",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "SET_MODE",
    "REQUEST_DATA_STREAM",
    "TIMESYNC",
    "FILE_TRANSFER_PROTOCOL",
    "HEARTBEAT",
)
_MISSION = (
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_REQUEST_LIST",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
)
# the kinds of packet, with their weights in a campaign
KINDS: tuple[tuple[str, int], ...] = (
    ("random", 8),
    ("magic_noise", 6),
    ("bad_crc", 8),
    ("bad_length", 6),
    ("truncated", 6),
    ("unknown_id", 4),
    ("hostile_v2", 34),
    ("hostile_v1", 8),
    ("command", 12),
    ("param_set", 4),
    ("mission_sequence", 4),
)


def _dialect() -> Any:
    from pymavlink.dialects.v20 import all as dialect  # the runner's dialect, chosen explicitly

    return dialect


def invalid_param_values(name: str, is_int: bool, lo: float, hi: float) -> list[float]:
    """Values (as float32 on the wire) that a parameter must refuse: not finite, out of range, fractional."""
    f32 = lambda v: struct.unpack("<f", struct.pack("<f", v))[0]  # noqa: E731
    candidates = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38]
    if math.isfinite(lo):
        candidates += [lo - 1.0, lo - abs(lo) - 1e3, lo - 1e6]
    if math.isfinite(hi):
        candidates += [hi + 1.0, hi + abs(hi) + 1e3, hi + 1e6]
    if is_int and math.isfinite(lo) and math.isfinite(hi) and hi - lo >= 1:
        candidates.append(lo + 0.5)
    out = []
    for v in candidates:
        w = f32(v)
        bad = not math.isfinite(w) or not lo <= w <= hi or (is_int and w != math.floor(w))
        if bad:
            out.append(w)
    return out


@dataclass(frozen=True, slots=True)
class ParamSpec:
    name: str
    is_int: bool
    min_value: float
    max_value: float


class HostilePackets:
    """A reproducible source of hostile datagrams for a vehicle of system `target` (seeded)."""

    def __init__(
        self,
        seed: int,
        params: Sequence[ParamSpec] = (),
        target: int = 1,
        commands: Sequence[int] = (),
    ):
        d = _dialect()
        self.d = d
        self.rng = random.Random(seed)
        self.target = target
        self.params = list(params)
        self.commands = list(commands) or [
            16,
            17,
            20,
            21,
            22,
            176,
            178,
            179,
            189,
            192,
            262,
            300,
            400,
            410,
            510,
            511,
            512,
            520,
        ]
        self.enc2 = d.MAVLink(None, srcSystem=255, srcComponent=190, use_native=False)
        self.enc1 = d.MAVLink(None, srcSystem=255, srcComponent=190, use_native=False)
        self.enc1.WIRE_PROTOCOL_VERSION = "1.0"
        self.classes = {
            cls.msgname: cls for cls in d.mavlink_map.values() if cls.msgname in HANDLED
        }
        self.names = sorted(self.classes)
        self.v1_ok = [n for n in self.names if self.classes[n].id < 256]
        self.known_ids = set(d.mavlink_map)
        names, weights = zip(*KINDS, strict=True)
        self._kinds, self._weights = list(names), list(weights)
        self.counts: dict[str, int] = dict.fromkeys(self._kinds, 0)

    # --- fields ------------------------------------------------------------------------------

    # (random() arithmetic rather than choice/randint: generating is as costly as parsing otherwise)
    def _float(self) -> float:
        x = self.rng.random()
        if x < 0.7:
            return HOSTILE_FLOATS[int(x / 0.7 * len(HOSTILE_FLOATS))]
        return (x - 0.85) * 6.6e4

    def _int(self, ftype: str) -> int:
        lo, hi = _INT_RANGES.get(ftype, (0, 255))
        x = self.rng.random()
        if x < 0.3:
            edges = (lo, hi, 0, 1, min(hi, 65535), min(hi, 65534), -1 if lo < 0 else lo)
            return edges[int(x / 0.3 * 7)]
        if x < 0.6:
            a, b = max(lo, -10), min(hi, 1000)
            return a + int((x - 0.3) / 0.3 * (b - a + 1))
        return lo + int((x - 0.6) / 0.4 * (hi - lo + 1))

    def _string(self, n: int) -> bytes:
        r = self.rng
        if self.params and r.random() < 0.5:
            return self.params[r.randrange(len(self.params))].name.encode()[:n]
        return r.randbytes(r.randint(0, n))

    def _value(self, name: str, ftype: str, length: int) -> Any:
        if ftype == "char":
            return self._string(max(1, length))
        if name == "target_system":
            return self.rng.choice((self.target, self.target, 0, 255, self.rng.randrange(256)))
        if name == "target_component":
            return self.rng.choice((1, 1, 0, self.rng.randrange(256)))
        if length:
            return [
                self._float() if ftype in ("float", "double") else self._int(ftype)
                for _ in range(length)
            ]
        if ftype in ("float", "double"):
            return self._float()
        return self._int(ftype)

    def message(self, name: str, overrides: dict[str, Any] | None = None) -> Any:
        """A message of type `name` with hostile fields (some fixed by `overrides`)."""
        cls = (
            self.classes.get(name) or self.d.mavlink_map[getattr(self.d, f"MAVLINK_MSG_ID_{name}")]
        )
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        values = []
        for fname, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
            if overrides and fname in overrides:
                values.append(overrides[fname])
            else:
                values.append(self._value(fname, ftype, lengths.get(fname, 0)))
        return cls(*values)

    def pack(self, msg: Any, v1: bool = False) -> bytes:
        enc = self.enc1 if v1 else self.enc2
        enc.srcSystem = self.rng.choice((255, 255, 245, 1, 0, self.rng.randrange(256)))
        enc.srcComponent = self.rng.choice((190, 0, 1, self.rng.randrange(256)))
        enc.seq = self.rng.randrange(256)
        return bytes(msg.pack(enc))

    # --- packets -----------------------------------------------------------------------------

    def _param_set(self) -> Any:
        """A PARAM_SET the vehicle must refuse: a known name with a bad value, or an unknown name."""
        r = self.rng
        if not self.params or r.random() < 0.2:
            name = b"X_" + r.randbytes(r.randint(0, 14)).replace(b"\0", b"_")
            return self.message("PARAM_SET", {"param_id": name[:16], "target_system": self.target})
        p = self.params[r.randrange(len(self.params))]
        value = r.choice(invalid_param_values(p.name, p.is_int, p.min_value, p.max_value))
        return self.message(
            "PARAM_SET",
            {"param_id": p.name.encode(), "param_value": value, "target_system": self.target},
        )

    def _valid_frame(self) -> bytes:
        name = self.rng.choice(self.names)
        return self.pack(self._param_set() if name == "PARAM_SET" else self.message(name), v1=False)

    def one(self) -> list[bytes]:
        """The datagrams of one draw (a mission sequence is several)."""
        r = self.rng
        kind = r.choices(self._kinds, self._weights)[0]
        self.counts[kind] += 1
        if kind == "random":
            return [r.randbytes(r.choice((0, 1, 2, 5, 11, 20, 60, 280)))]
        if kind == "magic_noise":
            body = r.randbytes(r.randint(0, 40))
            return [bytes([r.choice((0xFD, 0xFE))]) + body]
        if kind == "bad_crc":
            f = bytearray(self._valid_frame())
            i = r.randrange(1, len(f))
            f[i] ^= 1 << r.randrange(8)
            return [bytes(f)]
        if kind == "bad_length":
            f = bytearray(self._valid_frame())
            f[1] = r.randrange(256)
            return [bytes(f)]
        if kind == "truncated":
            whole = self._valid_frame()
            return [whole[: r.randrange(1, len(whole))]]
        if kind == "unknown_id":
            msgid = r.randrange(2**24)
            while msgid in self.known_ids:
                msgid = r.randrange(2**24)
            payload = r.randbytes(r.randint(1, 40))
            hdr = struct.pack(
                "<BBBBBBBHB",
                0xFD,
                len(payload),
                0,
                0,
                r.randrange(256),
                255,
                190,
                msgid & 0xFFFF,
                msgid >> 16,
            )
            return [hdr + payload + struct.pack("<H", r.randrange(65536))]
        if kind in ("hostile_v2", "hostile_v1"):
            v1 = kind == "hostile_v1"
            name = r.choice(self.v1_ok if v1 else self.names)
            if (
                name == "PARAM_SET"
            ):  # only values that must be refused: a campaign changes no parameter
                return [self.pack(self._param_set(), v1=v1)]
            return [self.pack(self.message(name), v1=v1)]
        if kind == "command":
            cmd = r.choice(self.commands) if r.random() < 0.9 else r.randrange(65536)
            name = r.choice(("COMMAND_LONG", "COMMAND_INT"))
            return [self.pack(self.message(name, {"command": cmd, "target_system": self.target}))]
        if kind == "param_set":
            return [self.pack(self._param_set())]
        # a mission exchange, in and out of order: count, items (some seq wrong), acks, requests
        seqs = list(range(r.randint(0, 6)))
        out = [
            self.pack(
                self.message(
                    "MISSION_COUNT",
                    {"count": len(seqs), "target_system": self.target, "target_component": 1},
                )
            )
        ]
        if r.random() < 0.5:
            r.shuffle(seqs)
        for s in seqs:
            name = r.choice(_MISSION)
            over: dict[str, Any] = {"target_system": self.target, "target_component": 1}
            if name in (
                "MISSION_ITEM_INT",
                "MISSION_ITEM",
                "MISSION_REQUEST_INT",
                "MISSION_REQUEST",
                "MISSION_SET_CURRENT",
            ):
                over["seq"] = s if r.random() < 0.7 else r.randrange(65536)
            out.append(self.pack(self.message(name, over)))
        return out

    def stream(self, n: int) -> Iterator[bytes]:
        """`n` datagrams."""
        sent = 0
        while sent < n:
            for dgram in self.one():
                if sent >= n:
                    return
                sent += 1
                yield dgram


def param_specs(infos: Any) -> list[ParamSpec]:
    """Specs of a parameter table (`sitl.inputs.ParamInfo`s: the bridge's `params.info.values()`)."""
    return [ParamSpec(p.name, p.is_int, p.min_value, p.max_value) for p in infos]


# --- the command -----------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--packets",
        type=int,
        default=100_000,
        metavar="N",
        help="hostile datagrams to send (default 100000)",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the packet generator (default 0)"
    )
    p.add_argument(
        "--burst",
        type=int,
        default=200,
        metavar="N",
        help="datagrams per burst; each burst ends with a TIMESYNC the simulator must answer (default 200)",
    )
    p.add_argument(
        "--params", metavar="FILE", help="airframe parameter file (default: params/dodeca_pav.toml)"
    )


@dataclass(frozen=True, slots=True)
class FuzzReport:
    packets: int
    wall_s: float
    sim_s: float
    bursts_answered: int
    bursts: int
    errors_comm: int
    handler_errors: int
    encode_errors: int
    stream_hz: dict[str, float]
    finite: bool
    params_unchanged: bool

    def ok(self, expected_hz: dict[str, float]) -> bool:
        rates = all(
            abs(self.stream_hz.get(k, 0.0) - hz) <= 0.1 * hz for k, hz in expected_hz.items()
        )
        return (
            rates
            and self.finite
            and self.params_unchanged
            and self.handler_errors == 0
            and self.bursts_answered == self.bursts
            and self.errors_comm > 0
        )


def udp_client() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def drain(sock: socket.socket) -> None:
    """Throw away what is waiting (telemetry of the campaign), so that what follows is fresh."""
    timeout = sock.gettimeout()
    sock.setblocking(False)
    try:
        while True:
            sock.recv(65535)
    except (BlockingIOError, InterruptedError):
        pass
    finally:
        sock.settimeout(timeout)


def wait_timesync(sock: socket.socket, parser: Any, ts1: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65535)
        except (TimeoutError, BlockingIOError):
            continue
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "TIMESYNC" and m.ts1 == ts1:  # (tc1 is 0 in an answer at sim time 0)
                return True
    return False


def measure_streams(
    sock: socket.socket, sim_s: float, timeout_s: float
) -> tuple[dict[str, float], bool, int]:
    """Stream rates (Hz of sim time, from time_boot_ms) over `sim_s` simulated seconds; finite; errors_comm."""
    d = _dialect()
    parser = d.MAVLink(None, srcSystem=0, srcComponent=0, use_native=False)
    parser.robust_parsing = True
    seen: dict[str, list[int]] = {
        "ATTITUDE": [],
        "LOCAL_POSITION_NED": [],
        "GLOBAL_POSITION_INT": [],
        "VFR_HUD": [],
    }
    finite = True
    errors = -1
    first_ms = None
    deadline = time.monotonic() + timeout_s
    last_ms = 0
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65535)
        except (TimeoutError, BlockingIOError):
            continue
        for m in parser.parse_buffer(data) or []:
            t = m.get_type()
            if t == "SYSTEM_TIME":
                last_ms = m.time_boot_ms
            if t == "SYS_STATUS":
                errors = m.errors_comm
            if t in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
                if first_ms is None:
                    first_ms = m.time_boot_ms
                last_ms = max(last_ms, m.time_boot_ms)
                seen[t].append(m.time_boot_ms)
                vals = [v for v in m.to_dict().values() if isinstance(v, float)]
                finite = finite and all(math.isfinite(v) for v in vals)
            if t == "VFR_HUD":
                seen[t].append(last_ms)
                finite = finite and all(
                    math.isfinite(v) for v in (m.airspeed, m.groundspeed, m.alt, m.climb)
                )
        if first_ms is not None and last_ms - first_ms >= sim_s * 1000:
            break
    rates = {}
    if first_ms is not None:
        span_s = max(1e-3, (last_ms - first_ms) / 1000.0)
        for k, ts in seen.items():
            rates[k] = sum(1 for x in ts if first_ms <= x < first_ms + span_s * 1000) / span_s
    return rates, finite, errors


def run(args: argparse.Namespace) -> int:
    from sitl.app.runner import Runner
    from sitl.params import load_params

    if args.packets < 1 or args.burst < 1:
        raise SitlError(
            f"--packets {args.packets} / --burst {args.burst}: expected positive numbers"
        )
    params = load_params(args.params)
    logging.getLogger("mavlink_bridge").setLevel(
        logging.WARNING
    )  # one INFO line per refusal is most of the cost
    watcher = udp_client()
    attacker = udp_client()
    syncer = udp_client()  # its own peer: hostile traffic cannot slow or fill what it reads
    runner = Runner(params, listen=("127.0.0.1", 0), outs=[watcher.getsockname()[:2]], speed=None)
    bridge = runner.bridge
    before = {n: bridge.params.value(n) for n in bridge.params.names}
    specs = param_specs(bridge.params.info.values())
    gen = HostilePackets(args.seed, specs, target=1)
    thread = threading.Thread(target=runner.run, daemon=True)
    thread.start()
    addr = bridge.listen_addr
    d = _dialect()
    sync = d.MAVLink(None, srcSystem=200, srcComponent=190, use_native=False)
    parser = d.MAVLink(None, srcSystem=0, srcComponent=0, use_native=False)
    parser.robust_parsing = True
    wall0 = time.perf_counter()
    sent = answered = bursts = 0
    try:
        stream = gen.stream(args.packets)
        while sent < args.packets:
            for dgram in stream:
                try:
                    attacker.sendto(dgram, addr)
                except OSError:
                    pass
                sent += 1
                if sent % args.burst == 0:
                    break
            bursts += 1
            ts1 = bursts
            syncer.sendto(sync.timesync_encode(0, ts1).pack(sync), addr)
            answered += wait_timesync(syncer, parser, ts1, 10.0)
        wall = time.perf_counter() - wall0
        drain(watcher)
        rates, finite, errors_wire = measure_streams(watcher, 5.0, 30.0)
        after = {n: bridge.params.value(n) for n in bridge.params.names}
    finally:
        runner.stop()
        thread.join(timeout=10)
        runner.close()
        for sock in (watcher, attacker, syncer):
            sock.close()
    t = runner.vehicle.telemetry()
    state_finite = finite and all(
        math.isfinite(v) for v in (*t.plant.pos_ned_m, *t.plant.vel_ned_m_s)
    )
    same = all(
        before[n] == after[n] or (math.isnan(before[n]) and math.isnan(after[n])) for n in before
    )
    rep = FuzzReport(
        sent,
        wall,
        runner.vehicle.time_us / 1e6,
        answered,
        bursts,
        bridge.errors_comm,
        bridge.handler_errors,
        bridge.encode_errors,
        rates,
        state_finite,
        same,
    )
    expected = {"ATTITUDE": 25.0, "LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 10.0}
    ok = rep.ok(expected)
    print(
        f"dodeca-sitl fuzz: {rep.packets} hostile datagrams in {rep.wall_s:.1f} s ({rep.packets / rep.wall_s:.0f}/s), "
        f"{rep.bursts_answered}/{rep.bursts} bursts answered, errors_comm {rep.errors_comm} "
        f"(SYS_STATUS {errors_wire}), handler errors {rep.handler_errors}, encode errors {rep.encode_errors}, "
        f"streams "
        + ", ".join(f"{k} {v:.1f} Hz" for k, v in rep.stream_hz.items())
        + f", state finite {rep.finite}, parameters unchanged {rep.params_unchanged}: {'OK' if ok else 'FAILED'}",
        flush=True,
    )
    return 0 if ok else 1
