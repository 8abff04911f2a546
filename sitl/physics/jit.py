"""How the plant's functions are compiled: numba's `njit`, cached on disk, without the GIL,
with numpy's error model (a division by zero gives inf or NaN, not an exception).

`jit(signature)` compiles at import (an entry point Python calls: `step.tick`, ...); `inner`
compiles at the first call, and a function that only other compiled functions call is compiled
into its callers (cached with them), so a warm start loads few functions. Under numba's own
NUMBA_DISABLE_JIT=1 both return the plain Python function: the same code runs uncompiled.
"""

from __future__ import annotations

import functools
from typing import Any

import numba

F64 = numba.float64
ARR = numba.float64[::1]  # a C-contiguous float64 array (the work array, the tap)
jit: Any = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")
inner: Any = functools.partial(numba.njit, cache=True, nogil=True, error_model="numpy")
# `hot`: an `inner` function inlined into its callers by numba itself (inline="always"), for the
# small functions of the tick's inner loops; LLVM does not inline across the modules' separately
# compiled functions, and the calls cost 5 % of a tick. Only for functions with few call sites:
# each inlined copy is compiled again (cold compilation time).
hot: Any = functools.partial(
    numba.njit, cache=True, nogil=True, error_model="numpy", inline="always"
)
