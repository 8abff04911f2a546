"""Battery: open-circuit voltage from state of charge, internal-resistance sag, coulomb counting,
and the pack's under-voltage cutoff.

V_terminal = N_cells OCV(SoC) - I R_pack (airframe.md section 4.5, after ArduPilot's
SIM_Battery). The charge drawn is integrated with the rigid body (state `charge_used_ah`,
dynamics.derivative_into); the plant holds the terminal voltage over each step, computed from
the current drawn in the step before (a one-step lag that breaks the algebraic loop between bus
voltage and motor current).

Below the OCV table's first (lowest) point the cell is nearly empty: ArduPilot's table stops at
2 % and holds its last voltage, which would let a pack give 66 V at 500 A after any charge drawn.
Here the cell voltage falls linearly from that point to 0 V at SoC 0 (and stays 0 below: an
extrapolation, not a measured curve; a real Li-ion cell's knee below ~3 V is about as steep,
2.98 V over the last 2 % here). The charge keeps counting while power flows; the state of charge
reported is clamped at 0.

Cutoff (airframe.md 2.4: 72 V for 24S, 3.0 V a cell): when the terminal voltage stays under
`cutoff_v` for `cutoff_time_s` (whole physics ticks), the pack disconnects and stays
disconnected (latched until the plant is reset): the bus is at 0 V, the ESCs give nothing and
every motor freewheels (`supply`). `cutoff_ticks` is that time in ticks.

The compiled functions read the pack from the constant array (CONST layout); the Python
functions taking `BatteryParams` (`cell_ocv_v`, `state_of_charge`, `terminal_voltage_v`) run
the same compiled functions on that pack's constants.
"""

from __future__ import annotations

import numpy as np

from sitl.params import BatteryParams
from sitl.physics.airframe import N_ROTORS
from sitl.physics.jit import hot, inner
from sitl.physics.layout import (
    C_CAP,
    C_CELLS,
    C_CUTOFF_TICKS,
    C_CUTOFF_V,
    C_N_OCV,
    C_OCV,
    C_RINT,
    C_SOC0,
    C_UNLIMITED,
    CUTOFF,
    FREEWHEEL,
    W_BUS_A,
    W_BUS_V,
    W_CUTOFF,
    W_CUTOFF_AT_V,
    W_MODE,
    W_UNDER,
    W_X,
    X_CHARGE,
)


@inner
def soc_of(c: np.ndarray, charge_used_ah: float) -> float:
    """State of charge 0..1 after drawing `charge_used_ah` (never below 0; the initial one for
    an unlimited pack)."""
    if c[C_UNLIMITED] != 0.0:
        return c[C_SOC0]  # type: ignore[no-any-return]
    soc = c[C_SOC0] - charge_used_ah / c[C_CAP]
    return soc if soc > 0.0 else 0.0  # type: ignore[no-any-return]


@inner
def cell_ocv(c: np.ndarray, soc: float) -> float:
    """Open-circuit cell voltage (V) at `soc`: linear in the table, held above its last point,
    linear to 0 V at SoC 0 below its first point, 0 V below 0."""
    n = int(c[C_N_OCV])
    xs = c[C_OCV : C_OCV + n]
    ys = c[C_OCV + n : C_OCV + 2 * n]
    if soc < xs[0]:  # below the table: linear to 0 V at SoC 0
        return ys[0] * soc / xs[0] if soc > 0.0 else 0.0  # type: ignore[no-any-return]
    if soc >= xs[n - 1]:
        return ys[n - 1]  # type: ignore[no-any-return]
    k = 1
    while xs[k] <= soc:  # bisect_right
        k += 1
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return y0 + (y1 - y0) * (soc - x0) / (x1 - x0)  # type: ignore[no-any-return]


@inner
def pack_v(c: np.ndarray, soc: float, current_a: float) -> float:
    """Terminal voltage (V) at `soc` delivering `current_a`: N_cells OCV - I R (never < 0)."""
    v = c[C_CELLS] * cell_ocv(c, soc) - current_a * c[C_RINT]
    return v if v > 0.0 else 0.0  # type: ignore[no-any-return]


@hot
def supply(w: np.ndarray, c: np.ndarray) -> tuple[float, int]:
    """The bus voltage held over this tick (V) from the charge drawn and the last tick's current,
    and the pack's cutoff: returns (bus_v, CUTOFF or 0); on the tick it disconnects every
    motor's mode becomes FREEWHEEL and the bus 0 V from then on."""
    if w[W_CUTOFF] != 0.0:
        w[W_BUS_V] = 0.0
        return 0.0, 0
    bus_v = pack_v(c, soc_of(c, w[W_X + X_CHARGE]), w[W_BUS_A])
    events = 0
    if bus_v < c[C_CUTOFF_V]:
        w[W_UNDER] += 1.0
        if w[W_UNDER] > c[C_CUTOFF_TICKS]:  # held under for C_CUTOFF_TICKS ticks
            w[W_CUTOFF] = 1.0
            w[W_CUTOFF_AT_V] = bus_v
            for i in range(N_ROTORS):
                w[W_MODE + i] = FREEWHEEL
            bus_v = 0.0
            events = CUTOFF
    else:
        w[W_UNDER] = 0.0
    w[W_BUS_V] = bus_v
    return bus_v, events


def cutoff_ticks(b: BatteryParams, dt_s: float) -> int:
    """Consecutive physics ticks of `dt_s` under `cutoff_v` after which the pack disconnects
    (the cutoff time rounded to whole ticks, at least one)."""
    return max(1, round(b.cutoff_time_s / dt_s))


def put_constants(c: np.ndarray, b: BatteryParams, dt_s: float) -> None:
    """Write pack `b` into the constant array `c` (CONST layout, with room for its table)."""
    n = len(b.ocv_soc)
    c[C_CELLS], c[C_CAP], c[C_RINT], c[C_SOC0] = (
        b.cells_series,
        b.capacity_ah,
        b.internal_resistance_ohm,
        b.initial_soc,
    )
    c[C_UNLIMITED] = 1.0 if b.unlimited else 0.0
    c[C_CUTOFF_V] = b.cutoff_v
    c[C_CUTOFF_TICKS] = cutoff_ticks(b, dt_s)
    c[C_N_OCV] = n
    c[C_OCV : C_OCV + n] = b.ocv_soc
    c[C_OCV + n : C_OCV + 2 * n] = b.ocv_cell_v


def _constants(b: BatteryParams) -> np.ndarray:
    c = np.zeros(C_OCV + 2 * len(b.ocv_soc))
    put_constants(c, b, 1.0)
    return c


def cell_ocv_v(b: BatteryParams, soc: float) -> float:
    """Open-circuit cell voltage (V) of pack `b` at state of charge `soc` (`cell_ocv`)."""
    return float(cell_ocv(_constants(b), float(soc)))


def state_of_charge(b: BatteryParams, charge_used_ah: float) -> float:
    """State of charge 0..1 of pack `b` after drawing `charge_used_ah` (`soc_of`)."""
    return float(soc_of(_constants(b), float(charge_used_ah)))


def terminal_voltage_v(b: BatteryParams, soc: float, current_a: float) -> float:
    """Terminal voltage (V) of pack `b` at `soc` while delivering `current_a` (`pack_v`)."""
    return float(pack_v(_constants(b), float(soc), float(current_a)))
