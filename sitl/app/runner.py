"""The lockstep runner: one loop on the integer clock, the vehicle and its MAVLink bridge.

The loop runs on physics ticks (1 kHz by default) in batches. At an autopilot tick (250 Hz by
default) it may read the socket and apply what arrived, so every input takes effect at an
autopilot tick and is reported to the hooks with it; at a tick where a stream is due it
publishes before stepping from it; then it advances the vehicle to the next of: the next
autopilot tick at which it reads the socket, the next stream due (`bridge.next_due_min`), a
hook's next stride tick, the end of the run; in one `Vehicle.advance(k)` call where no hook
needs every tick (a loop of `step()` otherwise).

Run hooks: `tick_stride = int(getattr(hook, "tick_stride", 1))`, read right after `on_start`;
`hook.on_tick(vehicle)` is called after the physics ticks t with t % stride == 0 only
(t = `vehicle.tick` after the step), in the order of the hooks.

Pacing is separate from stepping and never changes what happens at a tick, only when. With a
speed factor the loop waits for wall time before each autopilot tick (on the socket, reading it,
so that a command is handled at that tick) and before each tick at which a stream is due (so
that telemetry leaves when wall time reaches its tick, not up to an autopilot period early); it
reads the socket at every autopilot tick. With `speed=None` it runs flat out and reads the
socket at an autopilot tick only once about 0.5-1 ms of wall time has passed since the last
read (it adapts the number of autopilot ticks between reads): a read costs ~5 us, and flat out
there is no sim-time latency to keep.

For benchmarks and scripts:

    runner = Runner(params, outs=[("127.0.0.1", 14550)], speed=None)
    stats = runner.run(duration_s=10.0)       # RunStats: sim_s, wall_s, rtf, messages ...
    runner.close()

or `run_for(params, 10.0, ...)`, which does the same in one call.
"""

from __future__ import annotations

import gc
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from mavlink_bridge.bridge import Bridge
from sitl.clock import Pacer
from sitl.params import Params
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.runhooks import RunHooks

log = logging.getLogger(__name__)

DEFAULT_LISTEN = ("127.0.0.1", 14555)  # documented: clients may send here first
DEFAULT_OUTS = (("127.0.0.1", 14550), ("127.0.0.1", 14540))  # ground stations, APIs (MAVSDK)
_PEER_CHECK_S = 1.0
_MAX_LAG_S = 1.0  # paced and this far behind wall time: resume pacing from now instead of sprinting
_FLAT_OUT_POLL_S = 0.5e-3  # flat out: read the socket about every 0.5-1 ms of wall time
_GC_SLACK_S = 1.0e-3  # paced: collect garbage only when the next tick is at least this far off
_GC_FORCE = 20  # ... or when this many times the threshold of allocations are waiting
_gc_force = _GC_FORCE * gc.get_threshold()[0]


def collect_when_due() -> None:
    """The collection CPython would have run by now (its own thresholds), run at a moment of our
    choosing: a paced loop runs with the automatic collector off and calls this while it has
    time to spare before a tick, so that no collection lands between a tick and its sends."""
    t0, t1, t2 = gc.get_threshold()
    c0, c1, c2 = gc.get_count()
    if c0 < t0:
        return
    gc.collect(2 if c2 >= t2 and c1 >= t1 else 1 if c1 >= t1 else 0)


