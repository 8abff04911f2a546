"""The flight modes: switching mode, the GUIDED commands (takeoff, position / velocity and attitude
targets, home), missions (upload, an item's start), the pilot's input and sticks, and each mode's
setpoints for the cascade at an autopilot tick (`run_mode`) with the navigation primitives the
mission executor and RTL use (`goto`, `arrived`, `land_update`, `rtl_update`).

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle.
"""

from __future__ import annotations

import math
from typing import Any

from sitl.autopilot import kernel as ap_kernel
from sitl.autopilot.control import DEG, XyMode, YawMode, ZMode
from sitl.autopilot.estimator_layout import EkfStatus, EkfType
from sitl.autopilot.events import EventKind, Failsafe, RtlPhase
from sitl.autopilot.pilot import shape_stick, throttle_to_climb, throttle_to_thrust
from sitl.autopilot.truth import Truth
from sitl.inputs import (
    ACCEPTED,
    AttitudeTarget,
    CommandResult,
    FlightMode,
    GuidedTarget,
    MissionCommand,
    PilotInput,
    Result,
    SetHome,
    UploadMission,
)
from sitl.rotations import heading_to_ned, quat_to_euler, wrap_pi

_NO_X, _NO_COV = ap_kernel.NO_ARR, ap_kernel.NO_COV  # the arrays of a call that reads none

#: the modes the pilot flies (the sticks set the cascade's targets)
MANUAL = (FlightMode.STABILIZE, FlightMode.ALT_HOLD, FlightMode.LOITER)


# --- modes -----------------------------------------------------------------------------


def set_mode(self: Any, mode: FlightMode, start: int | None = None) -> CommandResult:
    try:
        mode = FlightMode(mode)
    except ValueError:
        return CommandResult(Result.UNSUPPORTED, f"Mode {mode!r}: unknown")
    flying = self.armed and not self.plant.landed
    if mode in MANUAL and flying:
        if self._fs[Failsafe.INPUT]:
            return CommandResult(Result.DENIED, f"Mode {mode.name}: pilot input lost")
        if self._pilot is None:
            return CommandResult(Result.DENIED, f"Mode {mode.name}: no pilot input")
    if mode is FlightMode.AUTO and not self.mission.items:
        return CommandResult(Result.DENIED, "Mode AUTO: no mission")
    if start is not None:
        self.mission.set_current(start)
    if mode is not self.mode or start is not None:
        self.mode = mode
        enter_mode(self, mode)
        self._event(EventKind.MODE, f"Mode {mode.name}", value=float(mode.value))
    return ACCEPTED


def enter_mode(self: Any, mode: FlightMode) -> None:
    c = self.cascade
    t = self.refresh_truth()
    c.reset_xy(t)
    c.reset_z(t)
    c.pos_target = (t.n, t.e)
    c.vel_ff = (0.0, 0.0)
    c.alt_cmd = -t.d
    c.yaw_cmd = t.yaw
    c.set_xy_speed(self.ap.wpnav_speed)
    if mode not in MANUAL:  # hold here until told otherwise
        c.xy_mode, c.z_mode, c.yaw_mode = XyMode.POSITION, ZMode.ALTITUDE, YawMode.ANGLE
        c.ref_z.vmax_up, c.ref_z.vmax_dn = self.ap.wpnav_speed_up, self.ap.wpnav_speed_dn
    self._takeoff = False
    self._yaw_face_target = False
    self._rtl_phase = RtlPhase.CLIMB
    self._land_phase = False
    self._guided_vel_until_us = 0
    self._guided_att_until_us = 0
    if mode is FlightMode.AUTO and self.armed:
        mission_start_item(self)


# --- GUIDED ----------------------------------------------------------------------------


def takeoff_cmd(self: Any, alt_m: float) -> CommandResult:
    if self.mode not in (FlightMode.GUIDED, FlightMode.AUTO):
        return CommandResult(Result.FAILED, f"Takeoff: not in mode {self.mode.name}")
    if not self.armed:
        return CommandResult(Result.FAILED, "Takeoff: not armed")
    if not self.plant.landed:
        return CommandResult(Result.FAILED, "Takeoff: already flying")
    if not 0.5 <= alt_m <= self.ap.fence_alt_max:
        return CommandResult(Result.FAILED, f"Takeoff: altitude {alt_m:g} m out of range")
    self._start_takeoff(alt_m)
    return ACCEPTED


