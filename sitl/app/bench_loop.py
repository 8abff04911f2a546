"""Full-loop figures of `dodeca-sitl bench`: the runner, its sockets and the recorder.

Every run is the real thing, in this process (the runner of `sitl.app.runner`, its UDP
socket on 127.0.0.1, the MCAP recorder of `sitl.log.recorder`) or, for the start-up time, the
installed command in a subprocess. A figure that cannot be measured comes back as None, with the
reason in the notes; none is ever estimated.

- full_loop_rtf: hovering at 10 m in GUIDED, --speed max, the default telemetry streams to one
  UDP sink that reads nothing, the recorder on at its default rates (simulated s per wall s).
- full_loop_rtf_no_io: the same with no peer and no log.
- full_loop_rtf_manoeuvres: as full_loop_rtf, flying GUIDED position targets 20 m apart.
- recorder_cost_pct: the wall time the recorder adds to the full loop, per repeat from two
  adjacent runs (with and without the log), then the median over repeats.
- log_mb_per_min: the recorder's file size per simulated minute (a run of max(S, 30) s).
- live_view_cost_pct: the wall time the live view (`run --foxglove`, sitl.app.live) adds to the
  full loop with the recorder, with one Foxglove WebSocket client (a subprocess, subscribed to
  every channel and reading all it is sent), per repeat from two adjacent runs, then the median.
- realtime_error_pct, telemetry_jitter_p99_ms, ack_latency_p99_ms (and ack_latency_max_ticks,
  in physics ticks of sim time): --speed 1, a pymavlink client in a subprocess (a ground station
  is another process: a thread would share our GIL and add its waits) sending
  MAV_CMD_REQUEST_MESSAGE every 50 ms; send times are taken at the bridge's send call, after a
  0.2 s warm-up.
- flood_realtime_error_pct: --speed 1 with the sink peer and the recorder, hovering, while a
  subprocess sends 20,000 messages in 2 s from three peers (heartbeats, PARAM_REQUEST_READ,
  REQUEST_MESSAGE commands, TIMESYNC requests): how far sim time falls behind wall time over 2
  simulated seconds, in % (issue 6); flood_messages_in says how many the vehicle read and handled.
- ready_s: launch `dodeca-sitl run` to an accepted arm in GUIDED, wall seconds (warm caches).
- rss_mb: peak resident memory of a subprocess flying the full loop with an unlimited battery.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from sitl.inputs import FlightMode, GuidedTarget
from sitl.params import Params
from sitl.physics.layout import X_POS

ROOT = Path(__file__).resolve().parents[2]  # the project root
LOOP_KEYS = (
    "full_loop_rtf",
    "full_loop_rtf_no_io",
    "full_loop_rtf_manoeuvres",
    "recorder_cost_pct",
    "log_mb_per_min",
    "live_view_cost_pct",
    "realtime_error_pct",
    "telemetry_jitter_p99_ms",
    "ack_latency_p99_ms",
    "ack_latency_max_ticks",
    "flood_realtime_error_pct",
    "ready_s",
    "rss_mb",
)
HOVER_ALT_M = 10.0
REALTIME_S_MAX = 10.0  # the --speed 1 run's length: max(S, 5) s of wall time, at most this


def _p99(values: list[float]) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, math.ceil(0.99 * len(s)) - 1)]


class _Sink:
    """A UDP socket on 127.0.0.1 that never reads: the telemetry peer of the full loop."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr: tuple[str, int] = self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()


def _runner(
    params: Params,
    outs: list[tuple[str, int]],
    log_path: Path | None,
    speed: float | None,
    live: Any = None,
) -> Any:
    from sitl.app.runner import Runner

    hooks: list[Any] = []
    if log_path is not None:
        from sitl.log.recorder import McapRecorder

        hooks.append(McapRecorder(log_path))
    if live is not None:
        hooks.append(live)
    runner = Runner(params, listen=("127.0.0.1", 0), outs=outs, speed=speed, hooks=hooks)
    runner.vehicle.start_hover(HOVER_ALT_M, FlightMode.GUIDED)
    return runner


