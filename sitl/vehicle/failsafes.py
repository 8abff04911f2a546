"""The vehicle's failsafes and its reaction to failed motors: pilot input lost, ground-station
heartbeat lost, battery low / critical (latched), geofence breached, each with its action (RTL or
LAND, or a disarm on the ground); the compiled autopilot's test for a tick on which none of them
can act (`failsafes_quiet`); and the thrust-deficit landing when the motor monitor finds rotors
failed (`motors_found_failed`).

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from sitl.autopilot.events import EventKind, Failsafe
from sitl.inputs import FlightMode, Severity
from sitl.physics.layout import X_CHARGE
from sitl.vehicle import flightmodes
from sitl.vehicle.flightmodes import MANUAL


def active_failsafe(self: Any) -> str:
    for name, on in self._fs.items():
        if on:
            return name
    return ""


def remaining_mah(self: Any, charge_ah: float | None = None) -> float:
    b = self.params.battery
    if b.unlimited:
        return b.capacity_ah * 1000.0
    if charge_ah is None:
        charge_ah = self.plant.x[X_CHARGE]
    return (b.capacity_ah * b.initial_soc - charge_ah) * 1000.0


def check_input_failsafe(self: Any, now: int) -> None:
    """Pilot input lost (the only failsafe that can disarm: on the ground in a manual mode)."""
    if self._pilot_stopped_us is None:
        return
    ap = self.ap
    lost = self._pilot_seen and now - self._pilot_last_us >= ap.rc_override_time * 1e6
    if lost:
        self._pilot = None  # the sticks are released
    if lost and not self._fs[Failsafe.INPUT]:
        flying = self.armed and not self.plant.landed
        self._fs[Failsafe.INPUT] = True
        self._event(EventKind.FAILSAFE_INPUT, "Failsafe: pilot input lost", Severity.CRITICAL)
        if self.mode in MANUAL:
            if flying and ap.fs_thr_enable:
                failsafe_action(self, ap.fs_thr_enable, Failsafe.INPUT)
            elif self.armed and self.plant.landed:
                self._disarm("Disarming: pilot input lost")


def check_other_failsafes(self: Any, now: int, fence_out: bool, charge_ah: float) -> None:
    """Ground-station heartbeat, battery, geofence (`fence_out`: the kernel's fence test at this
    tick, above FENCE_ALT_MAX or beyond FENCE_RADIUS of home; `charge_ah`: the charge used)."""
    ap = self.ap
    flying = self.armed and not self.plant.landed
    # ground station heartbeat
    if ap.fs_gcs_enable and self._gcs_last_us is not None:
        gone = now - self._gcs_last_us >= ap.fs_gcs_timeout * 1e6
        if gone and not self._fs[Failsafe.GCS]:
            self._fs[Failsafe.GCS] = True
            self._event(EventKind.FAILSAFE_GCS, "Failsafe: GCS heartbeat lost", Severity.CRITICAL)
            if flying:
                failsafe_action(self, ap.fs_gcs_enable, Failsafe.GCS)
        elif not gone and self._fs[Failsafe.GCS]:
            self._fs[Failsafe.GCS] = False
            self._event(EventKind.FAILSAFE_GCS_CLEARED, "GCS heartbeat restored")
    # battery (latched, as ArduCopter's)
    rem = self._remaining_mah(charge_ah)
    if ap.batt_crt_mah > 0.0 and rem <= ap.batt_crt_mah and not self._fs[Failsafe.BATTERY_CRITICAL]:
        self._fs[Failsafe.BATTERY_CRITICAL] = True
        self._event(
            EventKind.FAILSAFE_BATTERY, "Failsafe: battery critical", Severity.CRITICAL, rem
        )
        if flying:
            failsafe_action(
                self, {1: 3, 2: 1}.get(ap.batt_fs_crt_act, ap.batt_fs_crt_act), "battery"
            )
    elif ap.batt_low_mah > 0.0 and rem <= ap.batt_low_mah and not self._fs[Failsafe.BATTERY_LOW]:
        self._fs[Failsafe.BATTERY_LOW] = True
        self._event(EventKind.FAILSAFE_BATTERY, "Failsafe: battery low", Severity.WARNING, rem)
        if flying:
            failsafe_action(
                self, {1: 3, 2: 1}.get(ap.batt_fs_low_act, ap.batt_fs_low_act), "battery"
            )
    # geofence
    if ap.fence_enable:
        out = fence_out
        if out and not self._fs[Failsafe.FENCE] and flying:
            self._fs[Failsafe.FENCE] = True
            self._event(EventKind.FAILSAFE_FENCE, "Fence breached", Severity.CRITICAL)
            if ap.fence_action:
                failsafe_action(self, ap.fence_action, Failsafe.FENCE)
        elif not out and self._fs[Failsafe.FENCE]:
            self._fs[Failsafe.FENCE] = False
            self._event(EventKind.FAILSAFE_FENCE_CLEARED, "Fence breach cleared")


def failsafe_action(self: Any, action: int, why: str) -> None:
    """action: 1 RTL, 3 LAND (ArduCopter's FS_THR_ENABLE numbers)."""
    target = FlightMode.RTL if action == 1 else FlightMode.LAND
    if self.mode in (target, FlightMode.LAND):
        return
    self.mode = target
    flightmodes.enter_mode(self, target)
    self._event(
        EventKind.MODE,
        f"Mode {target.name} ({why} failsafe)",
        Severity.WARNING,
        float(target.value),
    )


def failsafes_quiet(self: Any, fence_out: bool, charge_ah: float, flying: bool) -> bool:
    """True when `_check_other_failsafes` would do nothing this tick (so it is skipped):
    no ground-station timeout armed, the charge used too small for either battery threshold
    (with a margin far above rounding), the fence test unchanged."""
    ap = self.ap
    if ap.fs_gcs_enable and self._gcs_last_us is not None:
        return False
    if self._batt_quiet_ap is not ap:
        self._batt_quiet_below = battery_quiet_charge(self)
        self._batt_quiet_ap = ap
    if not charge_ah < self._batt_quiet_below:
        return False
    if ap.fence_enable:
        on = self._fs[Failsafe.FENCE]
        if (fence_out and not on and flying) or (not fence_out and on):
            return False
    return True


def battery_quiet_charge(self: Any) -> float:
    """The charge used (Ah) below which neither battery threshold can be reached."""
    ap = self.ap
    b = self.params.battery
    on = [v for v in (ap.batt_crt_mah, ap.batt_low_mah) if v > 0.0]
    if not on:
        return math.inf
    m = max(on)
    if b.unlimited:
        return math.inf if b.capacity_ah * 1000.0 > m else -math.inf
    full = b.capacity_ah * b.initial_soc
    return full - m / 1000.0 - 1e-9 * max(1.0, abs(full))


def motors_found_failed(self: Any, rotors: Iterable[int], recovered: Iterable[int] = ()) -> None:
    """The monitor found these rotors (0-based) failed, and those healthy again: the
    allocator flies with the ones it trusts. When those cannot hover with zero moments
    (the allocator's `deficit`), the vehicle says so once and lands (LAND, as ArduCopter's
    failsafes do: the pilot may take another mode)."""
    rotors, recovered = list(rotors), list(recovered)
    if not rotors and not recovered:
        return
    alloc = self.cascade.alloc
    alloc.set_failed(frozenset(self.monitor.failed))
    for i in rotors:
        self._event(
            EventKind.MOTOR_FAILURE_DETECTED,
            f"Motor {i + 1} failure detected",
            Severity.CRITICAL,
            i + 1,
        )
    for i in recovered:
        self._event(EventKind.MOTOR_RECOVERED, f"Motor {i + 1} recovered", Severity.NOTICE, i + 1)
    if alloc.deficit and not self._deficit:
        self._event(
            EventKind.THRUST_DEFICIT,
            "Thrust deficit: descending",
            Severity.CRITICAL,
            alloc.hover_util,
        )
        if self.armed and not self.plant.landed:
            failsafe_action(self, 3, "thrust deficit")
    self._deficit = alloc.deficit


def init_state(self: Any) -> None:
    """No failsafe on, no ground station heard, no thrust deficit."""
    self._fs = dict.fromkeys(Failsafe, False)  # in Failsafe's order (the digest's)
    self._gcs_last_us = None
    self._deficit = False  # a thrust-deficit episode is on (said once, until it ends)
    self._batt_quiet_ap = None  # the parameters `_batt_quiet_below` was computed for
    self._batt_quiet_below = -math.inf
