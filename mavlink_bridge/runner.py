"""The lockstep runner: one loop on the integer clock, the vehicle and its MAVLink bridge.

The loop runs on physics ticks (1 kHz by default). At every autopilot tick (250 Hz by default) it
reads the socket without blocking and applies what arrived; then, tick by tick up to the next
autopilot tick, it publishes the streams due at that tick, steps the vehicle and tells the run hooks. Pacing is separate from
stepping: with a speed factor the loop waits (on the socket, so that a command is handled at
once) until wall time catches up with sim time; with `speed=None` it runs flat out. Pacing never
changes what happens at a tick, only when.

For benchmarks and scripts:

    runner = Runner(params, outs=[("127.0.0.1", 14550)], speed=None)
    stats = runner.run(duration_s=10.0)       # RunStats: sim_s, wall_s, rtf, messages ...
    runner.close()

or `run_for(params, 10.0, ...)`, which does the same in one call.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sitl.clock import Pacer
from sitl.params import Params
from sitl.runhooks import RunHooks
from sitl.vehicle import Vehicle

from .bridge import Bridge

log = logging.getLogger(__name__)

DEFAULT_LISTEN = ("127.0.0.1", 14555)  # documented: clients may send here first
DEFAULT_OUTS = (("127.0.0.1", 14550), ("127.0.0.1", 14540))  # ground stations, APIs (MAVSDK)
_PEER_CHECK_S = 1.0
_MAX_LAG_S = 1.0  # paced and this far behind wall time: resume pacing from now instead of sprinting


@dataclass(frozen=True, slots=True)
class RunStats:
    """What a run did: simulated and wall seconds, their ratio, and the traffic."""

    sim_s: float
    wall_s: float
    rtf: float  # simulated seconds per wall second
    ticks: int
    messages_in: int
    messages_out: int
    errors_comm: int
    encode_errors: int
    handler_errors: int


class Runner:
    """A vehicle, its bridge, hooks and pacer. `run()` loops until the duration, `stop()` or a signal."""

    def __init__(
        self,
        params: Params,
        *,
        listen: tuple[str, int] = DEFAULT_LISTEN,
        outs: Sequence[tuple[str, int]] = DEFAULT_OUTS,
        sysid: int = 1,
        mav_type: str = "dodecarotor",
        seed: int = 0,
        speed: float | None = 1.0,
        hooks: Sequence[RunHooks] = (),
        kernel: Any = None,
        argv: Sequence[str] = (),
        peer_timeout_s: float = 10.0,
        signing: Any = None,
    ) -> None:
        self.params = params
        self.vehicle = Vehicle(params, seed=seed, kernel=kernel)
        self.hooks = list(hooks)
        self.bridge = Bridge(
            self.vehicle,
            listen=listen,
            outs=outs,
            sysid=sysid,
            mav_type=mav_type,
            hooks=self.hooks,
            peer_timeout_s=peer_timeout_s,
            signing=signing,
        )
        self.pacer = Pacer(speed)
        self.seed = seed
        self.argv = list(argv)
        self._stop = False
        self._started = False
        self._closed = False

    def stop(self) -> None:
        """Ask the loop to end after the current tick (safe from a signal handler)."""
        self._stop = True

    def start_hooks(self) -> None:
        if not self._started:
            self._started = True
            for h in self.hooks:
                h.on_start(self.vehicle, self.argv, self.seed)

    def run(self, duration_s: float | None = None) -> RunStats:
        """Run until `duration_s` more simulated seconds have passed (None: until stopped)."""
        self.start_hooks()
        v, b, pacer = self.vehicle, self.bridge, self.pacer
        rates = self.params.rates
        poll_ticks = rates.ticks(rates.autopilot_hz)
        tick0 = v.tick
        end = None if duration_s is None else tick0 + round(duration_s * rates.physics_hz)
        step = v.step
        on_tick = tuple(h.on_tick for h in self.hooks)
        paced = pacer.speed is not None
        # paced, reading the socket at a tick may take a quarter of the tick's wall time (the rest
        # is for stepping); flat out, only the datagram count bounds it
        speed = pacer.speed
        poll_budget_s = None if speed is None else poll_ticks * rates.dt_us * 1e-6 / speed * 0.25
        wall0 = time.perf_counter()
        pacer.restart(v.time_us)
        next_peer_check = wall0 + _PEER_CHECK_S
        self._stop = False
        while not self._stop:
            tick = v.tick
            if end is not None and tick >= end:
                break
            # an autopilot tick: wait for wall time if paced, read the socket, apply what arrived
            if paced:
                wait = pacer.wait_s(v.time_us)
                while wait > 0.0 and not self._stop:
                    b.wait_readable(min(wait, 0.05))
                    b.poll(pacer.wait_s(v.time_us))
                    wait = pacer.wait_s(v.time_us)
                # far behind (a stalled machine): carry on from here, no long sprint
                if wait < -_MAX_LAG_S:
                    pacer.restart(v.time_us)
            b.poll(poll_budget_s)
            now = time.perf_counter()
            if now >= next_peer_check:
                next_peer_check = now + _PEER_CHECK_S
                b.drop_silent_peers()
            # the physics ticks up to the next autopilot tick; what is due at a tick is sent before
            # stepping from it, so that a paced run sends it when wall time has reached that tick
            n = poll_ticks if end is None else min(poll_ticks, end - tick)
            if on_tick:
                for _ in range(n):
                    if tick >= b.next_due_min:
                        b.publish()
                    step()
                    for f in on_tick:
                        f(v)
                    tick += 1
            else:
                for _ in range(n):
                    if tick >= b.next_due_min:
                        b.publish()
                    step()
                    tick += 1
        wall = time.perf_counter() - wall0
        ticks = v.tick - tick0
        sim_s = ticks / rates.physics_hz
        return RunStats(
            sim_s,
            wall,
            sim_s / wall if wall > 0 else float("inf"),
            ticks,
            b.messages_in,
            b.messages_out,
            b.errors_comm,
            b.encode_errors,
            b.handler_errors,
        )

    def close(self) -> None:
        """Close the hooks (the log) and the socket; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        for h in self.hooks:
            try:
                h.on_close()
            except Exception:
                log.exception("closing a run hook failed")
        self.bridge.close()


def run_for(params: Params, seconds: float, **options: Any) -> RunStats:
    """Run a fresh simulator for `seconds` simulated seconds (Runner options as keywords), then close it."""
    options.setdefault("speed", None)
    options.setdefault("outs", ())
    options.setdefault("listen", ("127.0.0.1", 0))
    runner = Runner(params, **options)
    try:
        return runner.run(seconds)
    finally:
        runner.close()