def _drain(runner: Any) -> float:
    """Wall seconds for the hooks to write out what they hold (the recorder batches its records:
    a timed window pays for the records of its own ticks, not the next window or the close).
    The chunk goes to the writer thread as in a run; its compression is not waited for."""
    t0 = time.perf_counter()
    for h in runner.hooks:
        flush = getattr(h, "flush", None)
        if flush is not None:
            flush()
    return time.perf_counter() - t0


_LIVE_CHILD = """
import json, sys
from websockets.sync.client import connect
port, n = int(sys.argv[1]), 0
with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
             max_size=None) as ws:
    told = False
    while True:
        try:
            frame = ws.recv(timeout=30)
        except Exception:
            break
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                subs = [{"id": c["id"], "channelId": c["id"]} for c in msg["channels"]]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        elif frame[0] == 1:
            n += 1
            if not told:
                print("subscribed", flush=True)
                told = True
print(n, flush=True)
"""


class _LiveClient:
    """A live view on a free loopback port and one Foxglove WebSocket client of it in a
    subprocess, subscribed to every channel (`start` after the run's first ticks)."""

    def __init__(self) -> None:
        from sitl.app.live import FoxglovePublisher, LiveView

        self.view = LiveView(FoxglovePublisher("127.0.0.1", 0), speed=None)
        self.proc: Any = None

    def start(self, runner: Any) -> None:
        port = self.view.publisher.port  # type: ignore[attr-defined]
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _LIVE_CHILD, str(port)],
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:  # the sim runs on until the client has a message
            runner.run(0.05)
            line = self._line(0.0)
            if line == "subscribed":
                return
        raise RuntimeError("the live view's client did not subscribe within 60 s")

    def _line(self, timeout_s: float) -> str:
        import select

        assert self.proc is not None and self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        return self.proc.stdout.readline().strip() if ready else ""

    def close(self) -> None:
        if self.proc is not None:
            try:
                self.proc.wait(timeout=40)  # the server stopped: the client ends
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _full_loop(
    params: Params,
    seconds: float,
    peer: bool,
    log: bool,
    manoeuvres: bool = False,
    live: bool = False,
) -> tuple[float, float]:
    """(rtf, log MB per simulated minute) of one run; the first 0.2 s are a warm-up (with
    `live`, then the run until its client has subscribed)."""
    sink = _Sink() if peer else None
    client = _LiveClient() if live else None
    with tempfile.TemporaryDirectory(prefix="dodeca-bench-") as tmp:
        path = Path(tmp) / "bench.mcap" if log else None
        view = client.view if client is not None else None
        runner = _runner(params, [sink.addr] if sink else [], path, None, view)
        try:
            runner.run(0.2)
            if client is not None:
                client.start(runner)
            _drain(runner)
            if manoeuvres:
                wall = 0.0
                legs = max(1, round(seconds / 2.0))
                for k in range(legs):
                    north = 20.0 if k % 2 == 0 else 0.0
                    runner.vehicle.handle(GuidedTarget(pos_ned_m=(north, 0.0, -HOVER_ALT_M)))
                    wall += runner.run(seconds / legs).wall_s
                wall += _drain(runner)
                rtf = seconds / wall
            else:
                rtf = seconds / (runner.run(seconds).wall_s + _drain(runner))
            alt = -runner.vehicle.plant.x[X_POS + 2]
        finally:
            runner.close()
            if sink:
                sink.close()
            if client is not None:
                client.close()
        if abs(alt - HOVER_ALT_M) > 5.0:
            raise RuntimeError(f"the benchmark flight did not hold its altitude: {alt:.1f} m")
        mb_per_min = (
            path.stat().st_size / 1e6 / ((seconds + 0.2) / 60.0) if path is not None else math.nan
        )
    return rtf, mb_per_min


def _median_loop(params: Params, seconds: float, repeats: int, **kw: Any) -> tuple[float, float]:
    runs = [_full_loop(params, seconds, **kw) for _ in range(repeats)]
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


