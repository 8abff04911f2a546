"""Arming and the ground: the pre-arm checks, arming and disarming (commanded, after landing or
idling on the ground, on a crash), whether the mode asks to leave the ground, and the plant's
ground events (touchdown, liftoff, hard landing, crash, battery cutoff) as vehicle events.

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle.
"""

from __future__ import annotations

from typing import Any

from sitl.autopilot.control import DEG, ZMode
from sitl.autopilot.estimator_layout import EkfType, EstimatorHealth
from sitl.autopilot.events import EventKind
from sitl.inputs import ACCEPTED, CommandResult, FlightMode, Result, Severity
from sitl.physics.sensors.layout import FixType
from sitl.vehicle import events, flightmodes
from sitl.vehicle.flightmodes import MANUAL


def prearm_failure(self: Any) -> str:
    """The first failing pre-arm check as its STATUSTEXT, or "" when the vehicle may arm."""
    if self.mode in (FlightMode.RTL, FlightMode.LAND):
        return f"Arm: mode {self.mode.name} not armable"
    if self.mode is FlightMode.AUTO and not self.mission.items:
        return "Arm: AUTO with no mission"
    if self.mode in MANUAL and self._pilot is not None and self._pilot.throttle > 0.05:
        return "Arm: throttle not low"
    if not self.plant.landed:
        return "Arm: not on the ground"
    why = navigation_failure(self)
    if why:
        return why
    t = self.truth
    if abs(t.roll) > 10.0 * DEG or abs(t.pitch) > 10.0 * DEG:
        return "Arm: not level"
    if self.ap.batt_low_mah > 0.0 and self._remaining_mah() <= self.ap.batt_low_mah:
        return "Arm: battery below reserve"
    for name, on in self._fs.items():
        if on:
            return f"Arm: failsafe {name} active"
    if self.monitor.failed:
        return "Arm: motor failure"
    return ""


def navigation_failure(self: Any) -> str:
    """ArduCopter's navigation pre-arm checks, in its order, while the autopilot flies on the
    estimate (AHRS_EKF_TYPE 3; none on the SITL truth, 10): the estimator aligned, a 3D GNSS
    fix, then a good position estimate (attitude, horizontal and vertical position)."""
    if self.ap.ahrs_ekf_type == EkfType.SITL:
        return ""
    est = self.estimator
    if not est.health & EstimatorHealth.ALIGNED:
        return "PreArm: AHRS: EKF3 not started"
    if self.sensors.gnss().fix < FixType.FIX_3D:
        return "PreArm: GPS 1: Bad fix"
    if not est.ready:
        return "PreArm: Need Position Estimate"
    return ""


def arm(self: Any, force: bool) -> CommandResult:
    if self.armed:
        return ACCEPTED
    self.refresh_truth()
    if not force:
        why = self.prearm_failure()
        if why:
            return CommandResult(Result.DENIED, why)
    if force and self.monitor.failed and self.plant.landed:
        # a forced arm on the ground is the pilot's word that the motors were checked
        self.monitor = self._new_monitor()
        self.cascade.alloc.set_failed(frozenset())
        self._deficit = False
    self.armed = True
    self._landed_us = self.time_us if self.plant.landed else None
    self._touched_down = False
    self.cascade.reset_to(self.truth)
    self._takeoff = False
    self._event(EventKind.ARMED, "Arming motors")
    if self.mode is FlightMode.AUTO:
        flightmodes.mission_start_item(self)
    return ACCEPTED


def disarm_cmd(self: Any, force: bool) -> CommandResult:
    if not self.armed:
        return ACCEPTED
    if not force and not self.plant.landed:
        return CommandResult(Result.DENIED, "Disarm: vehicle flying")
    self._disarm("Disarming motors")
    return ACCEPTED


def disarm(self: Any, text: str) -> None:
    self.armed = False
    self._takeoff = False
    self._event(EventKind.DISARMED, text)


def idle_on_ground(self: Any, now: int, t: Any) -> None:
    """Armed on the ground with nothing asking to fly: spin at MOT_SPIN_ARM, and disarm after
    DISARM_DELAY (after a touchdown) or the idle delay."""
    self.cascade.reset_to(t)
    self._cmd = self.cascade.idle(self.ap.mot_spin_arm)
    delay = self.ap.disarm_delay if self._touched_down else self.ap.disarm_idle
    if self._landed_us is not None and now - self._landed_us >= delay * 1e6:
        self._disarm("Disarming: landed")
        if self.mode is FlightMode.AUTO:
            self.mission.finished = True


def wants_to_fly(self: Any) -> bool:
    """On the ground: does the current mode ask to leave it?"""
    m = self.mode
    c = self.cascade
    if m in (FlightMode.LAND, FlightMode.RTL):
        return False
    if m is FlightMode.STABILIZE:
        return self._pilot is not None and self._pilot.throttle > 0.05
    if m in (FlightMode.ALT_HOLD, FlightMode.LOITER):
        return c.climb_cmd > 0.0
    if m is FlightMode.GUIDED and c.z_mode is ZMode.THROTTLE:
        return self._takeoff
    return self._takeoff and not self._land_phase


def plant_events(self: Any) -> None:
    """The plant's events as vehicle events, at the end of the tick each happened in."""
    dt = self.plant.dt_us
    for e in self.plant.drain_events():
        if e.kind == "touchdown":
            self._landed_us = e.time_us
            self._touched_down = True
            events.event_at(
                self,
                e.time_us,
                EventKind.TOUCHDOWN,
                f"Touchdown at {e.value:.2f} m/s",
                value=e.value,
            )
        elif e.kind == "hard_landing":
            events.event_at(
                self,
                e.time_us,
                EventKind.HARD_LANDING,
                f"Hard landing: {e.value:.2f} m/s",
                Severity.WARNING,
                e.value,
            )
        elif e.kind == "crash":  # tipped over at touchdown: stop the motors, disarm
            events.event_at(
                self, e.time_us, EventKind.CRASH, "Crash: tipped over", Severity.CRITICAL, e.value
            )
            if self.armed:
                self._disarm("Disarming: crash")
            self._cmd = self.cascade.stop()
        elif e.kind == "liftoff":  # stamped at the start of its tick
            self._landed_us = None
            events.event_at(self, e.time_us + dt, EventKind.LIFTOFF, "Liftoff")
        elif e.kind == "battery_cutoff":
            events.event_at(
                self,
                e.time_us,
                EventKind.BATTERY_CUTOFF,
                "Battery cutoff: motors unpowered",
                Severity.CRITICAL,
                e.value,
            )
