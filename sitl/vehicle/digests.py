"""The vehicle's digests: `state_digest` (blake2b of the full state, which the rerun and
advance-versus-step tests compare) and `control_digest` (CRC-32 of the state beyond the plant's,
which the recorder folds into its samples), both over the vehicle's own numbers
(`control_values`).

Vehicle binds each function here as its method of the same name (with a leading underscore
where the method is private); moved from sitl/vehicle/facade.py as they were, their `self` is the
Vehicle.
"""

from __future__ import annotations

import hashlib
import math
import struct
import zlib
from typing import Any

_PACKERS: dict[int, struct.Struct] = {}
_NAN4 = (math.nan, math.nan, math.nan, math.nan)  # no pilot input


def _packer(n: int) -> struct.Struct:
    """The struct that packs n doubles (little-endian), made once per n."""
    packer = _PACKERS.get(n)
    if packer is None:
        packer = _PACKERS[n] = struct.Struct(f"<{n}d")
    return packer


def state_digest(self: Any) -> bytes:
    """blake2b (16 bytes) of the full state: plant, ESCs, autopilot, timers, mode, mission."""
    vals: list[float] = list(self.plant.x)
    vals += self.plant.esc.state()
    vals += (float(self.plant.tick), float(self.plant.landed), self.plant.bus_current_a)
    vals += self.cascade.state()
    vals += self.monitor.state()
    vals += control_values(self)
    packer = _packer(len(vals))
    h = hashlib.blake2b(packer.pack(*vals), digest_size=16)
    h.update(self._ap_digest)
    h.update(repr(sorted(self._pending.items())).encode())
    return h.digest()


def control_digest(self: Any) -> int:
    """CRC-32 of the state beyond the plant's (which `Plant.digest` folds in every tick):
    the autopilot's loops, filters, setpoints and failure monitor, the mode, phases and
    timers, failsafes, wind and gusts, the pilot input, the mission, the tunables and the
    inputs waiting. The autopilot kernel's whole state array is read as it lies (~0.3 us)."""
    crc = zlib.crc32(self._ap_s)  # the autopilot kernel's state array
    vals = control_values(self)
    packer = _packer(len(vals))
    crc = zlib.crc32(packer.pack(*vals), crc) ^ self._ap_crc  # the tunables' CRC, kept
    if self._pending:
        crc = zlib.crc32(repr(sorted(self._pending.items())).encode(), crc)
    return crc


def control_values(self: Any) -> tuple[float, ...]:
    """The vehicle's own state (not the plant's nor the autopilot cascade's) as numbers that
    pack as doubles (bools and ints among them: struct's "d" takes them as float() would)."""
    p = self._pilot
    landed_us, stopped_us, gcs_us = self._landed_us, self._pilot_stopped_us, self._gcs_last_us
    return (
        self._mode.value,
        self._armed,
        self._takeoff,
        self._rtl_phase,
        self._land_phase,
        landed_us if landed_us is not None else -1,
        self._touched_down,
        self._rtl_alt,
        self._yaw_face_target,
        self._pilot_seen,
        stopped_us if stopped_us is not None else -1,
        self._pilot_last_us,
        self._guided_vel_until_us,
        self._guided_att_until_us,
        gcs_us if gcs_us is not None else -1,
        *self.home,
        *self._fs.values(),
        *self._gust,
        *self._mean_wind,
        *self._turb.state(),
        *self._sim.values(),
        *((p.roll, p.pitch, p.yaw, p.throttle) if p is not None else _NAN4),
        *self.mission.state(),
    )
