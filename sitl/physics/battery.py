"""Battery: open-circuit voltage from state of charge, internal-resistance sag, coulomb counting,
and the pack's under-voltage cutoff.

V_terminal = N_cells OCV(SoC) - I R_pack (airframe.md section 4.5, after ArduPilot's
SIM_Battery). The charge drawn is integrated with the rigid body (dynamics.X_CHARGE); the plant
holds the terminal voltage over each step, computed from the current drawn in the step before
(a one-step lag that breaks the algebraic loop between bus voltage and motor current).

Below the OCV table's first (lowest) point the cell is nearly empty: ArduPilot's table stops at
2 % and holds its last voltage, which would let a pack give 66 V at 500 A after any charge drawn.
Here the cell voltage falls linearly from that point to 0 V at SoC 0 (and stays 0 below: an
extrapolation, not a measured curve; a real Li-ion cell's knee below ~3 V is about as steep,
2.98 V over the last 2 % here). The charge keeps counting while power flows; the state of charge
reported is clamped at 0.

Cutoff (airframe.md 2.4: 72 V for 24S, 3.0 V a cell): when the terminal voltage stays under
`cutoff_v` for `cutoff_time_s` (whole physics ticks, counted in the plant), the pack disconnects
and stays disconnected (latched until the plant is reset): the bus is at 0 V, the ESCs give
nothing and every motor freewheels. `cutoff_ticks` is that time in ticks.
"""

from __future__ import annotations

from bisect import bisect_right

from sitl.params import BatteryParams


def cell_ocv_v(b: BatteryParams, soc: float) -> float:
    """Open-circuit cell voltage (V) at state of charge `soc` (0..1): linear in the table, held
    above its last point, falling linearly to 0 V at SoC 0 below its first point, 0 V below 0."""
    xs, ys = b.ocv_soc, b.ocv_cell_v
    if soc < xs[0]:
        return ys[0] * soc / xs[0] if soc > 0.0 else 0.0
    if soc >= xs[-1]:
        return ys[-1]
    k = bisect_right(xs, soc)
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return y0 + (y1 - y0) * (soc - x0) / (x1 - x0)


def state_of_charge(b: BatteryParams, charge_used_ah: float) -> float:
    """State of charge 0..1 after drawing `charge_used_ah` (never below 0)."""
    if b.unlimited:
        return b.initial_soc
    return max(0.0, b.initial_soc - charge_used_ah / b.capacity_ah)


def terminal_voltage_v(b: BatteryParams, soc: float, current_a: float) -> float:
    """Pack terminal voltage at `soc` while delivering `current_a` (never below 0)."""
    return max(0.0, b.cells_series * cell_ocv_v(b, soc) - current_a * b.internal_resistance_ohm)


def cutoff_ticks(b: BatteryParams, dt_s: float) -> int:
    """Consecutive physics ticks of `dt_s` under `cutoff_v` after which the pack disconnects
    (the cutoff time rounded to whole ticks, at least one)."""
    return max(1, round(b.cutoff_time_s / dt_s))
