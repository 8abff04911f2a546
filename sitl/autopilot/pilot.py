"""Pilot input: the stick shaping (dead band, expo, the throttle curve) and the two wire forms.

`PilotInput` (sitl.inputs) has roll, pitch, yaw in -1..1 (+ = right, nose up, nose right) and
throttle in 0..1. From MANUAL_CONTROL as a ground station sends it for a joystick (x forward =
+1000 = nose down, y right = +1000 = roll right, r twist right = +1000 = yaw right, each
-1000..1000; z throttle 0..1000), or from RC channels 1-4 (PWM 1000-2000 in ArduPilot's order
roll, pitch, throttle, yaw; low PWM on channel 2 = stick forward = nose down).
"""

from __future__ import annotations

import math

from sitl.inputs import PilotInput


def _clip(v: float, lo: float, hi: float) -> float:
    if not math.isfinite(v):
        raise ValueError(f"pilot value {v!r}: expected a finite number")
    return lo if v < lo else (hi if v > hi else v)


def from_manual_control(x: float, y: float, z: float, r: float) -> PilotInput:
    """MANUAL_CONTROL fields (each clipped to its range) -> PilotInput."""
    return PilotInput(
        roll=_clip(y, -1000.0, 1000.0) / 1000.0,
        pitch=-_clip(x, -1000.0, 1000.0) / 1000.0,
        yaw=_clip(r, -1000.0, 1000.0) / 1000.0,
        throttle=_clip(z, 0.0, 1000.0) / 1000.0,
    )


def from_rc(ch1_us: float, ch2_us: float, ch3_us: float, ch4_us: float) -> PilotInput:
    """RC channels 1-4 (PWM microseconds, clipped to 1000..2000) -> PilotInput."""
    c1, c2, c3, c4 = (_clip(c, 1000.0, 2000.0) for c in (ch1_us, ch2_us, ch3_us, ch4_us))
    return PilotInput(
        roll=(c1 - 1500.0) / 500.0,
        pitch=(c2 - 1500.0) / 500.0,
        yaw=(c4 - 1500.0) / 500.0,
        throttle=(c3 - 1000.0) / 1000.0,
    )


def shape_stick(v: float, dead_band: float, expo: float) -> float:
    """Dead band (rescaled so that full stick is still 1), then expo: (1 - e) s + e s^3."""
    a = abs(v)
    if a <= dead_band:
        return 0.0
    s = (a - dead_band) / (1.0 - dead_band)
    s = (1.0 - expo) * s + expo * s * s * s
    return s if v > 0.0 else -s


def throttle_to_thrust(stick: float, hover: float) -> float:
    """STABILIZE throttle: 0 -> 0, 0.5 -> `hover` (MOT_THST_HOVER), 1 -> 1, piecewise linear."""
    if stick <= 0.5:
        return 2.0 * stick * hover
    return hover + (stick - 0.5) * 2.0 * (1.0 - hover)


def throttle_to_climb(stick: float, dead_band: float, up_m_s: float, dn_m_s: float) -> float:
    """ALT_HOLD / LOITER throttle: climb rate (m/s, up +) with a dead band about mid stick."""
    lo, hi = 0.5 - dead_band, 0.5 + dead_band
    if stick > hi:
        return up_m_s * (stick - hi) / (1.0 - hi)
    if stick < lo:
        return -dn_m_s * (lo - stick) / lo
    return 0.0