def start_takeoff(self: Any, alt_m: float) -> None:
    c = self.cascade
    t = self.refresh_truth()
    c.reset_to(t)
    c.xy_mode = XyMode.POSITION
    c.z_mode = ZMode.ALTITUDE
    c.yaw_mode = YawMode.ANGLE
    c.alt_cmd = alt_m - self.home[2]  # up from the origin: home altitude + alt_m
    c.ref_z.vmax_up = self.ap.wpnav_speed_up
    self._takeoff = True


def guided_target(self: Any, g: GuidedTarget) -> CommandResult:
    if self.mode is not FlightMode.GUIDED:
        return CommandResult(Result.DENIED, f"Guided: not in GUIDED ({self.mode.name})")
    if not self.armed:
        return CommandResult(Result.DENIED, "Guided: not armed")
    c = self.cascade
    c.xy_mode = XyMode.POSITION
    self._guided_att_until_us = 0
    if g.pos_ned_m is not None:
        n, e, d = g.pos_ned_m
        if -d > self.ap.fence_alt_max * 2 or math.hypot(n, e) > 1e6:
            return CommandResult(Result.DENIED, "Guided: target out of range")
        c.pos_target = (n, e)
        c.vel_ff = (0.0, 0.0)
        c.z_mode = ZMode.ALTITUDE
        c.alt_cmd = -d
        c.ref_z.vmax_up, c.ref_z.vmax_dn = self.ap.wpnav_speed_up, self.ap.wpnav_speed_dn
        self._guided_vel_until_us = 0
        if self.plant.landed and -d > 0.5:
            self._takeoff = True
    elif g.vel_ned_m_s is not None:
        vn, ve, vd = g.vel_ned_m_s
        if max(abs(vn), abs(ve), abs(vd)) > 50.0:
            return CommandResult(Result.DENIED, "Guided: velocity out of range")
        c.pos_target = None
        c.vel_ff = (vn, ve)
        c.z_mode = ZMode.CLIMB
        c.climb_cmd = -vd
        self._guided_vel = (vn, ve, vd)
        self._guided_vel_until_us = self.time_us + int(self.ap.guid_timeout * 1e6)
    if g.yaw_rad is not None:
        c.yaw_mode = YawMode.ANGLE
        c.yaw_cmd = wrap_pi(g.yaw_rad)
        self._yaw_face_target = False
    elif g.yaw_rate_rad_s is not None:
        c.yaw_mode = YawMode.RATE
        c.yaw_rate_cmd = max(
            -self.ap.pilot_y_rate * DEG, min(self.ap.pilot_y_rate * DEG, g.yaw_rate_rad_s)
        )
        self._yaw_face_target = False
    else:
        c.yaw_mode = YawMode.ANGLE
        self._yaw_face_target = g.pos_ned_m is not None
    return ACCEPTED


def attitude_target(self: Any, a: AttitudeTarget) -> CommandResult:
    if self.mode is not FlightMode.GUIDED:
        return CommandResult(Result.DENIED, f"Guided: not in GUIDED ({self.mode.name})")
    if not self.armed:
        return CommandResult(Result.DENIED, "Guided: not armed")
    if not (
        isinstance(a.thrust, (int, float)) and math.isfinite(a.thrust) and 0.0 <= a.thrust <= 1.0
    ):
        return CommandResult(Result.DENIED, "Guided: thrust expected 0..1")
    c = self.cascade
    if a.q_body_to_ned is not None:
        q = a.q_body_to_ned
        n = math.sqrt(sum(v * v for v in q)) if all(math.isfinite(v) for v in q) else 0.0
        if n < 1e-6:
            return CommandResult(Result.DENIED, "Guided: bad attitude quaternion")
        roll, pitch, yaw = quat_to_euler(tuple(v / n for v in q))  # type: ignore[arg-type]
        lim = self.ap.angle_max * DEG
        c.roll_cmd = max(-lim, min(lim, roll))
        c.pitch_cmd = max(-lim, min(lim, pitch))
        c.yaw_mode = YawMode.ANGLE
        c.yaw_cmd = yaw
    elif a.rates_frd_rad_s is not None:
        if not all(math.isfinite(v) for v in a.rates_frd_rad_s):
            return CommandResult(Result.DENIED, "Guided: rates not finite")
        c.yaw_mode = YawMode.RATE
        c.yaw_rate_cmd = max(-1.0, min(1.0, a.rates_frd_rad_s[2]))
    c.xy_mode = XyMode.ANGLE
    c.z_mode = ZMode.THROTTLE
    c.throttle_cmd = throttle_to_thrust(a.thrust, self.ap.mot_thst_hover)
    self._guided_att_until_us = self.time_us + int(self.ap.guid_timeout * 1e6)
    self._takeoff = self.plant.landed and a.thrust > 0.5
    return ACCEPTED


