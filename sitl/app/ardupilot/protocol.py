"""ArduPilot SITL's JSON physics protocol, as its `libraries/SITL/SIM_JSON.cpp` speaks it.

Each physics frame ArduPilot sends one UDP datagram, little-endian:

    uint16 magic (18458: 16 channels; 29569: 32 channels, SERVO_32_ENABLE 1)
    uint16 frame_rate (Hz, SIM_RATE_HZ)
    uint32 frame_count
    uint16 pwm[16] (or pwm[32])

and waits for exactly one reply, sent to the datagram's source: one JSON object between two
newlines, with `timestamp` (s of physics time), `imu.gyro` (rad/s, body FRD), `imu.accel_body`
(m/s^2, specific force: about (0, 0, -9.81) at rest), `position` (m, NED from home), `velocity`
(m/s, NED), `quaternion` (w, x, y, z, body to NED) and optional fields such as `rng_1` (m, a
downward rangefinder).
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEAD = struct.Struct("<HHI")
_PWM16 = struct.Struct("<16H")
_PWM32 = struct.Struct("<32H")
SIZE_16 = _HEAD.size + _PWM16.size  # 40 bytes
SIZE_32 = _HEAD.size + _PWM32.size  # 72 bytes


class BadDatagram(ValueError):
    """A datagram that is not a servo frame (its reason in the message)."""


@dataclass(frozen=True, slots=True)
class ServoFrame:
    """One servo frame: the physics rate ArduPilot runs at (Hz), its frame counter and the
    channels' PWM (us; 16 or 32 of them)."""

    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]


def parse_servo(data: bytes) -> ServoFrame:
    """The servo frame in `data`; BadDatagram when it is not one (size, magic, rate)."""
    if len(data) < _HEAD.size:
        raise BadDatagram(f"{len(data)} bytes: shorter than a servo frame's header")
    magic, rate, count = _HEAD.unpack_from(data)
    if magic == MAGIC_16:
        size, pwm = SIZE_16, _PWM16
    elif magic == MAGIC_32:
        size, pwm = SIZE_32, _PWM32
    else:
        raise BadDatagram(f"magic {magic}: expected {MAGIC_16} (16 channels) or {MAGIC_32} (32)")
    if len(data) != size:
        raise BadDatagram(f"{len(data)} bytes with magic {magic}: expected {size}")
    if rate == 0:
        raise BadDatagram("frame rate 0 Hz")
    return ServoFrame(rate, count, pwm.unpack_from(data, _HEAD.size))


def servo_datagram(frame_rate_hz: int, frame_count: int, pwm_us: tuple[int, ...]) -> bytes:
    """The datagram ArduPilot would send for these values (16 or 32 channels): for tests and
    tools that stand in for it."""
    if len(pwm_us) == 16:
        return _HEAD.pack(MAGIC_16, frame_rate_hz, frame_count) + _PWM16.pack(*pwm_us)
    if len(pwm_us) == 32:
        return _HEAD.pack(MAGIC_32, frame_rate_hz, frame_count) + _PWM32.pack(*pwm_us)
    raise ValueError(f"{len(pwm_us)} channels: expected 16 or 32")


def _finite(values: tuple[float, ...]) -> list[float]:
    return [v if math.isfinite(v) else 0.0 for v in values]


def reply(
    time_s: float,
    gyro_frd_rad_s: tuple[float, float, float],
    accel_frd_m_s2: tuple[float, float, float],
    pos_ned_m: tuple[float, float, float],
    vel_ned_m_s: tuple[float, float, float],
    q_body_to_ned: tuple[float, float, float, float],
    range_m: float | None = None,
) -> bytes:
    """The JSON reply to one frame, newline-framed, without spaces (as ArduPilot's examples
    write it; the numbers as Python's shortest repr, as `json.dumps` writes them). A non-finite
    number (a plant gone wrong) goes out as 0, never as JSON's invalid NaN, which would make
    ArduPilot drop the reply and resend the frame forever."""
    nums = (*gyro_frd_rad_s, *accel_frd_m_s2, *pos_ned_m, *vel_ned_m_s, *q_body_to_ned)
    if math.isfinite(math.fsum(nums)) and math.isfinite(time_s):  # the common case: formatted
        g0, g1, g2, a0, a1, a2, p0, p1, p2, v0, v1, v2, q0, q1, q2, q3 = (float(v) for v in nums)
        text = (
            f'\n{{"timestamp":{time_s!r},"imu":{{"gyro":[{g0!r},{g1!r},{g2!r}],'
            f'"accel_body":[{a0!r},{a1!r},{a2!r}]}},"position":[{p0!r},{p1!r},{p2!r}],'
            f'"velocity":[{v0!r},{v1!r},{v2!r}],"quaternion":[{q0!r},{q1!r},{q2!r},{q3!r}]'
        )
        if range_m is not None and math.isfinite(range_m):
            text += f',"rng_1":{float(range_m)!r}'
        return (text + "}\n").encode()
    body: dict[str, object] = {
        "timestamp": time_s,
        "imu": {"gyro": _finite(gyro_frd_rad_s), "accel_body": _finite(accel_frd_m_s2)},
        "position": _finite(pos_ned_m),
        "velocity": _finite(vel_ned_m_s),
        "quaternion": _finite(q_body_to_ned),
    }
    if range_m is not None and math.isfinite(range_m):
        body["rng_1"] = range_m
    return b"\n" + json.dumps(body, separators=(",", ":")).encode() + b"\n"
