"""The vehicle's failsafes and its reaction to failed motors: pilot input lost, ground-station
heartbeat lost, battery low / critical (latched), geofence breached, each with its action (RTL or
LAND, or a disarm on the ground); the compiled autopilot's test for a tick on which none of them
can act (`failsafes_quiet`); the thrust-deficit landing when the motor monitor finds rotors
failed (`motors_found_failed`); and, flying on the estimate, ArduCopter's estimator checks
(`check_estimator`: the EKF failsafe of ekf_check.cpp, the GPS glitch report, what the
estimator stopped or started using).

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from sitl.autopilot import kernel as ap_kernel
from sitl.autopilot.estimator_layout import EkfStatus, EkfType, EstimatorHealth
from sitl.autopilot.estimator_view import ekf_variance_bad
from sitl.autopilot.events import EventKind, Failsafe, RtlPhase
from sitl.autopilot.navigation import estimator_word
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


# --- the estimator's checks (flying on the estimate) ------------------------------------------

EKF_CHECK_PERIOD_US = 100_000  # ArduCopter runs ekf_check at 10 Hz ...
EKF_CHECK_ITERATIONS = 10  # ... and acts after 10 bad checks in a row (1 s)
# modes that need a position estimate (ArduCopter's requires_GPS): the EKF failsafe acts in them
_NEEDS_POSITION = (FlightMode.AUTO, FlightMode.GUIDED, FlightMode.LOITER, FlightMode.RTL)
# ekf_check's "navigating": the absolute position. ArduCopter also counts a dead-reckoned
# relative one (ekf_has_relative_position, until FS_DR_TIMEOUT 30 s) and instead takes its
# dead-reckoning failsafe (FS_DR_ENABLE) when EKF3 starts dead reckoning (its GNSS position
# timed out: 10 s with drag fusion); here the EKF failsafe acts then, and its LAND holds the
# dead-reckoned position (flightmodes.dead_reckoned_position_ok) as that failsafe's would.
_NAVIGATING = EkfStatus.POS_HORIZ_ABS

# what the estimator stopped (set) and started (cleared) using, said when its bit changes:
# (bit, text when set, severity, text when cleared). EKF3 says "EKF3 IMU0 stopped aiding" and
# "EKF3 IMU0 is using GPS"; the compass and baro texts are ours (EKF3 only logs those).
_HEALTH_TEXTS = (
    (
        EstimatorHealth.DEAD_RECKONING,
        "EKF3 IMU0 GNSS timeout: dead reckoning",
        Severity.WARNING,
        "EKF3 IMU0 is using GPS",
    ),
    (
        EstimatorHealth.MAG_TIMEOUT,
        "EKF3 IMU0 compass timeout: heading on gyros",
        Severity.WARNING,
        "EKF3 IMU0 is using the compass",
    ),
    (
        EstimatorHealth.BARO_TIMEOUT,
        "EKF3 IMU0 baro timeout: height from GNSS",
        Severity.WARNING,
        "EKF3 IMU0 is using the baro",
    ),
)


def check_estimator(self: Any, now: int) -> None:
    """Flying on the estimate: say what its health bits say when they change (GPS glitch, dead
    reckoning, compass or baro lost and back), and ArduCopter's ekf_check every 100 ms; then
    tell the compiled steady loop what was seen (S_EST_SEEN) and whether the check counts
    (S_EKF_WATCH: it must look at every tick until the count is back to zero)."""
    s = self._ap_s
    if self.ap.ahrs_ekf_type == EkfType.SITL:
        s[ap_kernel.S_EKF_WATCH] = 0.0
        return
    word = estimator_word(self._est)
    if word != s[ap_kernel.S_EST_SEEN]:
        _estimator_changed(self)
        s[ap_kernel.S_EST_SEEN] = word
    if now < self._ekf_next_us:
        return
    self._ekf_next_us = now + EKF_CHECK_PERIOD_US
    ekf_check(self)
    s[ap_kernel.S_EKF_WATCH] = 1.0 if self._ekf_fail_count > 0 else 0.0


def _estimator_changed(self: Any) -> None:
    est = self.estimator
    health, flags = est.health, est.status
    was_health, was_flags = self._est_health_seen, self._est_flags_seen
    self._est_health_seen, self._est_flags_seen = health, flags
    if not (health & EstimatorHealth.ALIGNED and was_health & EstimatorHealth.ALIGNED):
        return  # aligning (or aligned just now): what it uses is not news yet
    glitch = bool(flags & EkfStatus.GPS_GLITCHING)
    if glitch != bool(was_flags & EkfStatus.GPS_GLITCHING):  # Copter::gpsglitch_check's texts
        if glitch:
            self._event(EventKind.GPS_GLITCH, "GPS Glitch or Compass error", Severity.CRITICAL)
        else:
            self._event(EventKind.GPS_GLITCH_CLEARED, "Glitch cleared", Severity.CRITICAL)
    for bit, lost, severity, back in _HEALTH_TEXTS:
        on, was = bool(health & bit), bool(was_health & bit)
        if on and not was:
            self._event(EventKind.ESTIMATOR, lost, severity, float(bit.value))
        elif was and not on:
            self._event(EventKind.ESTIMATOR, back, Severity.INFO, float(bit.value))
    had = bool(was_flags & EkfStatus.POS_HORIZ_ABS)
    if had and not flags & EkfStatus.POS_HORIZ_ABS and health & EstimatorHealth.GNSS_AIDING:
        self._event(EventKind.ESTIMATOR, "EKF3 IMU0 stopped aiding", Severity.WARNING)


def ekf_check(self: Any) -> None:
    """ArduCopter's ekf_check (ekf_check.cpp), at 10 Hz: while armed with FS_EKF_THRESH > 0,
    a check is bad when the variances are over the threshold (`ekf_variance_bad`) or the
    estimate has no horizontal position; 10 bad checks in a row start the EKF failsafe
    ("EKF variance"), good checks count down and at zero clear it."""
    ap = self.ap
    if not self.armed or ap.fs_ekf_thresh <= 0.0:
        self._ekf_fail_count = 0
        failsafe_ekf_off(self)
        return
    est = self.estimator
    report = est.status_report()
    bad = ekf_variance_bad(report, ap.fs_ekf_thresh) or not report.flags & _NAVIGATING
    if bad:
        if not self._fs[Failsafe.EKF]:
            self._ekf_fail_count += 1
            if self._ekf_fail_count >= EKF_CHECK_ITERATIONS:
                self._ekf_fail_count = EKF_CHECK_ITERATIONS
                failsafe_ekf_event(self)
    elif self._ekf_fail_count > 0:
        self._ekf_fail_count -= 1
        if self._fs[Failsafe.EKF] and self._ekf_fail_count == 0:
            failsafe_ekf_off(self)


def failsafe_ekf_event(self: Any) -> None:
    """The EKF failsafe (Copter::failsafe_ekf_event): said once; in a mode that needs a position
    (or with FS_EKF_ACTION 3 in any), LAND without the position estimate (level, descending on
    the height estimate) or, while the estimate dead-reckons a relative position on the drag
    fusion, holding that; or ALT_HOLD with FS_EKF_ACTION 2 (LAND when the pilot input is lost);
    already landing: the landing stops using the absolute position."""
    self._fs[Failsafe.EKF] = True
    self._event(EventKind.FAILSAFE_EKF, "EKF variance", Severity.CRITICAL)
    if not (self.armed and not self.plant.landed):
        return
    if self.mode is FlightMode.LAND or (
        self.mode is FlightMode.RTL and self._rtl_phase is RtlPhase.LAND
    ):
        self._land_gps = self._land_gps and flightmodes.dead_reckoned_position_ok(self)
        return
    action = self.ap.fs_ekf_action
    if self.mode not in _NEEDS_POSITION and action != 3:
        return
    if action == 2 and not self._fs[Failsafe.INPUT] and self.mode is not FlightMode.ALT_HOLD:
        self.mode = FlightMode.ALT_HOLD
        flightmodes.enter_mode(self, FlightMode.ALT_HOLD)
        self._event(EventKind.MODE, "Mode ALT_HOLD (EKF failsafe)", Severity.WARNING, 2.0)
        return
    failsafe_action(self, 3, "EKF")
    self._land_gps = flightmodes.dead_reckoned_position_ok(self)


def failsafe_ekf_off(self: Any) -> None:
    if self._fs[Failsafe.EKF]:
        self._fs[Failsafe.EKF] = False
        self._event(EventKind.FAILSAFE_EKF_CLEARED, "EKF failsafe cleared", Severity.INFO)


def init_state(self: Any) -> None:
    """No failsafe on, no ground station heard, no thrust deficit, the estimator's checks at
    rest."""
    self._fs = dict.fromkeys(Failsafe, False)  # in Failsafe's order (the digest's)
    self._ekf_fail_count = 0  # ekf_check's count of bad checks in a row
    self._ekf_next_us = 0  # when ekf_check runs next
    self._est_health_seen = EstimatorHealth(0)  # the estimator's bits as last said
    self._est_flags_seen = EkfStatus(0)
    self._gcs_last_us = None
    self._deficit = False  # a thrust-deficit episode is on (said once, until it ends)
    self._batt_quiet_ap = None  # the parameters `_batt_quiet_below` was computed for
    self._batt_quiet_below = -math.inf
