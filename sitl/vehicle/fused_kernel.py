"""The compiled loop of steady GUIDED flight (`sitl.vehicle.fused.run_steady`'s body).

It is a module of its own so that `sitl.vehicle.fused` imports without compiling it: on a first
run (a cold numba cache) `sitl.jitcache.load_kernels` has it compiled by a child interpreter in
the background while the vehicle flies on the step-by-step path, which gives the same state bit
for bit (tests/unit/test_fused_loop.py); `fused.ready()` says when it is loaded. Its cache is
stamped with the sources of the plant, the autopilot and sitl/rotations.py
(`sitl.jitcache.stamp_fused_loop`): it compiles their functions into its own library, so an
edit of any of them must recompile it.
"""

from __future__ import annotations

from sitl import jitcache

jitcache.stamp_fused_loop()

import numba  # noqa: E402 - after the stamp (a cached function picks its locator when decorated)
import numpy as np  # noqa: E402

from sitl.autopilot import kernel as ap_kernel  # noqa: E402
from sitl.physics import step as plant_step  # noqa: E402
from sitl.physics.layout import DONE_SHIFT, EVENTS, REFILL, TAP_FULL, W_SENS_LEFT  # noqa: E402
from sitl.vehicle.stop import Stop  # noqa: E402

_OP_STEADY = int(ap_kernel.OP_STEADY)
_NEEDS_PYTHON = int(ap_kernel.NEEDS_PYTHON)
_C = ap_kernel.S_CMD  # the 12 speed commands in the autopilot's state (rad/s)
_LEFT = W_SENS_LEFT  # ticks the sensors' random blocks cover (sitl.physics.sense)
_END, _DUE, _GUST, _PLANT, _PYTHON, _REFILL = (int(r) for r in Stop)
_ARR = numba.float64[::1]
_MAT = numba.float64[:, ::1]
_I64 = numba.int64
_RESULT = numba.types.UniTuple(_I64, 6)

_ap = ap_kernel.step
_tick_n = plant_step.tick_n
_tick_n_tap = plant_step.tick_n_tap


@numba.njit(
    _RESULT(
        _ARR,
        _ARR,
        _ARR,
        _ARR,
        _ARR,
        _ARR,
        _ARR,
        _MAT,
        _I64,
        _I64,
        _I64,
        _I64,
        _I64,
        _I64,
        _I64,
        numba.boolean,
    ),  # fmt: skip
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
) -> tuple[int, int, int, int, int, int]:
    """The loop of `run_steady` (its arguments, in the same order, and its result as a tuple:
    reason, ticks, event flags, tap full (1 / 0), batch end, autopilot result)."""
    done = 0
    while True:
        if w[_LEFT] <= ticks_att:  # the sensors' blocks may not last the period: refill first
            return (_REFILL, done, REFILL, 0, tick, 0)
        # an autopilot tick (`tick` is a multiple of ticks_att)
        r = _ap(s, x, y, est, cov, _OP_STEADY, tick % ticks_pos == 0, face)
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
        if res & (EVENTS | TAP_FULL | REFILL):  # (REFILL: the sensors' blocks, Plant.ran_ticks)
            return (_PLANT, done, res & (EVENTS | REFILL), 1 if res & TAP_FULL else 0, end, 0)
        if done == n:
            return (_END, done, 0, 0, end, 0)
        if tick == due:
            return (_DUE, done, 0, 0, end, 0)
        if turb_ticks > 0 and tick % turb_ticks == 0:
            return (_GUST, done, 0, 0, end, 0)


#: the compiled loop without numba's dispatcher (one signature)
RUN = jitcache.entry_point(_run)
