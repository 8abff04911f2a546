"""The fused steady-GUIDED loop (sitl.vehicle.fused): bit for bit what `Vehicle.step` does, and it
hands back to Python at each of its reasons."""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest

from sitl import jitcache
from sitl.autopilot import kernel
from sitl.inputs import FlightMode, GuidedTarget, Land, SetMode, SetParam
from sitl.params import Params
from sitl.physics.plant import FailureKind, RotorFailure
from sitl.vehicle import arming, fused, stepping
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.wind import TURB_TICKS


def _stopped(*rotors: int) -> list[RotorFailure]:
    return [
        RotorFailure(FailureKind.STOPPED) if i + 1 in rotors else RotorFailure() for i in range(12)
    ]


@pytest.fixture
def reasons(monkeypatch: pytest.MonkeyPatch) -> Counter[fused.Stop]:
    """Why each fused call returned, counted (the loop loaded first: on a cold numba cache it
    compiles in the background, and the vehicle would step without it meanwhile)."""
    jitcache.fused_loop(wait=True)
    seen: Counter[fused.Stop] = Counter()
    run = fused.run_steady

    def counting(*args: Any) -> fused.SteadyRun:
        stop = run(*args)
        seen[stop.reason] += 1
        return stop

    monkeypatch.setattr(fused, "run_steady", counting)
    return seen


def _flight() -> dict[int, Callable[[Vehicle], object]]:
    """A hover with a position target, a gusty wind, a rotor failure, a mode change there and
    back, then a landing (touchdown)."""
    return {
        3000: lambda v: v.handle(GuidedTarget(pos_ned_m=(8.0, -4.0, -6.0))),
        6000: lambda v: [
            v.handle(SetParam(n, x)) for n, x in (("SIM_WIND_SPD", 5.0), ("SIM_WIND_TURB", 6.0))
        ],
        9000: lambda v: v.handle(SetParam("SIM_WIND_TURB", 0.0)),
        11000: lambda v: v.set_failures(_stopped(4)),
        15000: lambda v: v.handle(SetMode(FlightMode.LOITER)),
        17000: lambda v: v.handle(SetMode(FlightMode.GUIDED)),
        20000: lambda v: v.handle(Land()),
    }


def test_fused_advance_is_step_by_step(params: Params, reasons: Counter[fused.Stop]) -> None:
    """advance (fused runs, run hooks at strides) == step() calls, digest after every batch,
    over a flight with a mode change, a gust, a rotor failure and a touchdown."""
    a, b = Vehicle(params, seed=3), Vehicle(params, seed=3)
    for v in (a, b):
        v.start_hover(10.0)
    hooked: list[tuple[int, int]] = []
    every = (
        (50, lambda v: hooked.append((50, v.tick))),
        (333, lambda v: hooked.append((333, v.tick))),
    )
    expect: list[tuple[int, int]] = []
    actions = _flight()
    rng = random.Random(11)
    total = 0
    while total < 34000:
        nxt = min((t for t in actions if t > total), default=34000)
        k = min(rng.choice((1, 3, 4, 17, 40, 248, 1000)), nxt - total)
        a.advance(k, every)
        for _ in range(k):
            b.step()
            for stride, _fn in every:
                if b.tick % stride == 0:
                    expect.append((stride, b.tick))
        total += k
        assert a.tick == b.tick == total
        assert a.state_digest() == b.state_digest(), total
        assert a.plant.digest == b.plant.digest, total
        assert a.drain_events() == b.drain_events()
        if total in actions:
            for v in (a, b):
                actions[total](v)
    assert hooked == expect
    assert a.plant.landed  # touched down
    assert {fused.Stop.END, fused.Stop.DUE, fused.Stop.GUST, fused.Stop.PYTHON} <= set(reasons)


def _hover(params: Params, alt_m: float = 10.0) -> Vehicle:
    v = Vehicle(params, seed=5)
    v.start_hover(alt_m)
    v.advance(400)  # settled into steady GUIDED
    assert stepping.steady_guided(v) and v.tick % v._ticks_att == 0
    return v


def _twin_check(a: Vehicle, b: Vehicle) -> None:
    while b.tick < a.tick:
        b.step()
    assert a.state_digest() == b.state_digest()
    assert a.plant.digest == b.plant.digest


