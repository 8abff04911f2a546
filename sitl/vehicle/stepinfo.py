"""Step-response figures, as the issues define them.

Times run from the step command. Settling is the last entry into a band of `band` (2 %) of the
step size around the final setpoint; overshoot is the peak beyond the setpoint relative to the
step size; steady-state error is the mean error over the last `sse_window_s` of the record,
relative to the step size; rise time is 10 % to 90 % of the step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class StepFigures:
    rise_s: float
    settling_s: float
    overshoot_pct: float
    steady_state_error_pct: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def meets(self, settling_s: float, overshoot_pct: float, sse_pct: float = 1.0) -> bool:
        return (
            self.settling_s < settling_s
            and self.overshoot_pct <= overshoot_pct
            and abs(self.steady_state_error_pct) < sse_pct
        )


def step_figures(
    t_s: Sequence[float],
    y: Sequence[float],
    y0: float,
    y1: float,
    t_step_s: float = 0.0,
    band: float = 0.02,
    sse_window_s: float = 1.0,
) -> StepFigures:
    """Figures of a response y(t) to a setpoint step from y0 to y1 commanded at t_step_s."""
    size = y1 - y0
    if size == 0:
        raise ValueError("step size is zero")
    rel = [(v - y0) / size for v in y]  # 0 before, 1 at the setpoint
    times = [t - t_step_s for t in t_s]
    after = [(t, r) for t, r in zip(times, rel, strict=True) if t >= 0.0]
    t10 = next((t for t, r in after if r >= 0.1), float("nan"))
    t90 = next((t for t, r in after if r >= 0.9), float("nan"))
    settle = 0.0
    for t, r in after:
        if abs(r - 1.0) > band:
            settle = t
    # settle is the last time outside the band; the next sample is inside
    idx = [t for t, _ in after]
    if settle > 0.0:
        later = [t for t in idx if t > settle]
        settle = later[0] if later else float("inf")
    peak = max(r for _, r in after)
    t_end = after[-1][0]
    window = [r for t, r in after if t >= t_end - sse_window_s]
    sse = (1.0 - sum(window) / len(window)) * 100.0
    return StepFigures(
        rise_s=t90 - t10,
        settling_s=settle,
        overshoot_pct=max(0.0, (peak - 1.0) * 100.0),
        steady_state_error_pct=sse,
    )