_ACK_CHILD = """
import json, socket, sys, time
from mavlink_bridge.wire import make_encoder, make_parser, mavlink as m
port, seconds = int(sys.argv[1]), float(sys.argv[2])
enc, parser = make_encoder(255, 190), make_parser()
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
sock.settimeout(0.05)
target = ("127.0.0.1", port)
hb = enc.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
print("ready", flush=True)
sys.stdin.readline()
latencies, next_hb, stop = [], 0.0, time.perf_counter() + seconds
while time.perf_counter() < stop:
    now = time.perf_counter()
    if now >= next_hb:
        next_hb = now + 1.0
        sock.sendto(hb.pack(enc), target)
    cmd = enc.command_long_encode(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                  m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    t0 = time.perf_counter()
    sock.sendto(cmd.pack(enc), target)
    deadline = t0 + 0.5
    while time.perf_counter() < deadline:
        try:
            data = sock.recv(65536)
        except TimeoutError:
            continue
        if any(g.get_type() == "COMMAND_ACK" and g.command == m.MAV_CMD_REQUEST_MESSAGE
               for g in parser.parse_buffer(data) or []):
            latencies.append((time.perf_counter() - t0) * 1e3)
            break
    rest = t0 + 0.05 - time.perf_counter()
    if rest > 0:
        time.sleep(rest)
print(json.dumps(latencies), flush=True)
"""