def freeze_startup_objects() -> None:
    """Move what start-up built (modules, numba, the parameter table) out of the collector's
    sight (`gc.freeze`), so that a full collection scans only what the run allocates (35-90 ms a
    full collection otherwise). For the simulator's own process (`dodeca-sitl run`, the bench);
    no collection first: it would cost start-up as much, for the little garbage start-up leaves."""
    gc.freeze()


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
        self._strides: list[int] = []
        self._closed = False

    def stop(self) -> None:
        """Ask the loop to end after the current tick (safe from a signal handler)."""
        self._stop = True

    def start_hooks(self) -> None:
        if not self._started:
            self._started = True
            strides = []
            for h in self.hooks:
                h.on_start(self.vehicle, self.argv, self.seed)
                stride = int(getattr(h, "tick_stride", 1))  # read once, right after on_start
                if stride < 1:
                    raise ValueError(f"run hook {h!r}: tick_stride {stride}: expected >= 1")
                strides.append(stride)
            self._strides = strides

    def run(self, duration_s: float | None = None) -> RunStats:
        """Run until `duration_s` more simulated seconds have passed (None: until stopped)."""
        self.start_hooks()
        v, b = self.vehicle, self.bridge
        rates = self.params.rates
        tick0 = v.tick
        end = None if duration_s is None else tick0 + round(duration_s * rates.physics_hz)
        paced = self.pacer.speed is not None
        # paced, the collector runs only in the waits (collect_when_due), never inside a tick
        gc_auto = paced and gc.isenabled()
        wall0 = time.perf_counter()
        if gc_auto:
            gc.disable()
        try:
            self._loop(end, gc_auto)
        finally:
            if gc_auto:
                gc.enable()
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

    def _loop(self, end: int | None, gc_auto: bool) -> None:
        v, b, pacer = self.vehicle, self.bridge, self.pacer
        rates = self.params.rates
        poll_ticks = rates.ticks(rates.autopilot_hz)
        dt_us = rates.dt_us
        step = v.step
        advance = v.advance
        hooks = [(h.on_tick, s) for h, s in zip(self.hooks, self._strides, strict=True)]
        every_tick = tuple(f for f, s in hooks if s == 1)  # stepped tick by tick
        # the strided hooks run inside Vehicle.advance, at their ticks, without ending its batch
        strided = tuple((s, f) for f, s in hooks if s > 1)
        paced = pacer.speed is not None
        # paced, reading the socket at a tick may take a quarter of the tick's wall time (the rest
        # is for stepping); flat out, only the datagram count bounds it
        speed = pacer.speed
        poll_budget_s = None if speed is None else poll_ticks * dt_us * 1e-6 / speed * 0.25
        # flat out: autopilot ticks between socket reads, adapted to ~0.5-1 ms of wall time
        gap = poll_ticks
        max_gap = max(poll_ticks, rates.physics_hz // 4 // poll_ticks * poll_ticks)
        next_poll = v.tick  # the first autopilot tick from here reads the socket
        last_poll = time.perf_counter()
        pacer.restart(v.time_us)
        next_peer_check = last_poll + _PEER_CHECK_S
        self._stop = False
        while not self._stop:
            tick = v.tick
            if end is not None and tick >= end:
                break
            poll_now = tick % poll_ticks == 0 and tick >= next_poll
            if paced:
                # build what is due before waiting, send it when wall time reaches the tick
                # (publish builds it again if an input arrived meanwhile)
                prepared = b.prepare() if tick >= b.next_due_min else None
                if poll_now or prepared is not None:
                    wait = pacer.wait_s(tick * dt_us)
                    if gc_auto and (wait > _GC_SLACK_S or gc.get_count()[0] > _gc_force):
                        collect_when_due()
                        wait = pacer.wait_s(tick * dt_us)
                if poll_now:
                    # an autopilot tick: wait for wall time on the socket, apply what arrives
                    while wait > 0.0 and not self._stop:
                        b.wait_readable(min(wait, 0.05))
                        b.poll(pacer.wait_s(tick * dt_us))
                        wait = pacer.wait_s(tick * dt_us)
                    # far behind (a stalled machine): carry on from here, no long sprint
                    if wait < -_MAX_LAG_S:
                        pacer.restart(tick * dt_us)
                        wait = 0.0
                    # a quarter tick of reading, less what we are late by (at least one datagram:
                    # a flood cannot starve a command, nor make the loop fall behind wall time)
                    b.poll(poll_budget_s + wait if wait < 0.0 else poll_budget_s)  # type: ignore[operator]
                    next_poll = tick + poll_ticks
                elif prepared is not None and wait > 0.0:
                    time.sleep(wait)
                if tick >= b.next_due_min:
                    b.publish(prepared)
            else:
                if poll_now:
                    b.poll(None)
                    now = time.perf_counter()
                    since = now - last_poll
                    last_poll = now
                    if since < _FLAT_OUT_POLL_S:
                        gap = min(gap * 2, max_gap)
                    elif since > 2.0 * _FLAT_OUT_POLL_S and gap > poll_ticks:
                        gap = max(poll_ticks, gap // 2 // poll_ticks * poll_ticks)
                    next_poll = tick + gap
                if tick >= b.next_due_min:
                    b.publish()
            if poll_now:
                now = time.perf_counter()
                if now >= next_peer_check:
                    next_peer_check = now + _PEER_CHECK_S
                    b.drop_silent_peers()
            # the batch: up to the next socket read, stream or the end
            stop_at = -(-max(next_poll, tick + 1) // poll_ticks) * poll_ticks
            due = b.next_due_min
            if tick < due < stop_at:
                stop_at = due
            if end is not None and end < stop_at:
                stop_at = end
            k = stop_at - tick
            if every_tick:
                for _ in range(k):
                    step()
                    for f in every_tick:
                        f(v)
                    for s, f in strided:
                        if v.tick % s == 0:
                            f(v)
            elif strided:
                advance(k, strided)
            else:
                advance(k)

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