def set_home(self: Any, cmd: SetHome) -> CommandResult:
    if cmd.pos_ned_m is None:
        t = self.truth
        self.home = (t.n, t.e, 0.0 if self.plant.landed else t.d)
    else:
        if (
            not all(math.isfinite(v) for v in cmd.pos_ned_m)
            or max(abs(v) for v in cmd.pos_ned_m) > 1e6
        ):
            return CommandResult(Result.DENIED, "Home: position out of range")
        self.home = tuple(float(v) for v in cmd.pos_ned_m)  # type: ignore[assignment]
    return ACCEPTED


# --- missions --------------------------------------------------------------------------


def upload(self: Any, cmd: UploadMission) -> CommandResult:
    items = tuple(cmd.items)
    for k, it in enumerate(items, start=1):
        if it.seq != k:
            return CommandResult(Result.DENIED, f"Mission: item {k} has seq {it.seq}")
        if not isinstance(it.command, MissionCommand):
            return CommandResult(
                Result.UNSUPPORTED, f"Mission: item {k} command {it.command!r} unknown"[:50]
            )
        vals = (*it.pos_ned_m, it.param1, it.param2, it.param3, it.param4)
        if len(it.pos_ned_m) != 3 or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in vals
        ):
            return CommandResult(Result.DENIED, f"Mission: item {k} not finite")
        if max(abs(v) for v in it.pos_ned_m) > 1e6:
            return CommandResult(Result.DENIED, f"Mission: item {k} out of range")
    if self.mode is FlightMode.AUTO and self.armed and not self.plant.landed:
        return CommandResult(Result.DENIED, "Mission: cannot replace while flying it")
    self.mission.load(items)
    return ACCEPTED


def mission_start_item(self: Any) -> None:
    it = self.mission.current_item()
    if it is None:
        return
    self._event(EventKind.MISSION_CURRENT, f"Mission: {it.seq} {it.command.name}", value=it.seq)
    self.mission.begin(self, it)


# --- pilot -----------------------------------------------------------------------------


def set_pilot(self: Any, pilot: PilotInput | None) -> None:
    """Pilot input arrived (in effect from this tick until the next call); None: it stopped."""
    if pilot is not None:
        self._pilot = pilot
        self._pilot_seen = True
        self._pilot_stopped_us = None
        self._pilot_last_us = self.time_us
        if self._fs[Failsafe.INPUT]:
            self._fs[Failsafe.INPUT] = False
            self._event(EventKind.FAILSAFE_INPUT_CLEARED, "Pilot input restored")
    elif self._pilot_stopped_us is None and self._pilot is not None:
        self._pilot_stopped_us = self.time_us


def sticks(self: Any) -> tuple[float, float, float, float]:
    """roll, pitch, yaw (shaped, -1..1) and throttle (0..1); released: centred, mid throttle."""
    p = self._pilot
    if p is None:
        return (0.0, 0.0, 0.0, 0.5)
    ap = self.ap
    if self._sticks_for[0] is p and self._sticks_for[1] is ap:
        return self._sticks_now  # the same input and parameters as last tick
    sticks = (
        shape_stick(p.roll, ap.pilot_dz, ap.pilot_expo),
        shape_stick(p.pitch, ap.pilot_dz, ap.pilot_expo),
        shape_stick(p.yaw, ap.pilot_dz, ap.pilot_expo),
        p.throttle,
    )
    self._sticks_for, self._sticks_now = (p, ap), sticks
    return sticks


# --- the modes' setpoints --------------------------------------------------------------


