"""The runner's batched loop: hook strides, batching that changes nothing, inputs at autopilot ticks.

A hook with `tick_stride = s` hears `on_tick` after exactly the ticks t with t % s == 0; a run
with only strided hooks (the vehicle advanced in batches) ends bit for bit where a run stepped
tick by tick ends; flat out, the socket is read less often than every autopilot tick, but every
input still lands on an autopilot tick and a command is still answered.
"""

from __future__ import annotations

import gc
import socket
import threading
import time
from typing import Any

import pytest

from mavlink_bridge.wire import make_encoder, make_parser, mavlink
from sitl.app.runner import Runner
from sitl.inputs import FlightMode
from sitl.params import load_params

pytestmark = pytest.mark.integration


class TickHook:
    def __init__(self, stride: int | None) -> None:
        if stride is not None:
            self.tick_stride = stride
        self.ticks: list[int] = []
        self.inputs: list[int] = []

    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        pass

    def on_input(self, tick: int, item: Any, result: Any = None) -> None:
        self.inputs.append(tick)

    def on_mavlink(self, *args: Any) -> None:
        pass

    def on_tick(self, vehicle: Any) -> None:
        self.ticks.append(vehicle.tick)

    def on_close(self) -> None:
        pass


def _hover_runner(hooks: list[Any], outs: list[tuple[str, int]] | None = None) -> Runner:
    r = Runner(load_params(None), listen=("127.0.0.1", 0), outs=outs or [], speed=None, hooks=hooks)
    r.vehicle.start_hover(10.0, FlightMode.GUIDED)
    return r


def test_hooks_hear_on_tick_at_their_stride_and_batching_changes_nothing() -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    digests = []
    try:
        for strides in ((None,), (7, 20), (20,), ()):
            hooks = [TickHook(s) for s in strides]
            r = _hover_runner(hooks, [sink.getsockname()[:2]])
            try:
                r.run(0.123)
                r.run(0.377)  # a second run from a tick that is no multiple of anything
                assert r.vehicle.tick == 500
                digests.append(r.vehicle.state_digest())
                for h, s in zip(hooks, strides, strict=True):
                    assert h.ticks == [t for t in range(1, 501) if t % (s or 1) == 0]
            finally:
                r.close()
    finally:
        sink.close()
    assert len(set(digests)) == 1


def test_a_stride_below_one_is_refused() -> None:
    r = _hover_runner([TickHook(0)])
    try:
        with pytest.raises(ValueError, match="tick_stride 0"):
            r.run(0.01)
    finally:
        r.close()


def test_flat_out_inputs_land_on_autopilot_ticks_and_commands_are_answered() -> None:
    hook = TickHook(20)
    r = _hover_runner([hook])
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.settimeout(0.05)
    enc, parser = make_encoder(255, 190), make_parser()
    thread = threading.Thread(target=r.run, daemon=True)  # until stopped
    thread.start()
    acks = 0
    try:
        deadline = time.monotonic() + 60.0
        while (acks < 5 or len(hook.inputs) < 5) and time.monotonic() < deadline:
            hb = enc.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            cmd = enc.command_long_encode(
                1,
                1,
                mavlink.MAV_CMD_REQUEST_MESSAGE,
                0,
                mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                0,
                0,
                0,
                0,
                0,
                0,
            )
            client.sendto(hb.pack(enc), r.bridge.listen_addr)
            client.sendto(cmd.pack(enc), r.bridge.listen_addr)
            until = time.monotonic() + 0.05  # the streams flow flat out: read for 50 ms
            while time.monotonic() < until:
                try:
                    data = client.recv(65535)
                except TimeoutError:
                    break
                acks += sum(m.get_type() == "COMMAND_ACK" for m in parser.parse_buffer(data) or [])
    finally:
        r.stop()
        thread.join(timeout=30)
        client.close()
        r.close()
    assert not thread.is_alive()
    assert acks >= 5 and len(hook.inputs) >= 5
    poll_ticks = r.params.rates.ticks(r.params.rates.autopilot_hz)
    assert all(t % poll_ticks == 0 for t in hook.inputs)
    assert hook.ticks == list(range(20, hook.ticks[-1] + 1, 20))


class GcHook(TickHook):
    def __init__(self) -> None:
        super().__init__(None)
        self.enabled: set[bool] = set()

    def on_tick(self, vehicle: Any) -> None:
        self.enabled.add(gc.isenabled())


def test_paced_runs_collect_only_in_their_waits_and_leave_the_collector_as_found() -> None:
    assert gc.isenabled()
    for speed, inside in ((20.0, {False}), (None, {True})):
        hook = GcHook()
        r = Runner(load_params(None), listen=("127.0.0.1", 0), outs=[], speed=speed, hooks=[hook])
        try:
            r.run(0.2)
        finally:
            r.close()
        assert hook.enabled == inside
        assert gc.isenabled()
