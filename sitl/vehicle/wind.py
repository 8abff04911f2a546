"""Wind: the mean wind (`set_wind`, SIM_WIND_SPD / SIM_WIND_DIR) and the Dryden gusts on top of it
(sitl.physics.turbulence, SIM_WIND_TURB), updated every TURB_TICKS physics ticks and handed to the plant
as one total wind.

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle. `sim_wind_changed` is the wind part of what was `_apply_pending`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sitl.autopilot.control import DEG
from sitl.physics.turbulence import DrydenTurbulence

TURB_TICKS = 20  # physics ticks per turbulence update (50 Hz at 1 kHz)


def set_wind(self: Any, wind_ned_m_s: tuple[float, float, float]) -> None:
    """Mean wind in NED (m/s, the direction the air moves to); turbulence adds to it."""
    self._mean_wind = (float(wind_ned_m_s[0]), float(wind_ned_m_s[1]), float(wind_ned_m_s[2]))
    mean_wind_changed(self)


def mean_wind_changed(self: Any) -> None:
    """The gusts' axes follow the mean wind (u along its horizontal direction, north when
    there is none); the plant gets the new total wind."""
    n, e = self._mean_wind[0], self._mean_wind[1]
    horiz = math.hypot(n, e)
    self._wind_axes = (n / horiz, e / horiz) if horiz > 1e-9 else (1.0, 0.0)
    push_wind(self)


def push_wind(self: Any) -> None:
    g = self._gust
    m = self._mean_wind
    self.plant.set_wind((m[0] + g[0], m[1] + g[1], m[2] + g[2]))


def update_gust(self: Any) -> None:
    """One update of the Dryden turbulence (sitl.physics.turbulence; SIM_WIND_TURB is W20, the 20 ft
    wind in m/s), every TURB_TICKS physics ticks: scales from the height of the CG above
    the ground (-down, held at 10 ft at least), V = max(|airspeed|, |mean wind|, 1 m/s)
    with the airspeed taken against the mean wind (not the gust, which would feed back on
    itself), both from the truth the autopilot read at its last tick. The gust (u along the
    horizontal mean wind, v to its right, w down) goes to the plant in NED."""
    t = self.truth
    m = self._mean_wind
    an, ae, ad = t.vn - m[0], t.ve - m[1], t.vd - m[2]
    air = math.sqrt(an * an + ae * ae + ad * ad)
    # the 1 m/s floor is the model's (sitl.physics.turbulence.V_MIN_M_S)
    speed = max(air, math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]))
    u, v, w = self._turb.step(-t.d, speed, self._sim["SIM_WIND_TURB"])
    cn, ce = self._wind_axes
    g = self._gust
    g[0] = cn * u - ce * v
    g[1] = ce * u + cn * v
    g[2] = w
    push_wind(self)


def sim_wind_changed(self: Any) -> None:
    """SIM_WIND_SPD / SIM_WIND_DIR / SIM_WIND_TURB as they are now: the mean wind (blowing from
    SIM_WIND_DIR), the gusts stopped and zeroed when the turbulence is off."""
    spd, frm = self._sim["SIM_WIND_SPD"], self._sim["SIM_WIND_DIR"] * DEG
    self._mean_wind = (-spd * math.cos(frm), -spd * math.sin(frm), 0.0)
    if self._sim["SIM_WIND_TURB"] == 0.0:
        self._gust = [0.0, 0.0, 0.0]
        self._turb.stop()
    mean_wind_changed(self)


def init_state(self: Any, seed: int) -> None:
    """Calm air; the Dryden gusts (sitl.physics.turbulence) on their own random stream from
    `seed`, updated every TURB_TICKS ticks once SIM_WIND_TURB is on."""
    (self._turb_seq,) = np.random.SeedSequence(seed).spawn(1)
    self._turb = DrydenTurbulence(
        np.random.default_rng(self._turb_seq), TURB_TICKS / self.params.rates.physics_hz
    )
    self._gust = [0.0, 0.0, 0.0]  # NED (m/s): the turbulence's latest gust
    self._mean_wind = (0.0, 0.0, 0.0)
    self._wind_axes = (1.0, 0.0)  # north, east of the gusts' u axis: along the mean wind