def run_mode(self: Any, now: int, t: Truth) -> None:
    """Write the cascade's setpoints for the current mode."""
    c = self.cascade
    ap = self.ap
    m = self.mode
    if m in MANUAL:
        roll, pitch, yaw, thr = sticks(self)
        c.yaw_mode = YawMode.RATE
        c.yaw_rate_cmd = yaw * ap.pilot_y_rate * DEG
        if m is FlightMode.LOITER:
            c.xy_mode = XyMode.POSITION
            c.pos_target = None
            fwd, right = -pitch * ap.loit_speed, roll * ap.loit_speed
            c.vel_ff = heading_to_ned(fwd, right, t.yaw)
            c.set_xy_speed(ap.loit_speed)
        else:
            c.xy_mode = XyMode.ANGLE
            c.roll_cmd = roll * ap.angle_max * DEG
            c.pitch_cmd = pitch * ap.angle_max * DEG
        if m is FlightMode.STABILIZE:
            c.z_mode = ZMode.THROTTLE
            c.throttle_cmd = throttle_to_thrust(thr, ap.mot_thst_hover)
        else:
            if c.z_mode is not ZMode.CLIMB:
                c.reset_z(t)
            c.z_mode = ZMode.CLIMB
            c.climb_cmd = throttle_to_climb(
                thr, ap.pilot_thr_dz, ap.pilot_speed_up, ap.pilot_speed_dn
            )
        return
    if m is FlightMode.GUIDED:
        if self._guided_vel_until_us and now >= self._guided_vel_until_us:
            c.vel_ff = (0.0, 0.0)  # the velocity target timed out: hold
            c.climb_cmd = 0.0
            self._guided_vel_until_us = 0
        if self._guided_att_until_us and now >= self._guided_att_until_us:
            self._guided_att_until_us = 0
            c.reset_xy(t)
            c.reset_z(t)
            c.xy_mode, c.z_mode, c.yaw_mode = XyMode.POSITION, ZMode.ALTITUDE, YawMode.ANGLE
            c.pos_target, c.alt_cmd, c.yaw_cmd = (t.n, t.e), -t.d, t.yaw
        if c.z_mode is not ZMode.THROTTLE:
            c.xy_mode = XyMode.POSITION
        if self._takeoff and abs(-t.d - c.alt_cmd) < 0.5 and not self.plant.landed:
            self._takeoff = False
        face_target(self, t)
        return
    if m is FlightMode.AUTO:
        if self.mission.update(self, now, t):
            mission_start_item(self)
        face_target(self, t)
        return
    if m is FlightMode.RTL:
        self.rtl_update(t)
        return
    if m is FlightMode.LAND:
        self.land_update(t)


def face_target(self: Any, t: Truth) -> None:
    """When the mode faces its target: the kernel's face_target on the last truth reading (`t`
    is the kernel's own, `self.truth`)."""
    if self._yaw_face_target:
        ap_kernel.STEP(
            self._ap_s, _NO_X, _NO_X, _NO_X, _NO_COV, ap_kernel.OP_FACE_TARGET, False, False
        )


# Navigation primitives (the mission executor and RTL use these) ---------------------


def goto(self: Any, n: float, e: float, alt_m: float, face: bool = True) -> None:
    c = self.cascade
    c.xy_mode, c.z_mode, c.yaw_mode = XyMode.POSITION, ZMode.ALTITUDE, YawMode.ANGLE
    c.pos_target = (n, e)
    c.vel_ff = (0.0, 0.0)
    c.alt_cmd = alt_m
    c.ref_z.vmax_up, c.ref_z.vmax_dn = self.ap.wpnav_speed_up, self.ap.wpnav_speed_dn
    self._yaw_face_target = face
    self._land_phase = False


def arrived(self: Any, n: float, e: float, alt_m: float, radius_m: float) -> bool:
    t = self.truth
    return math.hypot(t.n - n, t.e - e) <= radius_m and abs(-t.d - alt_m) <= max(
        0.5, 0.25 * radius_m
    )


def position_ok(self: Any) -> bool:
    """ArduCopter's position_ok: the loops have a horizontal position to hold (always on the
    SITL truth; on the estimate while it claims one and no EKF failsafe is on)."""
    if self.ap.ahrs_ekf_type == EkfType.SITL:
        return True
    if self._fs[Failsafe.EKF]:
        return False
    flags = self.estimator.status
    return bool(flags & EkfStatus.POS_HORIZ_ABS) and not flags & EkfStatus.CONST_POS_MODE


