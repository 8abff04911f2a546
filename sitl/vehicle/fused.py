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
first (sitl.vehicle.stepping.advance). Its cache is stamped with the sources of the plant, the
autopilot and sitl/rotations.py (`sitl.jitcache.share_source_stamp`): it compiles their
functions into its own library, so an edit of any of them must recompile it.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import NamedTuple

from sitl import jitcache

_SITL = Path(__file__).resolve().parent.parent
jitcache.share_source_stamp(
    [Path(__file__).resolve()],
    also=(
        *sorted((_SITL / "physics").glob("*.py")),
        *sorted((_SITL / "autopilot").glob("*.py")),
        _SITL / "rotations.py",
    ),
)

import numba  # noqa: E402 - after the stamp (a cached function picks its locator when decorated)
import numpy as np  # noqa: E402

from sitl.autopilot import kernel as ap_kernel  # noqa: E402
from sitl.physics import step as plant_step  # noqa: E402
from sitl.physics.layout import DONE_SHIFT, EVENTS, TAP_FULL  # noqa: E402


class Stop(enum.IntEnum):
    """Why `run_steady` returned (module docstring)."""

    END = 0
    DUE = 1
    GUST = 2
    PLANT = 3
    PYTHON = 4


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


_OP_STEADY = int(ap_kernel.OP_STEADY)
_NEEDS_PYTHON = int(ap_kernel.NEEDS_PYTHON)
_C = ap_kernel.S_CMD  # the 12 speed commands in the autopilot's state (rad/s)
_END, _DUE, _GUST, _PLANT, _PYTHON = (int(r) for r in Stop)
_ARR = numba.float64[::1]
_I64 = numba.int64
_RESULT = numba.types.UniTuple(_I64, 6)

_ap = ap_kernel.step
_tick_n = plant_step.tick_n
_tick_n_tap = plant_step.tick_n_tap


@numba.njit(
    _RESULT(_ARR, _ARR, _ARR, _ARR, _ARR, _I64, _I64, _I64, _I64, _I64, _I64, _I64, numba.boolean),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _run(
    w: np.ndarray,
    tap: np.ndarray,
    src: np.ndarray,
    s: np.ndarray,
    x: np.ndarray,
    tap_period: int,
    tick: int,
    n: int,
    ticks_att: int,
    ticks_pos: int,
    turb_ticks: int,
    due: int,
    face: bool,
) -> tuple[int, int, int, int, int, int]:
    """The loop of `run_steady` (its arguments, in the same order, and its result as a tuple:
    reason, ticks, event flags, tap full (1 / 0), batch end, autopilot result)."""
    done = 0
    while True:
        # an autopilot tick (`tick` is a multiple of ticks_att)
        r = _ap(s, x, _OP_STEADY, tick % ticks_pos == 0, face)
        if r >= _NEEDS_PYTHON:
            return (_PYTHON, done, 0, 0, tick, r)
        k = ticks_att if ticks_att < n - done else n - done  # up to the next autopilot tick
        if turb_ticks > 0 and turb_ticks - tick % turb_ticks < k:
            k = turb_ticks - tick % turb_ticks  # ... or the next gust update
        if due >= 0 and due - tick < k:
            k = due - tick  # ... or the next run hook
        end = tick + k
        if tap_period > 0:
            res = _tick_n_tap(
                w, tap, src, k, s[_C], s[_C + 1], s[_C + 2], s[_C + 3], s[_C + 4], s[_C + 5],
                s[_C + 6], s[_C + 7], s[_C + 8], s[_C + 9], s[_C + 10], s[_C + 11],
            )  # fmt: skip
        else:
            res = _tick_n(
                w, k, s[_C], s[_C + 1], s[_C + 2], s[_C + 3], s[_C + 4], s[_C + 5],
                s[_C + 6], s[_C + 7], s[_C + 8], s[_C + 9], s[_C + 10], s[_C + 11],
            )  # fmt: skip
        ran = res >> DONE_SHIFT
        done += ran
        tick += ran
        if res & (EVENTS | TAP_FULL):
            return (_PLANT, done, res & EVENTS, 1 if res & TAP_FULL else 0, end, 0)
        if done == n:
            return (_END, done, 0, 0, end, 0)
        if tick == due:
            return (_DUE, done, 0, 0, end, 0)
        if turb_ticks > 0 and tick % turb_ticks == 0:
            return (_GUST, done, 0, 0, end, 0)


def run_steady(
    work: np.ndarray,
    tap: np.ndarray,
    src: np.ndarray,
    s: np.ndarray,
    x: np.ndarray,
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
    the kernel's OP_STEADY on `s` (its state) and `x` (the plant's state vector, a view of
    `work`), the ticks between them the plant's `tick_n` on `work` (`tick_n_tap` on `tap` and
    `src` when `tap_period` > 0: `Plant.compiled_operands`). `turb_ticks`: the gust update
    period in ticks, 0 without gusts; `due`: the next run hook's tick, -1 without; `face`: the
    heading follows the target (OP_STEADY's b). Returns when Python is needed (`Stop`)."""
    reason, ticks, events, full, batch_end, r = _RUN(
        work, tap, src, s, x, tap_period, tick, n, ticks_att, ticks_pos, turb_ticks, due, face
    )
    return SteadyRun(Stop(reason), ticks, events, full != 0, batch_end, r)


_RUN = jitcache.entry_point(_run)
