"""Why the compiled steady-flight loop returned (`sitl.vehicle.fused`), on its own so that the
loop's module and its Python face share it without either compiling the other."""

from __future__ import annotations

import enum


class Stop(enum.IntEnum):
    """Why `run_steady` returned (module docstring)."""

    END = 0
    DUE = 1
    GUST = 2
    PLANT = 3
    PYTHON = 4
    REFILL = 5  # the sensors' random blocks need a refill (`Plant.ran_ticks` does it)
