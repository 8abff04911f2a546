"""Fixtures for integration tests: the simulator as a subprocess, talked to over loopback UDP.

    def test_something(sim):                    # a simulator at --speed max, one pymavlink client
        hb = sim.recv("HEARTBEAT")              # first HEARTBEAT (None never: recv fails the test)
        ack = sim.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)   # -> COMMAND_ACK
        msg = sim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_ATTITUDE", timeout=10)

    def test_other(start_sim):                  # start_sim(*extra_args, speed="max") -> Sim
        a = start_sim("--mav-type", "hexarotor", speed="2")
        b_client = a.client()                   # a second client on its own port (also an --out)

Each `Sim` runs `python3 -m sitl.app.cli run --no-log --listen 127.0.0.1:0 --out udp:127.0.0.1:<client port>`
plus the extra arguments; it waits (bounded) for the start-up line and reads the real listening
port from it. `sim.mav` is a pymavlink connection bound to the --out port (udpin), so it hears
telemetry from the first tick and its replies go to the simulator's listening socket.
`start_sim(..., clients=2)` makes two clients, each an --out address. `sim.extra_clients[i]`.
`start_module_sim` starts one shared by a module's tests; `shared.with_new_client()` gives each
test its own client (a peer heard from, with a clean backlog), closed with `.close()`.
Teardown: SIGTERM by PID, then SIGKILL after 10 s; `sim.stop()` does it early and returns the
exit code and output. Every wait has a deadline; nothing sleeps for a fixed time.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")  # the test clients speak MAVLink 2 from their first frame
from pymavlink import mavutil  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 60.0  # a loaded 2-core machine imports numpy/scipy slowly
_LINE = re.compile(r"listening on udp:([\d.]+):(\d+)")


def make_client(port: int = 0, source_system: int = 255) -> Any:
    """A pymavlink client (dialect `all`, MAVLink 2) bound to 127.0.0.1:port (0: any free port)."""
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}",
        source_system=source_system,
        source_component=mavutil.mavlink.MAV_COMP_ID_MISSIONPLANNER,
        dialect="all",
    )
    conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    return conn


def client_program(name: str) -> str:
    """The path of a client program (`mavproxy.py`, ...) installed with the test extras: beside
    `sys.executable` first (a venv's bin, used without activating it), then on PATH. Fails the
    test with the install command when it is in neither."""
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    found = shutil.which(name)
    assert found, f"{name} is neither beside {sys.executable} nor on PATH (pip install '.[test]')"
    return found


class InProcessRig:
    """The real bridge in this process, its socket on loopback (no --out), and one client socket
    bound to 127.0.0.1; `step(n)` polls the bridge and steps the vehicle n physics ticks."""

    def __init__(self, hooks: tuple[Any, ...] = ()) -> None:
        from mavlink_bridge.bridge import Bridge
        from sitl import load_params
        from sitl.vehicle.facade import Vehicle

        self.vehicle = Vehicle(load_params())
        self.bridge = Bridge(self.vehicle, listen=("127.0.0.1", 0), outs=(), hooks=list(hooks))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.bridge.poll()
            self.vehicle.step()

    def close(self) -> None:
        self.sock.close()
        self.bridge.close()


def client_port(conn: Any) -> int:
    return int(conn.port.getsockname()[1])


class Sim:
    """A running simulator and its pymavlink client(s)."""

    def __init__(self, args: list[str], speed: str, clients: int, cwd: Path) -> None:
        self.mav = make_client()
        self.extra_clients = [make_client() for _ in range(clients - 1)]
        outs: list[str] = []
        for c in [self.mav, *self.extra_clients]:
            outs += ["--out", f"udp:127.0.0.1:{client_port(c)}"]
        cmd = [
            sys.executable,
            "-m",
            "sitl.app.cli",
            "run",
            "--no-log",
            "--listen",
            "127.0.0.1:0",
            "--speed",
            speed,
            *outs,
            *args,
        ]
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        self.proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._eof = False
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.addr = self._wait_start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._q.put(line)
        self._q.put(None)

    def _next_line(self, timeout: float) -> str | None:
        """The simulator's next output line (kept in `lines`), None if none came or it ended."""
        try:
            line = self._q.get(timeout=timeout)
        except queue.Empty:
            return None
        if line is None:
            self._eof = True
            return None
        self.lines.append(line)
        return line

    def _wait_start(self) -> tuple[str, int]:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self._eof and time.monotonic() < deadline:
            line = self._next_line(0.5)
            if line is None:
                continue
            m = _LINE.search(line)
            if m:
                return m.group(1), int(m.group(2))
        self.kill()
        raise AssertionError("the simulator did not start:\n" + "".join(self.lines))

    def output(self) -> str:
        while True:
            try:
                line = self._q.get_nowait()
            except queue.Empty:
                break
            if line is None:
                self._eof = True
                break
            self.lines.append(line)
        return "".join(self.lines)

    # --- talking to it -------------------------------------------------------------------

    def recv(
        self,
        mtype: str | list[str],
        cond: Callable[[Any], bool] | None = None,
        timeout: float = 20.0,
        conn: Any = None,
    ) -> Any:
        """The next message of that type (and condition) on a client; fails the test at the deadline."""
        msg = self.poll(mtype, cond, timeout, conn)
        if msg is None:
            raise AssertionError(f"no {mtype} within {timeout} s")
        return msg

    def poll(
        self,
        mtype: str | list[str],
        cond: Callable[[Any], bool] | None = None,
        timeout: float = 20.0,
        conn: Any = None,
    ) -> Any:
        """Like recv, but None at the deadline."""
        conn = conn or self.mav
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = conn.recv_match(type=mtype, blocking=True, timeout=min(left, 0.5))
            if msg is not None and (cond is None or cond(msg)):
                return msg
            if self.proc.poll() is not None and msg is None:
                break
        return None

    def send(self, msg: Any, conn: Any = None) -> None:
        """Send an encoded message to the simulator's listening address."""
        conn = conn or self.mav
        conn.port.sendto(msg.pack(conn.mav), self.addr)

    def command(
        self,
        command: int,
        *params: float,
        conn: Any = None,
        confirmation: int = 0,
        timeout: float = 20.0,
    ) -> Any:
        """COMMAND_LONG (params 1..7, missing ones 0) -> its COMMAND_ACK."""
        conn = conn or self.mav
        p = list(params) + [0.0] * (7 - len(params))
        self.send(conn.mav.command_long_encode(1, 1, command, confirmation, *p), conn)
        return self.recv("COMMAND_ACK", lambda m: m.command == command, timeout, conn)

    def arm(self, timeout_s: float = 10.0, conn: Any = None) -> Any:
        """MAV_CMD_COMPONENT_ARM_DISARM 1, repeated until accepted (the estimator is ready 0.21 s
        of sim time after boot: "PreArm: ..." until then, as ArduPilot's wait_ready_to_arm
        waits) or `timeout_s` wall seconds pass; its last COMMAND_ACK."""
        deadline = time.monotonic() + timeout_s
        while True:
            ack = self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, conn=conn)
            if ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED or time.monotonic() > deadline:
                return ack
            time.sleep(0.05)

    def set_ekf_type(self, ekf_type: int, conn: Any = None) -> None:
        """AHRS_EKF_TYPE over PARAM_SET, its echo awaited: 10 flies and reports the plant's
        truth (as before issue 15's estimator), 3 the estimate (the default). The messages
        after the echo are of the new source. For tests of fields and home, not of the
        estimator's accuracy."""
        conn = conn or self.mav
        name = b"AHRS_EKF_TYPE"
        self.send(
            conn.mav.param_set_encode(
                1, 1, name, float(ekf_type), mavutil.mavlink.MAV_PARAM_TYPE_REAL32
            ),
            conn,
        )
        echo = self.recv("PARAM_VALUE", lambda m: m.param_id == "AHRS_EKF_TYPE", 10.0, conn)
        assert echo.param_value == ekf_type, echo

    def command_int(
        self,
        command: int,
        frame: int,
        params: tuple[float, float, float, float],
        x: int,
        y: int,
        z: float,
        conn: Any = None,
        timeout: float = 20.0,
    ) -> Any:
        conn = conn or self.mav
        self.send(conn.mav.command_int_encode(1, 1, frame, command, 0, 0, *params, x, y, z), conn)
        return self.recv("COMMAND_ACK", lambda m: m.command == command, timeout, conn)

    def with_new_client(self) -> Sim:
        """The same simulator seen through a new client that is not an --out address: it sends a GCS
        HEARTBEAT first and becomes a peer with its own stream schedule and an empty backlog. Its
        `close()` closes only that client. For module-scoped simulators shared by several tests."""
        view = Sim.__new__(Sim)
        view.__dict__.update(self.__dict__)
        view.mav = make_client()
        view.extra_clients = []
        view._shared_view = True
        view.send(
            view.mav.mav.heartbeat_encode(
                mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
        )
        view.recv("HEARTBEAT", timeout=30)
        return view

    # --- stopping ------------------------------------------------------------------------

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 20.0) -> tuple[int, str]:
        """Signal the simulator (by PID), wait for it to exit; (exit code, its output)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while not self._eof and time.monotonic() < deadline:
            self._next_line(0.2)
        return int(self.proc.returncode), "".join(self.lines)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass

    def close(self) -> None:
        if self.__dict__.get("_shared_view"):
            self.mav.close()
            return
        try:
            self.stop(timeout=10)
        finally:
            self.kill()
            for c in [self.mav, *self.extra_clients]:
                c.close()


@pytest.fixture
def start_sim(tmp_path: Path) -> Iterator[Callable[..., Sim]]:
    """start_sim(*extra_args, speed="max", clients=1) -> Sim; all stopped at teardown."""
    sims: list[Sim] = []

    def start(*args: str, speed: str = "max", clients: int = 1) -> Sim:
        s = Sim(list(args), speed, clients, tmp_path)
        sims.append(s)
        return s

    yield start
    for s in sims:
        s.close()


@pytest.fixture(scope="module")
def start_module_sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., Sim]]:
    """Like start_sim, for a simulator shared by the tests of one module (stopped after the last)."""
    sims: list[Sim] = []

    def start(*args: str, speed: str = "max", clients: int = 1) -> Sim:
        s = Sim(list(args), speed, clients, tmp_path_factory.mktemp("sim"))
        sims.append(s)
        return s

    yield start
    for s in sims:
        s.close()


@pytest.fixture
def sim(start_sim: Callable[..., Sim]) -> Sim:
    """One simulator at --speed max with one client."""
    return start_sim()
