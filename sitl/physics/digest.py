"""The plant's state digest: a running 64-bit fold of its full state after every tick, for
checking that a re-run is bit-exact (`Plant.digest`, an int in [0, 2^64)).

After each tick the 55 words x (26, STATE layout), the ESC integrators (12), the ESC's last
measured speeds (12), the battery current of the tick (it sets the next tick's voltage), the
landed flag (1.0 / 0.0), the tick (as a float), the battery cutoff latch (1.0 / 0.0) and the
ticks the terminal voltage has been under the cutoff (as a float) are taken as float64 bit
patterns b_i; then
  acc = sum_i b_i (2 i + 1) G mod 2^64,  G = 0x9E3779B97F4A7C15,
  digest = splitmix64_finaliser(digest XOR acc)
(the finaliser: z ^= z >> 30; z *= 0xBF58476D1CE4E5B9; z ^= z >> 27; z *= 0x94D049BB133111EB;
z ^= z >> 31, all mod 2^64). Every step is a bijection of each word, so a one-ulp change of any
word at a tick changes that tick's digest and, the state then differing, every later one (with
probability 1 - 2^-64 per tick). It starts at `DIGEST_SEED`; a reset restarts it there. It is
folded inside the compiled tick (about 30 ns of its ~1 us, always on).
"""

from __future__ import annotations

import numba
import numpy as np

from sitl.physics.airframe import N_ROTORS
from sitl.physics.jit import inner
from sitl.physics.layout import (
    N_STATE,
    W_BUS_A,
    W_CUTOFF,
    W_DIGEST,
    W_LANDED,
    W_LAST_W,
    W_SENS_AT,
    W_TICK,
    W_UNDER,
    W_X,
)
from sitl.physics.sensors.layout import Y_FROM, Y_SIZE

DIGEST_SEED = 0xCBF29CE484222325  # FNV-1a's offset basis: the digest before the first tick
DIGEST_WORDS = N_STATE + 2 * N_ROTORS + 5  # x, ESCs' integrators and last speeds, A, landed,
# tick, the cutoff latch and the ticks under the cutoff voltage
GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # word i is weighted by (2 i + 1) * GOLDEN (odd)
_GOLDEN_2 = np.uint64((2 * 0x9E3779B97F4A7C15) % 2**64)
MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
MIX_2 = np.uint64(0x94D049BB133111EB)


@inner
def fold_digest(w: np.ndarray) -> None:
    """Count the tick and fold the plant's state into the running digest (module docstring):
    the words from W_X through the ESC's last speeds (contiguous), then the battery current, the
    landed flag, the tick, the cutoff latch, the ticks under the cutoff voltage and the sensors'
    outputs."""
    w[W_TICK] += 1.0
    u = w.view(np.uint64)
    acc = np.uint64(0)
    k = GOLDEN
    for i in range(W_X, W_LAST_W + N_ROTORS):
        acc += u[i] * k
        k += _GOLDEN_2
    acc += u[W_BUS_A] * k
    k += _GOLDEN_2
    acc += u[W_LANDED] * k
    k += _GOLDEN_2
    acc += u[W_TICK] * k
    k += _GOLDEN_2
    acc += u[W_CUTOFF] * k
    k += _GOLDEN_2
    acc += u[W_UNDER] * k
    y = int(w[W_SENS_AT]) + Y_FROM  # the sensors' outputs, where `sense` finds them
    for i in range(y, y + Y_SIZE):
        k += _GOLDEN_2
        acc += u[i] * k
    z = u[W_DIGEST] ^ acc
    z = (z ^ (z >> np.uint64(30))) * MIX_1
    z = (z ^ (z >> np.uint64(27))) * MIX_2
    u[W_DIGEST] = z ^ (z >> np.uint64(31))


if getattr(
    numba.config, "DISABLE_JIT", False
):  # uncompiled: the same function, numpy's overflow warnings off
    _fold_python = fold_digest

    def fold_digest(w: np.ndarray) -> None:  # type: ignore[no-redef]
        """`fold_digest` run as plain Python: its uint64 products wrap mod 2^64 as intended,
        which numpy would warn of at every product (four fifths of the fold's time)."""
        with np.errstate(over="ignore"):
            _fold_python(w)
