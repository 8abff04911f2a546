"""Battery: open-circuit voltage from state of charge, internal-resistance sag, coulomb counting.

V_terminal = N_cells OCV(SoC) - I R_pack (airframe.md section 4.5, after ArduPilot's
SIM_Battery). The charge drawn is integrated with the rigid body (dynamics.X_CHARGE); the plant
holds the terminal voltage over each step, computed from the current drawn in the step before
(a one-step lag that breaks the algebraic loop between bus voltage and motor current).
"""

from __future__ import annotations

from bisect import bisect_right

from .params import BatteryParams


def cell_ocv_v(b: BatteryParams, soc: float) -> float:
    """Open-circuit cell voltage at state of charge `soc` (0..1), linear in the table, clamped."""
    xs, ys = b.ocv_soc, b.ocv_cell_v
    if soc <= xs[0]:
        return ys[0]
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