class _AckClient:
    """A MAVLink 2 client in a subprocess (its own interpreter: no GIL shared with the simulator,
    as a real ground station): heartbeats once a second, MAV_CMD_REQUEST_MESSAGE every 50 ms,
    and the wall time from each command's send to its COMMAND_ACK."""

    def __init__(self, target: tuple[str, int], seconds: float) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _ACK_CHILD, str(target[1]), str(seconds)],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self.latencies_ms: list[float] = []
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            self.close()
            raise RuntimeError("the acking client did not start")

    def start(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def finish(self) -> None:
        """Wait for the client's run to end and read its latencies."""
        import json

        assert self.proc.stdout is not None
        out, _ = self.proc.communicate(timeout=60)
        self.latencies_ms = [float(x) for x in json.loads(out.strip().splitlines()[-1])]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _realtime(params: Params, seconds: float, log: bool = True) -> dict[str, float]:
    """One --speed 1 run with a sink peer, the recorder (if `log`) and an acking client."""
    from mavlink_bridge.streams import STREAM_BY_ID
    from mavlink_bridge.wire import mavlink

    stream_names = {
        mavlink.mavlink_map[i].msgname for i in STREAM_BY_ID if i in mavlink.mavlink_map
    }
    sink = _Sink()
    with tempfile.TemporaryDirectory(prefix="dodeca-bench-") as tmp:
        runner = _runner(params, [sink.addr], Path(tmp) / "rt.mcap" if log else None, 1.0)
        bridge, vehicle = runner.bridge, runner.vehicle
        sends: dict[str, list[float]] = {}
        cmd_ticks: list[int] = []
        ack_ticks: list[int] = []
        # instrumented on this instance only: _sendto(datagram, addr, [(frame, message), ...])
        sendto, receive = bridge._sendto, bridge._receive

        warm = [False]  # the warm-up's sends (first frames, imports) are not the running loop's

        def name(raw: bytes) -> str:  # from the frame: without hooks a frame has no message
            cls = mavlink.mavlink_map.get(int.from_bytes(raw[7:10], "little"))
            return cls.msgname if cls is not None else "UNKNOWN"

        def timed_sendto(data: bytes, addr: tuple[str, int], frames: Any) -> None:
            # one datagram, maybe several frames: each frame's send time is the datagram's
            if not warm[0]:
                pass
            elif addr == sink.addr:
                now = time.perf_counter()
                for raw, _ in frames:
                    sends.setdefault(name(raw), []).append(now)
            elif any(name(raw) == "COMMAND_ACK" for raw, _ in frames):
                ack_ticks.append(vehicle.tick)
            sendto(data, addr, frames)

        def noted_receive(data: bytes, addr: tuple[str, int]) -> None:
            if addr != sink.addr:
                cmd_ticks.append(vehicle.tick)
            receive(data, addr)

        bridge._sendto = timed_sendto
        bridge._receive = noted_receive
        client = _AckClient(bridge.listen_addr, seconds - 0.2)
        try:
            runner.run(0.2)
            warm[0] = True
            client.start()
            stats = runner.run(seconds)
            client.finish()
        finally:
            client.close()
            runner.close()
            sink.close()
    jitter: list[float] = []
    for msg_name, times in sends.items():
        if msg_name not in stream_names:
            continue  # acks, status texts: not periodic
        gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
        if len(gaps) >= 10:
            nominal = statistics.median(gaps)
            jitter += [abs(g - nominal) * 1e3 for g in gaps]
    out = {"realtime_error_pct": abs(stats.sim_s - stats.wall_s) / stats.wall_s * 100.0}
    if jitter:
        out["telemetry_jitter_p99_ms"] = _p99(jitter)
    if client.latencies_ms:
        out["ack_latency_p99_ms"] = _p99(client.latencies_ms)
        out["ack_latency_samples"] = float(len(client.latencies_ms))
    # every datagram the client sends is heard at one poll; its ACK goes out in the same tick
    if ack_ticks and cmd_ticks:
        out["ack_latency_max_ticks"] = float(
            max(a - max((c for c in cmd_ticks if c <= a), default=a) for a in ack_ticks)
        )
    return out


FLOOD_MESSAGES = 20_000
FLOOD_PEERS = 3
FLOOD_S = 2.0
_FLOOD_CHILD = """
import socket, sys, time
from mavlink_bridge.wire import make_encoder, mavlink as M
port, messages, peers, seconds = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
target = ("127.0.0.1", port)
socks, encs, frames = [], [], []
for i in range(peers):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    socks.append(s)
    enc = make_encoder(240 + i, 190)
    encs.append(enc)
    frames.append([enc.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(enc),
                   enc.param_request_read_encode(1, 1, b"", i * 7 % 50).pack(enc),
                   enc.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                           M.MAVLINK_MSG_ID_SYS_STATUS, 0, 0, 0, 0, 0, 0).pack(enc)])
print("ready", flush=True)
sys.stdin.readline()
sent, wall0 = 0, time.monotonic()
while sent < messages:
    due = min(messages, int((time.monotonic() - wall0) / seconds * messages) + 50)
    while sent < due:
        p = sent % peers
        if sent % 4 == 3:
            raw = encs[p].timesync_encode(0, sent).pack(encs[p])
        else:
            raw = frames[p][sent // peers % 3]
        socks[p].sendto(raw, target)
        sent += 1
    time.sleep(0.0005)
print(sent, time.monotonic() - wall0, flush=True)
"""


def _flood(params: Params, log: bool = True) -> dict[str, float]:
    """--speed 1 under the flood of issue 6 (a subprocess, so that it does not share our GIL)."""
    sink = _Sink()
    with tempfile.TemporaryDirectory(prefix="dodeca-bench-") as tmp:
        runner = _runner(params, [sink.addr], Path(tmp) / "flood.mcap" if log else None, 1.0)
        child = subprocess.Popen(
            [
                sys.executable,
                "-c",
                _FLOOD_CHILD,
                str(runner.bridge.listen_addr[1]),
                str(FLOOD_MESSAGES),
                str(FLOOD_PEERS),
                str(FLOOD_S),
            ],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert child.stdin is not None and child.stdout is not None
            if child.stdout.readline().strip() != "ready":
                raise RuntimeError("the flood sender did not start")
            runner.run(0.2)
            in0 = runner.bridge.messages_in
            child.stdin.write("go\n")
            child.stdin.flush()
            stats = runner.run(FLOOD_S)
            handled = runner.bridge.messages_in - in0
            child.wait(timeout=60)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
            runner.close()
            sink.close()
    if runner.vehicle.plant.x[X_POS + 2] > -HOVER_ALT_M + 5.0:
        raise RuntimeError("the vehicle did not hold its altitude under the flood")
    return {
        "flood_realtime_error_pct": abs(stats.sim_s - stats.wall_s) / stats.wall_s * 100.0,
        "flood_messages_in": float(handled),
    }


def _ready_s(timeout_s: float = 60.0) -> float:
    """Wall seconds from launching `dodeca-sitl run` to an accepted arm in GUIDED."""
    from mavlink_bridge.wire import make_encoder, make_parser
    from mavlink_bridge.wire import mavlink as m

    enc, parser = make_encoder(255, 190), make_parser()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    listen = _free_udp_port()
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl.app.cli",
            "run",
            "--speed",
            "1",
            "--no-log",
            "--listen",
            f"127.0.0.1:{listen}",
            "--out",
            f"udp:127.0.0.1:{sock.getsockname()[1]}",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        target = ("127.0.0.1", listen)
        next_try = 0.0
        while time.perf_counter() - t0 < timeout_s:
            now = time.perf_counter()
            if now >= next_try:
                next_try = now + 0.1
                guided = enc.command_long_encode(
                    1,
                    1,
                    m.MAV_CMD_DO_SET_MODE,
                    0,
                    m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    float(FlightMode.GUIDED.value),
                    0,
                    0,
                    0,
                    0,
                    0,
                )
                arm = enc.command_long_encode(
                    1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                )
                for msg in (guided, arm):
                    sock.sendto(msg.pack(enc), target)
            try:
                data = sock.recv(65536)
            except (TimeoutError, ConnectionRefusedError):
                continue
            for g in parser.parse_buffer(data) or []:
                if (
                    g.get_type() == "COMMAND_ACK"
                    and g.command == m.MAV_CMD_COMPONENT_ARM_DISARM
                    and g.result == m.MAV_RESULT_ACCEPTED
                ):
                    return time.perf_counter() - t0
        raise RuntimeError(f"no accepted arm within {timeout_s:.0f} s")
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        sock.close()


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port: int = s.getsockname()[1]
    s.close()
    return port


_RSS_CHILD = """
import dataclasses, resource, sys
from sitl.app.bench_loop import _full_loop
from sitl.params import load_params
p = load_params(sys.argv[2] if len(sys.argv) > 2 else None)
p = dataclasses.replace(p, battery=dataclasses.replace(p.battery, unlimited=True))
_full_loop(p, float(sys.argv[1]), peer=True, log=True)
# this process's own peak (VmHWM: reset at exec); ru_maxrss keeps the parent's at the fork
try:
    with open("/proc/self/status") as f:
        print(next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")) / 1024.0)
except (OSError, StopIteration):
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
"""


def _rss_mb(params: Params, seconds: float) -> float:
    """Peak RSS (MB) of a fresh process flying the full loop for `seconds` (unlimited battery)."""
    args = [sys.executable, "-c", _RSS_CHILD, str(seconds)]
    if params.source:
        args.append(params.source)
    out = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=7200, check=True)
    return float(out.stdout.split()[-1])


def loop_figures(
    params: Params, seconds: float, repeats: int, rss_seconds: float | None = None
) -> tuple[dict[str, Any], dict[str, str], dict[str, list[float]]]:
    """The full-loop figures, the notes on any that could not be measured, and the samples of
    the figures measured more than once (their median and spread are `bench.settle`'s)."""
    figures: dict[str, Any] = {k: None for k in LOOP_KEYS}
    notes: dict[str, str] = {}
    try:
        import sitl.app.runner  # noqa: F401
    except ImportError as exc:
        return (
            figures,
            {k: f"the MAVLink runner is not available ({exc})" for k in LOOP_KEYS},
            {},
        )
    try:
        import sitl.log.recorder  # noqa: F401

        have_log = True
    except ImportError as exc:
        have_log = False
        notes["log_mb_per_min"] = notes["recorder_cost_pct"] = (
            f"the recorder is not available ({exc})"
        )
    params = dataclasses.replace(
        params, battery=dataclasses.replace(params.battery, unlimited=True)
    )
    from sitl import jitcache

    jitcache.load_kernels()
    jitcache.fused_loop(wait=True)  # a first run's background compilation: not in the figures
    from sitl.app.runner import freeze_startup_objects

    freeze_startup_objects()  # as `dodeca-sitl run` does before its loop
    # The four full-loop runs of a repeat one after the other (interleaved, not in blocks), so
    # that a change in the machine's load between blocks does not show up as a figure: the
    # recorder's cost is taken per repeat from its two adjacent runs, with and without the log.
    samples: dict[str, list[float]] = {
        "full_loop_rtf": [],
        "full_loop_rtf_no_io": [],
        "full_loop_rtf_manoeuvres": [],
    }
    if have_log:
        samples["recorder_cost_pct"] = []
    try:
        import foxglove  # noqa: F401
        import websockets  # noqa: F401

        have_live = True
        samples["live_view_cost_pct"] = []
    except ImportError as exc:
        have_live = False
        notes["live_view_cost_pct"] = f"the live view or its test client is not available ({exc})"
    mbs: list[float] = []
    for _ in range(repeats):
        rtf, mb = _full_loop(params, seconds, peer=True, log=have_log)
        samples["full_loop_rtf"].append(rtf)
        mbs.append(mb)
        if have_log:
            rtf_no_log = _full_loop(params, seconds, peer=True, log=False)[0]
            samples["recorder_cost_pct"].append((rtf_no_log / rtf - 1.0) * 100.0)
        if have_live:
            rtf_live = _full_loop(params, seconds, peer=True, log=have_log, live=True)[0]
            samples["live_view_cost_pct"].append((rtf / rtf_live - 1.0) * 100.0)
        samples["full_loop_rtf_no_io"].append(_full_loop(params, seconds, peer=False, log=False)[0])
        samples["full_loop_rtf_manoeuvres"].append(
            _full_loop(params, seconds, peer=True, log=have_log, manoeuvres=True)[0]
        )
    rtf = statistics.median(samples["full_loop_rtf"])
    figures["full_loop_rtf"] = rtf
    figures["full_loop_rtf_no_io"] = statistics.median(samples["full_loop_rtf_no_io"])
    if have_log:
        # a file's fixed part (schemas, metadata, summary) would dominate a short run's rate
        log_s = max(seconds, 30.0)
        figures["log_mb_per_min"] = (
            statistics.median(mbs)
            if log_s == seconds
            else _full_loop(params, log_s, peer=True, log=True)[1]
        )
        figures["log_sim_s"] = log_s
    # Where a full-loop tick goes: wall microseconds per physics tick, and the autopilot's own
    # Python cost per 250 Hz tick (sitl.app.autopilot_bench, the autopilot part's figure).
    figures["full_loop_us_per_tick"] = 1e6 / (rtf * params.rates.physics_hz)
    figures["full_loop_us_per_tick_no_io"] = 1e6 / (
        figures["full_loop_rtf_no_io"] * params.rates.physics_hz
    )
    try:
        from sitl.app.autopilot_bench import tick_cost_us

        figures["autopilot_us_per_tick"] = tick_cost_us(params, min(max(seconds, 2.0), 20.0))[
            "median_us"
        ]
    except ImportError as exc:
        notes["autopilot_us_per_tick"] = f"sitl.app.autopilot_bench is not available ({exc})"
    rt_s = min(max(seconds, 5.0), REALTIME_S_MAX)
    rt_keys = (
        "realtime_error_pct",
        "telemetry_jitter_p99_ms",
        "ack_latency_p99_ms",
        "ack_latency_max_ticks",
    )
    try:  # the send and receive calls are timed on the bridge instance (its _sendto, _receive)
        figures.update(_realtime(params, rt_s, log=have_log))
        figures["realtime_s"] = rt_s
        if have_log:
            no_log = _realtime(params, rt_s, log=False)
            for k in rt_keys[:3]:
                if k in no_log:
                    figures[k + "_no_log"] = no_log[k]
    except AttributeError as exc:
        notes.update(
            {k: f"the bridge's send/receive calls cannot be timed ({exc})" for k in rt_keys}
        )
    for k in rt_keys:
        if figures.get(k) is None and k not in notes:
            notes[k] = "no samples in the real-time run"
    try:
        floods = [_flood(params, log=have_log) for _ in range(repeats)]
        figures["flood_messages_in"] = statistics.median(f["flood_messages_in"] for f in floods)
        samples["flood_realtime_error_pct"] = [f["flood_realtime_error_pct"] for f in floods]
    except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
        notes["flood_realtime_error_pct"] = f"the flood run failed: {exc}"
    try:
        samples["ready_s"] = [_ready_s() for _ in range(repeats)]
    except (RuntimeError, OSError) as exc:
        notes["ready_s"] = str(exc)
    rss_s = rss_seconds if rss_seconds is not None else max(60.0, 10 * seconds)
    try:
        figures["rss_mb"] = _rss_mb(params, rss_s)
        figures["rss_sim_s"] = rss_s
    except (subprocess.SubprocessError, ValueError, IndexError) as exc:
        notes["rss_mb"] = f"the memory run failed: {exc}"
    return figures, notes, samples
