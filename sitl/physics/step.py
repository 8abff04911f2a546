"""The compiled physics tick: battery, ESCs, one RK4 step, ground, digest, in one numba call.

A tick (`tick_once`), in order: the battery's terminal voltage from the charge drawn and the
last tick's current, and its cutoff (`battery.supply`); the 12 ESC speed loops
(`motors.esc_loops`, eq. 26), their voltages held over the tick; then, landed, the vehicle stays
held unless the forces would lift it (`ground.lifts`: a lift-off event), only its motors and
battery moving; airborne, one RK4 step (`integrator.rk4_into`) and the touchdown test
(`ground.contact_drop`, `ground.touch_down`: a touchdown event). A STUCK rotor holds its
speed; no rotor turns backwards. The battery current of the tick follows from the charge drawn.

Everything a tick reads or writes lives in one float64 array (`work`, WORK layout), followed by
the constants (CONST layout, from W_SIZE on), so a tick is one call with one array and the 12
speed commands as scalars: unboxing a Python list into numba costs more than the physics.
The entry points (`tick`, `tick_n`, `tick_n_tap`) are compiled at import with explicit
signatures and cached on disk (`sitl.jitcache`): only the first run on a machine pays the
compilation. `tick_n` runs up to n ticks with the same commands, stopping after a tick with
events so that each event is reported at its own tick; after the plant's part each tick runs
the sensor models on its truth (`sense.sense`: REFILL when their random blocks are used up,
which stops a batch too, so that the caller refills them before the next tick) and folds the
digest (`digest.fold_digest`, the sensors' outputs with it).
"""

from __future__ import annotations

import numba
import numpy as np

from sitl.physics import battery, ground, motors
from sitl.physics.airframe import N_ROTORS
from sitl.physics.digest import fold_digest
from sitl.physics.dynamics import derivative_into
from sitl.physics.integrator import rk4_into
from sitl.physics.jit import ARR, F64, inner, jit
from sitl.physics.layout import (
    C_DT,
    DONE_SHIFT,
    LIFTOFF,
    N_STATE,
    STUCK,
    T_PERIOD,
    TAP_FULL,
    TOUCHDOWN,
    W_BUS_A,
    W_K1,
    W_LANDED,
    W_MODE,
    W_NEW,
    W_SIZE,
    W_STUCK,
    W_TICK,
    W_X,
    X_CHARGE,
    X_MOTOR,
)
from sitl.physics.sample import tap_write
from sitl.physics.sense import sense


@inner
def tick_once(w: np.ndarray, c: np.ndarray, cmd: tuple[float, ...]) -> int:
    """One physics tick of the plant held in `w` with the 12 speed commands (rad/s, already
    checked); returns LIFTOFF | TOUCHDOWN | CUTOFF flags."""
    x = w[W_X : W_X + N_STATE]
    new = w[W_NEW : W_NEW + N_STATE]
    dt = c[C_DT]
    bus_v, events = battery.supply(w, c)
    motors.esc_loops(w, c, cmd, bus_v)

    lift = True
    if w[W_LANDED] != 0.0:
        derivative_into(w, c, W_X, W_K1, False)
        lift = ground.lifts(w)
    rk4_into(w, c, dt)
    if not lift:  # held by the ground: only motors and battery move
        for i in range(13):
            new[i] = x[i]
    else:
        if w[W_LANDED] != 0.0:
            w[W_LANDED] = 0.0
            events |= LIFTOFF
        drop = ground.contact_drop(new, 0, c)
        if drop == drop:  # not NaN: the lowest skid end reached the ground
            ground.touch_down(w, c, new, drop)
            events |= TOUCHDOWN
    for i in range(N_ROTORS):
        if w[W_MODE + i] == STUCK:
            new[X_MOTOR + i] = w[W_STUCK + i]
        elif new[X_MOTOR + i] < 0.0:
            new[X_MOTOR + i] = 0.0
    w[W_BUS_A] = (new[X_CHARGE] - x[X_CHARGE]) * 3600.0 / dt
    for i in range(N_STATE):
        x[i] = new[i]
    return events


@jit(numba.int64(ARR, *([F64] * N_ROTORS)))
def tick(
    w: np.ndarray,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    c9: float,
    c10: float,
    c11: float,
) -> int:
    """One physics tick with the 12 speed commands (rad/s, already checked), the sensors
    ticked, digest folded; returns LIFTOFF | TOUCHDOWN | CUTOFF | REFILL flags. The constants are the tail of `w` (from W_SIZE):
    one array argument less to unbox a call (60 ns of a 1.8 us step)."""
    c = w[W_SIZE:]
    events = tick_once(w, c, (c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11))
    events |= sense(w, c)
    fold_digest(w)
    return events


@jit(numba.int64(ARR, numba.int64, *([F64] * N_ROTORS)))
def tick_n(
    w: np.ndarray,
    n: int,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    c9: float,
    c10: float,
    c11: float,
) -> int:
    """Up to n ticks of `tick` with the same commands, stopping after the first tick that has
    events or REFILL (so that each event is reported at its own tick, and the sensors' blocks
    are refilled in time); returns ticks_done << DONE_SHIFT | flags (TAP_FULL is
    `tick_n_tap`'s only)."""
    c = w[W_SIZE:]
    cmd = (c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11)
    for i in range(n):
        events = tick_once(w, c, cmd) | sense(w, c)
        fold_digest(w)
        if events:
            return ((i + 1) << DONE_SHIFT) | events
    return n << DONE_SHIFT


@jit(numba.int64(ARR, ARR, ARR, numba.int64, *([F64] * N_ROTORS)))
def tick_n_tap(
    w: np.ndarray,
    tap: np.ndarray,
    src: np.ndarray,
    n: int,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    c6: float,
    c7: float,
    c8: float,
    c9: float,
    c10: float,
    c11: float,
) -> int:
    """`tick_n` that also writes the tap's rows where due (`sample.tap_write`, at every tick
    that is a multiple of the tap's period); it stops after a tick with events or after the row
    that fills the tap. Returns ticks_done << DONE_SHIFT | TAP_FULL | flags."""
    c = w[W_SIZE:]
    cmd = (c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11)
    period = tap[T_PERIOD]
    for i in range(n):
        events = tick_once(w, c, cmd) | sense(w, c)
        fold_digest(w)
        if w[W_TICK] % period == 0.0 and tap_write(w, tap, src):
            events |= TAP_FULL
        if events:
            return ((i + 1) << DONE_SHIFT) | events
    return n << DONE_SHIFT