def dead_reckoned_position_ok(self: Any) -> bool:
    """The estimate has only a relative horizontal position: EKF3 dead-reckoning on drag fusion
    after its GNSS position timed out (POS_HORIZ_REL without POS_HORIZ_ABS, doingWindRelNav;
    ArduCopter's ekf_has_relative_position while dead reckoning). The EKF failsafe's landing
    holds it, as ArduCopter's dead-reckoning failsafe lands with position_ok() on it."""
    if self.ap.ahrs_ekf_type == EkfType.SITL:
        return False
    flags = self.estimator.status
    rel = bool(flags & EkfStatus.POS_HORIZ_REL) and not flags & EkfStatus.POS_HORIZ_ABS
    return rel and not flags & EkfStatus.CONST_POS_MODE


def land_update(self: Any, t: Truth) -> None:
    """Descend at LAND_SPEED_HIGH, then LAND_SPEED below LAND_ALT_LOW, holding position (the
    absolute one, or in the EKF failsafe the dead-reckoned relative one while it lasts); without
    a position estimate (ArduCopter's land without GPS: decided when the descent starts, by the
    EKF failsafe, or when the relative position ends) level, or at the pilot's stick angles, on
    the height estimate alone."""
    c = self.cascade
    ap = self.ap
    if not self._land_phase:
        self._land_phase = True
        self._land_gps = position_ok(self) or dead_reckoned_position_ok(self)
        c.reset_z(t)
        c.xy_mode = XyMode.POSITION
        if c.pos_target is None:
            c.pos_target = (t.n, t.e)
        c.vel_ff = (0.0, 0.0)
        c.yaw_mode = YawMode.ANGLE
        self._yaw_face_target = False
        self._takeoff = False
    elif self._land_gps and self._fs[Failsafe.EKF] and not dead_reckoned_position_ok(self):
        self._land_gps = False  # the drag timed out (below drag_min_height_m): level from here
    if not self._land_gps:
        roll, pitch, _, _ = sticks(self)
        c.xy_mode = XyMode.ANGLE
        c.roll_cmd = roll * ap.angle_max * DEG
        c.pitch_cmd = pitch * ap.angle_max * DEG
    c.z_mode = ZMode.CLIMB
    height = -t.d - (-self.home[2])
    c.climb_cmd = -(ap.land_speed if height < ap.land_alt_low else ap.land_speed_high)
    c.ref_z.vmax_dn = max(ap.land_speed_high, ap.land_speed)


def rtl_update(self: Any, t: Truth) -> None:
    """Climb to RTL_ALT (or stay higher), fly home, land."""
    ap = self.ap
    hn, he, hd = self.home
    if self._rtl_phase is RtlPhase.CLIMB:
        alt = max(ap.rtl_alt + (-hd), -t.d)
        if self.cascade.z_mode is not ZMode.ALTITUDE or self.cascade.alt_cmd != alt:
            self.goto(t.n, t.e, alt, face=False)
            self._rtl_alt = alt
        if abs(-t.d - self._rtl_alt) < 0.5:
            self._rtl_phase = RtlPhase.RETURN
            self.goto(hn, he, self._rtl_alt)
    elif self._rtl_phase is RtlPhase.RETURN:
        if self.arrived(hn, he, self._rtl_alt, ap.wpnav_radius):
            self._rtl_phase = RtlPhase.LAND
    else:
        self.land_update(t)


def init_state(self: Any) -> None:
    """The flight state of a new vehicle: STABILIZE, disarmed, on the ground, no pilot input."""
    self.mode = FlightMode.STABILIZE
    self.armed = False
    # pilot input
    self._pilot = None  # what is in effect
    self._pilot_seen = False
    self._pilot_stopped_us = None  # set_pilot(None) given (and no input since)
    self._pilot_last_us = 0  # when the last input arrived
    self._sticks_for = (None, None)  # (input, parameters) shaped last
    self._sticks_now = (0.0, 0.0, 0.0, 0.5)
    # flight state
    self._takeoff = False  # a takeoff is under way (GUIDED / AUTO)
    self._landed_us = self.time_us  # since when on the ground
    self._touched_down = False  # on the ground after a flight (not just armed there)
    self._guided_vel_until_us = 0
    self._guided_att_until_us = 0
    self._guided_vel = (0.0, 0.0, 0.0)
    self._yaw_face_target = False
    self._rtl_phase = RtlPhase.CLIMB
    self._rtl_alt = 0.0  # m up: the altitude of the return leg
    self._land_phase = False  # AUTO / RTL: descending to land
    self._land_gps = True  # the landing holds its position (False: level, without the estimate's)