def test_fused_returns_at_end_due_and_gust(params: Params) -> None:
    a, b = _hover(params), _hover(params)
    t0 = a.tick
    stop = stepping.steady_run(a, 41, -1, False)
    assert (stop.reason, stop.ticks, a.tick) == (fused.Stop.END, 41, t0 + 41)
    a.advance((-a.tick) % a._ticks_att)  # back on an autopilot tick
    t0 = a.tick
    stop = stepping.steady_run(a, 1000, t0 + 10, False)
    assert (stop.reason, stop.ticks) == (fused.Stop.DUE, 10)
    a.advance((-a.tick) % a._ticks_att)
    if a.tick % TURB_TICKS == 0:
        a.advance(a._ticks_att)
    t0 = a.tick
    stop = stepping.steady_run(a, 1000, -1, True)
    assert stop.reason is fused.Stop.GUST and a.tick == t0 + (-t0) % TURB_TICKS
    _twin_check(a, b)


def test_fused_returns_when_python_is_needed(params: Params) -> None:
    """A stopped rotor: the kernel's monitor finds it, the fused loop hands the tick to Python,
    which goes on from there exactly as an unfused tick would."""
    a, b = _hover(params), _hover(params)
    for v in (a, b):
        v.set_failures(_stopped(7))
    for _ in range(200):
        stop = stepping.steady_run(a, 1000, -1, False)
        if stop.reason is fused.Stop.PYTHON:
            break
    assert stop.reason is fused.Stop.PYTHON and stop.ap_result >= kernel.NEEDS_PYTHON
    stepping.python_tick(a, stop.ap_result - kernel.NEEDS_PYTHON, a.tick % a._ticks_pos == 0)
    a.plant.step_n_unchecked(a._cmd, a._ticks_att)  # the plant's ticks of that autopilot tick
    _twin_check(a, b)
    assert a.drain_events() == b.drain_events()


def test_fused_returns_at_a_plant_event(params: Params) -> None:
    """A GUIDED target below the ground: the fused loop stops at the touchdown tick; the batch's
    rest and the vehicle's reaction follow in Python, as with step()."""
    a, b = _hover(params, 1.5), _hover(params, 1.5)
    for v in (a, b):
        v.handle(GuidedTarget(pos_ned_m=(0.0, 0.0, 1.0)))
    stop = None
    for _ in range(2000):
        if not stepping.steady_guided(a):
            break
        stop = stepping.steady_run(a, 1000, -1, False)
        if stop.reason is fused.Stop.PLANT:
            break
        # (REFILL: at an autopilot tick, before it ran; the sensors' blocks refilled, go on)
        assert stop.reason in (fused.Stop.END, fused.Stop.REFILL)
    assert stop is not None and stop.reason is fused.Stop.PLANT and stop.events
    assert a.plant.landed and stop.batch_end > a.tick - 1
    a.plant.step_n_unchecked(a._cmd, stop.batch_end - a.tick)
    arming.plant_events(a)
    _twin_check(a, b)
    assert a.drain_events() == b.drain_events()


def test_before_the_fused_loop_is_loaded_the_vehicle_flies_the_same_step_by_step(
    params: Params, reasons: Counter[fused.Stop], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A first run flies on the step-by-step path while the fused loop compiles in the
    background (sitl.jitcache): the flight is bit for bit the same as with the loop loaded
    throughout, and the loop is taken up the moment it is ready."""
    a, b = Vehicle(params, seed=3), Vehicle(params, seed=3)
    for v in (a, b):
        v.start_hover(10.0)
        v.handle(GuidedTarget(pos_ned_m=(8.0, -4.0, -6.0)))
    loaded = {"now": False}
    monkeypatch.setattr(fused, "ready", lambda: loaded["now"])
    a.advance(6000)
    assert not reasons  # not loaded: no fused call
    loaded["now"] = True
    a.advance(4000)
    assert reasons[fused.Stop.END] >= 1  # taken up at once
    for _ in range(10000):
        b.step()
    assert a.state_digest() == b.state_digest()
    assert a.plant.digest == b.plant.digest
    assert a.drain_events() == b.drain_events()
