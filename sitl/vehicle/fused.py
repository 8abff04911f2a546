"""Steady GUIDED flight in one compiled call: many autopilot periods without Python.

In steady GUIDED flight (`sitl.vehicle.stepping.steady_guided`) an autopilot tick is one kernel
call (`sitl.autopilot.kernel.step` with OP_STEADY) and the ticks up to the next one are one
plant call (`sitl.physics.step.tick_n`, or `tick_n_tap` with a log tap attached). `run_steady`
runs that pair in a loop inside numba, the same calls in the same order on the same arrays, so
the state after it is bit for bit what `Vehicle.advance`'s Python loop would leave (~2 us of
Python saved per autopilot tick). It returns as soon as anything needs Python, with the reason
(`Stop`):

- PYTHON: the autopilot tick at the tick reached needs the vehicle's logic (OP_STEADY returned
  NEEDS_PYTHON or more: OP_PRE's part is done, the caller goes on from `ap_result`);
- PLANT: the plant reported an event (liftoff, touchdown, cutoff) or filled its log tap; the
  caller accounts it and runs the rest of that plant batch (up to `batch_end`) itself, as
  `Plant.step_n_unchecked` would have, before the vehicle reacts to the event;
- GUST: the tick reached is a turbulence update tick (the gusts run in Python);
- DUE: the tick reached is a run hook's due tick (`advance`'s `every`);
- END: the ticks asked for are done.

The caller gives it only ticks at which an autopilot tick is due and nothing else needs Python
first (sitl.vehicle.stepping.advance), and only once `ready()`: the compiled loop is
`sitl.vehicle.fused_kernel`, which a first run (a cold numba cache) compiles in the background
(`sitl.jitcache.load_kernels`) while the vehicle flies on the step-by-step path.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from sitl import jitcache
from sitl.vehicle.stop import Stop

_run: Callable[..., tuple[int, int, int, int, int, int]] | None = None


class SteadyRun(NamedTuple):
    """`run_steady`'s result: why it stopped, the physics ticks it ran, the plant's event flags
    of its last tick (for `Plant.ran_ticks`), whether the log tap is full, the tick at which
    the plant batch under way ends (> the tick reached only after PLANT), and the autopilot
    step's result at the tick reached (PYTHON: >= NEEDS_PYTHON; 0 otherwise)."""

    reason: Stop
    ticks: int
    events: int
    tap_full: bool
    batch_end: int
    ap_result: int


def ready() -> bool:
    """True once the compiled loop is loaded (at once with a warm numba cache; on a first run,
    when the background compilation is done). Until then the vehicle steps tick by tick."""
    if _run is not None:
        return True
    module = jitcache.fused_loop(wait=False)
    if module is None:
        return False
    _set(module)
    return True


def _load() -> Callable[..., Any]:
    return _set(jitcache.fused_loop(wait=True))


def _set(module: Any) -> Callable[..., Any]:
    global _run
    _run = module.RUN
    return module.RUN


def run_steady(
    work: np.ndarray,
    tap: np.ndarray,
    src: np.ndarray,
    s: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    est: np.ndarray,
    cov: np.ndarray,
    tap_period: int,
    tick: int,
    n: int,
    ticks_att: int,
    ticks_pos: int,
    turb_ticks: int,
    due: int,
    face: bool,
) -> SteadyRun:
    """Up to n (>= 1) physics ticks from `tick` (a multiple of `ticks_att`) of steady GUIDED
    flight, each autopilot tick (every `ticks_att` ticks, the position loop every `ticks_pos`)
    the kernel's OP_STEADY on `s` (its state), `x` (the plant's state vector, a view of
    `work`), `y` (the sensors' outputs, another) and `est`, `cov` (the estimator's arrays), the ticks between them the plant's `tick_n` on `work` (`tick_n_tap` on `tap` and
    `src` when `tap_period` > 0: `Plant.compiled_operands`). `turb_ticks`: the gust update
    period in ticks, 0 without gusts; `due`: the next run hook's tick, -1 without; `face`: the
    heading follows the target (OP_STEADY's b). Returns when Python is needed (`Stop`)."""
    run = _run if _run is not None else _load()
    reason, ticks, events, full, batch_end, r = run(
        work,
        tap,
        src,
        s,
        x,
        y,
        est,
        cov,
        tap_period,
        tick,
        n,
        ticks_att,
        ticks_pos,
        turb_ticks,
        due,
        face,
    )
    return SteadyRun(Stop(reason), ticks, events, full != 0, batch_end, r)


__all__ = ["SteadyRun", "Stop", "ready", "run_steady"]
