"""The mission executor: items 1..N (sitl.inputs.MissionItem, local NED), one at a time.

NAV_TAKEOFF climbs to the item's altitude (above home) over the current position; NAV_WAYPOINT
flies to the point, is reached within its acceptance radius (param2, else WPNAV_RADIUS) and then
holds param1 seconds; NAV_LOITER_TIME holds param1 seconds at the point; NAV_LOITER_UNLIM holds
for ever; NAV_LAND lands at the point (at the current position when north = east = 0, as
ArduCopter's lat = lon = 0); NAV_RETURN_TO_LAUNCH returns and lands; DO_CHANGE_SPEED sets the
horizontal speed (param2 m/s) and is done at once. The vehicle reports each item reached
("mission_item_reached", value = seq) and the current item ("mission_current").
"""

from __future__ import annotations

import math
from typing import Any

from sitl.autopilot.events import EventKind, LandItemPhase, RtlPhase
from sitl.inputs import MissionCommand, MissionItem


class MissionExecutor:
    def __init__(self) -> None:
        self.items: tuple[MissionItem, ...] = ()
        self.current = 0  # seq of the active item, 0: none
        self.finished = False
        self._hold_until_us: int | None = None
        self._target = (0.0, 0.0, 0.0)  # n, e, altitude up (m)
        self._phase = LandItemPhase.APPROACH

    def load(self, items: tuple[MissionItem, ...]) -> None:
        self.items = items
        self.current = 1 if items else 0
        self.finished = False

    def clear(self) -> None:
        self.load(())

    def set_current(self, seq: int) -> None:
        self.current = seq
        self.finished = False

    def current_item(self) -> MissionItem | None:
        if self.finished or not 1 <= self.current <= len(self.items):
            return None
        return self.items[self.current - 1]

    def begin(self, v: Any, it: MissionItem) -> None:
        """Set the vehicle's setpoints for item `it` (v: the Vehicle)."""
        t = v.truth
        hd = v.home[2]
        n, e, d = it.pos_ned_m
        self._hold_until_us = None
        self._phase = LandItemPhase.APPROACH
        cmd = it.command
        if cmd is MissionCommand.NAV_TAKEOFF:
            alt = -d  # up, local frame (the bridge converts the item's altitude above home)
            self._target = (t.n, t.e, alt)
            if v.plant.landed:
                v._start_takeoff(alt + hd)  # _start_takeoff takes metres above home
            else:
                v.goto(t.n, t.e, max(alt, -t.d), face=False)
        elif cmd in (
            MissionCommand.NAV_WAYPOINT,
            MissionCommand.NAV_LOITER_TIME,
            MissionCommand.NAV_LOITER_UNLIM,
        ):
            self._target = (n, e, -d)
            v.goto(n, e, -d)
        elif cmd is MissionCommand.NAV_LAND:
            if it.here:
                n, e = t.n, t.e
            self._target = (n, e, -t.d)
            v.goto(n, e, -t.d)
        elif cmd is MissionCommand.NAV_RETURN_TO_LAUNCH:
            v._rtl_phase = RtlPhase.CLIMB
            v._land_phase = False

    def update(self, v: Any, now_us: int, t: Any) -> bool:
        """Advance; True when a new item has become current (the vehicle then calls begin)."""
        it = self.current_item()
        if it is None:
            if v.armed and not v.plant.landed:
                v.land_update(t) if v._land_phase else None
            return False
        cmd = it.command
        done = False
        n, e, alt = self._target
        if cmd is MissionCommand.NAV_TAKEOFF:
            if not v.plant.landed and abs(-t.d - alt) < 0.5:
                v._takeoff = False
                done = True
        elif cmd in (
            MissionCommand.NAV_WAYPOINT,
            MissionCommand.NAV_LOITER_TIME,
            MissionCommand.NAV_LOITER_UNLIM,
        ):
            radius = (
                it.param2
                if cmd is MissionCommand.NAV_WAYPOINT and it.param2 > 0.0
                else v.ap.wpnav_radius
            )
            if self._hold_until_us is None and v.arrived(n, e, alt, radius):
                hold = it.param1 if cmd is not MissionCommand.NAV_LOITER_UNLIM else math.inf
                self._hold_until_us = (
                    now_us + int(min(max(hold, 0.0), 1e6) * 1e6) if math.isfinite(hold) else -1
                )
            if (
                self._hold_until_us is not None
                and self._hold_until_us >= 0
                and now_us >= self._hold_until_us
            ):
                done = True
        elif cmd is MissionCommand.NAV_LAND:
            if self._phase is LandItemPhase.APPROACH and v.arrived(n, e, -t.d, v.ap.wpnav_radius):
                self._phase = LandItemPhase.DESCEND
            if self._phase is LandItemPhase.DESCEND:
                v.land_update(t)
            if v.plant.landed and self._phase is LandItemPhase.DESCEND:
                done = True
        elif cmd is MissionCommand.NAV_RETURN_TO_LAUNCH:
            v.rtl_update(t)
            if v.plant.landed and v._rtl_phase is RtlPhase.LAND:
                done = True
        elif cmd is MissionCommand.DO_CHANGE_SPEED:
            if it.param2 > 0.0:
                v.cascade.set_xy_speed(min(it.param2, 50.0))
            done = True
        if not done:
            return False
        v._event(EventKind.MISSION_ITEM_REACHED, f"Reached command #{it.seq}", value=it.seq)
        if self.current >= len(self.items):
            self.finished = True
            v._event(EventKind.MISSION_COMPLETE, "Mission complete", value=it.seq)
            if not v.plant.landed and cmd is not MissionCommand.NAV_LOITER_UNLIM:
                v.goto(t.n, t.e, -t.d, face=False)  # hold where the mission ended
            return False
        self.current += 1
        return True

    def state(self) -> tuple[float, ...]:
        return (
            float(self.current),
            float(self.finished),
            float(self._hold_until_us if self._hold_until_us is not None else -2),
            *self._target,
            float(self._phase),
        )
