"""The cascade: position (50 Hz) -> velocity -> attitude -> body rate (250 Hz) -> allocator.

What each loop does (ArduCopter's structure, on the true state):
- Horizontal (50 Hz): a shaped reference (speed WPNAV_SPEED / LOIT_SPEED, acceleration
  WPNAV_ACCEL) moves towards a position target or at a velocity; velocity target = reference
  velocity + PSC_POSXY_P x position error; acceleration = reference acceleration + PID of the
  velocity error (PSC_VELXY_*); acceleration -> lean angles about the current heading, limited
  to ANGLE_MAX.
- Vertical: a shaped altitude reference (PILOT_SPEED_UP/DN, PSC_ACCZ_MAX) at 50 Hz; climb rate
  target = reference rate + PSC_POSZ_P x altitude error; the vertical acceleration PID
  (PSC_VELZ_*) at 250 Hz; collective = hover thrust (MOT_THST_HOVER x the airframe's maximum
  total thrust: gravity feed-forward) x (1 + a_up / g) / cos(tilt) (tilt compensation).
- Attitude (250 Hz): each Euler angle target is shaped (ATC_INPUT_TC, ATC_ACCEL_*_MAX); Euler
  rate demand = shaped rate + ATC_ANG_*_P x angle error, turned into body rates with the ZYX
  kinematics; shaped acceleration is fed forward.
- Body rate (250 Hz): angular acceleration = feed-forward + PID of the rate error (derivative
  on measurement, ATC_RAT_*), times the autopilot's inertia = moment demand (N m).
- Allocator (`allocator.py`): wrench -> 12 speeds, yaw gives way first.
Integrators stop while the allocator saturates their axis, and are clamped (IMAX).
"""

from __future__ import annotations

import enum
import math

from sitl.autopilot.allocator import Allocator
from sitl.autopilot.pid import Pid
from sitl.autopilot.shaping import Reference1, Reference2
from sitl.autopilot.truth import Truth
from sitl.params import AutopilotParams, Params

DEG = math.pi / 180.0
#: the largest heading error the attitude loop acts on (rad); the yaw reference is dragged along
#: beyond it
YAW_ERR_MAX = 45.0 * DEG

#: The paper's Table 1 (p. 11), used as the angle loop of the cascade (see docs/autopilot.md):
#: rate demand (rad/s) = Kp e + Ki integral(e) dt - Kd d(angle)/dt, e in rad.
PAPER_TABLE1: dict[str, tuple[float, float, float]] = {
    "roll": (1.0, 0.0001, 0.001),
    "pitch": (1.0, 0.0001, 0.001),
    "yaw": (0.99, 0.001, 0.01),
}


class XyMode(enum.Enum):
    ANGLE = "angle"  # roll/pitch targets given directly (pilot, or the horizontal loop open)
    POSITION = "position"  # position target and/or velocity feed-forward


class ZMode(enum.Enum):
    THROTTLE = "throttle"  # collective fraction given directly
    CLIMB = "climb"  # climb rate given (the reference integrates it)
    ALTITUDE = "altitude"  # altitude target


class YawMode(enum.Enum):
    ANGLE = "angle"
    RATE = "rate"


_MODE_CODE: dict[enum.Enum, float] = {
    XyMode.ANGLE: 0.0,
    XyMode.POSITION: 1.0,
    ZMode.THROTTLE: 0.0,
    ZMode.CLIMB: 1.0,
    ZMode.ALTITUDE: 2.0,
    YawMode.ANGLE: 0.0,
    YawMode.RATE: 1.0,
}


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Cascade:
    """All the loops between a setpoint and the 12 speed commands."""

    def __init__(self, params: Params, ap: AutopilotParams) -> None:
        self.params = params
        self.dt = 1.0 / params.rates.autopilot_hz
        self.dt_pos = 1.0 / params.rates.position_hz
        self.g = params.environment.gravity_m_s2
        self.ixx, self.iyy, self.izz = (
            params.inertia.ixx_kg_m2,
            params.inertia.iyy_kg_m2,
            params.inertia.izz_kg_m2,
        )
        self.alloc = Allocator(params, ap.mot_spin_min, ap.mot_spin_max)
        self.t_max_nominal = self.alloc.t_total_max
        # setpoints (the mode logic writes these)
        self.xy_mode = XyMode.ANGLE
        self.z_mode = ZMode.THROTTLE
        self.yaw_mode = YawMode.RATE
        self.roll_cmd = 0.0  # rad
        self.pitch_cmd = 0.0
        self.yaw_cmd = 0.0  # rad (ANGLE)
        self.yaw_rate_cmd = 0.0  # rad/s (RATE)
        self.throttle_cmd = 0.0  # 0..1 of the maximum total thrust (THROTTLE)
        self.climb_cmd = 0.0  # m/s up (CLIMB)
        self.alt_cmd = 0.0  # m up (ALTITUDE)
        self.pos_target: tuple[float, float] | None = None  # north, east (POSITION)
        self.vel_ff = (0.0, 0.0)  # north, east m/s (POSITION)
        self.xy_speed = ap.wpnav_speed
        # internal state
        self.ref_xy = Reference2(ap.psc_posxy_p, ap.wpnav_accel, ap.wpnav_speed)
        self.ref_z = Reference1(
            ap.psc_posz_p, ap.psc_accz_max, ap.pilot_speed_up, ap.pilot_speed_dn
        )
        self.ref_roll = Reference1(1.0, 1.0)
        self.ref_pitch = Reference1(1.0, 1.0)
        self.ref_yaw = Reference1(1.0, 1.0)
        self.pid_vn = Pid(0, 0, 0, 0)
        self.pid_ve = Pid(0, 0, 0, 0)
        self.pid_vz = Pid(0, 0, 0, 0)
        self.pid_p = Pid(0, 0, 0, 0)
        self.pid_q = Pid(0, 0, 0, 0)
        self.pid_r = Pid(0, 0, 0, 0)
        self.ang_i = [0.0, 0.0, 0.0]  # paper gain set: angle-loop integrators
        self.vz_target = 0.0
        self.accel_ne = (0.0, 0.0)
        self.lean = (0.0, 0.0)  # roll, pitch targets from the horizontal loop
        self.thrust_n = 0.0
        self.moments = (0.0, 0.0, 0.0)
        self.cmd = [0.0] * 12
        self.paper = False
        self.configure(ap)

    # --- configuration -------------------------------------------------------------------

    def configure(self, ap: AutopilotParams) -> None:
        """(Re)read every gain and limit; keeps the loops' state."""
        self.ap = ap
        self.paper = ap.gain_set == "paper"
        self.hover_n = ap.mot_thst_hover * self.t_max_nominal
        self.alloc.set_limits(ap.mot_spin_min, ap.mot_spin_max)
        inv_tc = 1.0 / ap.atc_input_tc
        rate_max = ap.atc_rate_rp_max * DEG
        for ref, acc, vmax in (
            (self.ref_roll, ap.atc_accel_r_max, rate_max),
            (self.ref_pitch, ap.atc_accel_p_max, rate_max),
            (self.ref_yaw, ap.atc_accel_y_max, ap.pilot_y_rate * DEG * 2.0),
        ):
            ref.p, ref.accel, ref.vmax_up, ref.vmax_dn = inv_tc, acc * DEG, vmax, vmax
        self.ref_yaw.p = min(inv_tc, ap.atc_ang_yaw_p)
        self.ref_xy.p, self.ref_xy.accel, self.ref_xy.speed = (
            ap.psc_posxy_p,
            ap.wpnav_accel,
            self.xy_speed,
        )
        self.ref_z.p, self.ref_z.accel = ap.psc_posz_p, ap.psc_accz_max
        self.ref_z.vmax_up, self.ref_z.vmax_dn = ap.pilot_speed_up, ap.pilot_speed_dn
        amax = self.g * math.tan(ap.angle_max * DEG)
        for pid in (self.pid_vn, self.pid_ve):
            pid.kp, pid.ki, pid.kd, pid.imax, pid.out_max = (
                ap.psc_velxy_p,
                ap.psc_velxy_i,
                ap.psc_velxy_d,
                ap.psc_velxy_imax,
                amax,
            )
        v = self.pid_vz
        v.kp, v.ki, v.kd, v.imax, v.out_max = (
            ap.psc_velz_p,
            ap.psc_velz_i,
            0.0,
            ap.psc_velz_imax,
            self.g * 0.9,
        )
        for pid, (kp, ki, kd, imax) in (
            (
                self.pid_p,
                (ap.atc_rat_rll_p, ap.atc_rat_rll_i, ap.atc_rat_rll_d, ap.atc_rat_rll_imax),
            ),
            (
                self.pid_q,
                (ap.atc_rat_pit_p, ap.atc_rat_pit_i, ap.atc_rat_pit_d, ap.atc_rat_pit_imax),
            ),
            (
                self.pid_r,
                (ap.atc_rat_yaw_p, ap.atc_rat_yaw_i, ap.atc_rat_yaw_d, ap.atc_rat_yaw_imax),
            ),
        ):
            pid.kp, pid.ki, pid.kd, pid.imax = kp, ki, kd, imax

    def set_xy_speed(self, speed_m_s: float) -> None:
        self.xy_speed = speed_m_s
        self.ref_xy.speed = speed_m_s

    # --- resets ----------------------------------------------------------------------------

    def reset_to(self, t: Truth) -> None:
        """Start every reference at the current state (on arming, mode changes, at the ground)."""
        self.ref_xy.reset(t.n, t.e)
        self.ref_z.reset(-t.d)
        self.ref_roll.reset(t.roll)
        self.ref_pitch.reset(t.pitch)
        self.ref_yaw.reset(t.yaw)
        self.reset_integrators()
        self.pos_target = (t.n, t.e)
        self.alt_cmd = -t.d
        self.yaw_cmd = t.yaw
        self.lean = (0.0, 0.0)

    def reset_integrators(self) -> None:
        for pid in (self.pid_vn, self.pid_ve, self.pid_vz, self.pid_p, self.pid_q, self.pid_r):
            pid.reset()
        self.ang_i = [0.0, 0.0, 0.0]

    def reset_xy(self, t: Truth) -> None:
        """Restart the horizontal reference at the vehicle. The velocity integrators (the wind
        they have learned) are kept while the horizontal loop has been running."""
        self.ref_xy.reset(t.n, t.e, t.vn, t.ve)
        if self.xy_mode is not XyMode.POSITION:
            self.pid_vn.reset()
            self.pid_ve.reset()

    def reset_z(self, t: Truth) -> None:
        self.ref_z.reset(-t.d, -t.vd)

    # --- loops -----------------------------------------------------------------------------

    def update_position(self, t: Truth) -> None:
        """The 50 Hz part: horizontal position/velocity and the altitude reference."""
        dt = self.dt_pos
        ap = self.ap
        if self.xy_mode is XyMode.POSITION:
            r = self.ref_xy
            tgt = self.pos_target
            r.update(
                tgt[0] if tgt else None, tgt[1] if tgt else None, dt, self.vel_ff[0], self.vel_ff[1]
            )
            kp = ap.psc_posxy_p
            vtn = r.vn + kp * (r.n - t.n)
            vte = r.ve + kp * (r.e - t.e)
            amax = self.g * math.tan(ap.angle_max * DEG)
            sat = math.hypot(*self.accel_ne) >= amax * 0.999
            an = self.pid_vn.update(vtn, t.vn, dt, r.an, sat, sat)
            ae = self.pid_ve.update(vte, t.ve, dt, r.ae, sat, sat)
            a = math.hypot(an, ae)
            if a > amax:
                an *= amax / a
                ae *= amax / a
            self.accel_ne = (an, ae)
            cy, sy = math.cos(t.yaw), math.sin(t.yaw)
            af = an * cy + ae * sy
            ar = -an * sy + ae * cy
            pitch = -math.atan2(af, self.g)
            roll = math.atan2(ar * math.cos(pitch), self.g)
            self.lean = (roll, pitch)
        if self.z_mode is ZMode.ALTITUDE:
            self.ref_z.update(self.alt_cmd, dt)
        elif self.z_mode is ZMode.CLIMB:
            self.ref_z.update(self.ref_z.x, dt, self.climb_cmd)
        if self.z_mode is not ZMode.THROTTLE:
            rz = self.ref_z
            vz = rz.v + ap.psc_posz_p * (rz.x - (-t.d))
            self.vz_target = max(-ap.pilot_speed_dn * 1.5, min(ap.pilot_speed_up * 1.5, vz))

    def update_attitude(self, t: Truth) -> list[float]:
        """The 250 Hz part: vertical velocity, attitude, rates, allocation -> the 12 commands."""
        dt = self.dt
        ap = self.ap
        alloc = self.alloc
        # collective
        cos_tilt = t.cos_tilt if t.cos_tilt > 0.5 else 0.5
        if self.z_mode is ZMode.THROTTLE:
            thrust = self.throttle_cmd * self.t_max_nominal / cos_tilt
            self.pid_vz.reset()
        else:
            a_up = self.pid_vz.update(
                self.vz_target, -t.vd, dt, self.ref_z.a, alloc.sat_hi, alloc.sat_lo
            )
            thrust = self.hover_n * (1.0 + a_up / self.g) / cos_tilt
        self.thrust_n = thrust
        # attitude targets
        if self.xy_mode is XyMode.POSITION:
            roll_t, pitch_t = self.lean
        else:
            roll_t, pitch_t = self.roll_cmd, self.pitch_cmd
        rr, rp, ry = self.ref_roll, self.ref_pitch, self.ref_yaw
        rr.update(roll_t, dt)
        rp.update(pitch_t, dt)
        if self.yaw_mode is YawMode.ANGLE:
            ry.update(ry.x + wrap_pi(self.yaw_cmd - ry.x), dt)
        else:
            ry.update(ry.x, dt, self.yaw_rate_cmd)
        e_r = rr.x - t.roll
        e_p = rp.x - t.pitch
        e_y = wrap_pi(ry.x - t.yaw)
        # the heading error is held within YAW_ERR_MAX by dragging the reference along (as
        # ArduCopter limits its yaw error): when the rotors cannot hold the heading (a yaw
        # balance given up) the error would otherwise grow past 180 deg, flip sign and ask for
        # yaw moment with the spin instead of against it
        if e_y > YAW_ERR_MAX:
            ry.x -= e_y - YAW_ERR_MAX
            e_y = YAW_ERR_MAX
        elif e_y < -YAW_ERR_MAX:
            ry.x -= e_y + YAW_ERR_MAX
            e_y = -YAW_ERR_MAX
        if self.paper:
            i = self.ang_i
            kr, kp_, ky = PAPER_TABLE1["roll"], PAPER_TABLE1["pitch"], PAPER_TABLE1["yaw"]
            i[0] += e_r * dt
            i[1] += e_p * dt
            i[2] += e_y * dt
            sr, cr = math.sin(t.roll), math.cos(t.roll)
            st, ct = math.sin(t.pitch), math.cos(t.pitch)
            # Euler rates of the vehicle, for the derivative term on measurement
            dr_m = t.p + (t.q * sr + t.r * cr) * st / ct
            dp_m = t.q * cr - t.r * sr
            dy_m = (t.q * sr + t.r * cr) / ct
            der = rr.v + kr[0] * e_r + kr[1] * i[0] - kr[2] * dr_m
            dep = rp.v + kp_[0] * e_p + kp_[1] * i[1] - kp_[2] * dp_m
            dey = ry.v + ky[0] * e_y + ky[1] * i[2] - ky[2] * dy_m
        else:
            der = rr.v + ap.atc_ang_rll_p * e_r
            dep = rp.v + ap.atc_ang_pit_p * e_p
            dey = ry.v + ap.atc_ang_yaw_p * e_y
        sr, cr = math.sin(t.roll), math.cos(t.roll)
        st, ct = math.sin(t.pitch), math.cos(t.pitch)
        p_d = der - st * dey
        q_d = cr * dep + sr * ct * dey
        r_d = -sr * dep + cr * ct * dey
        pa = rr.a - st * ry.a
        qa = cr * rp.a + sr * ct * ry.a
        ra = -sr * rp.a + cr * ct * ry.a
        sat_rp, sat_y = alloc.sat_rp, alloc.sat_yaw
        ap_ = self.pid_p.update(p_d, t.p, dt, pa, sat_rp, sat_rp)
        aq = self.pid_q.update(q_d, t.q, dt, qa, sat_rp, sat_rp)
        ar = self.pid_r.update(r_d, t.r, dt, ra, sat_y, sat_y)
        mx, my, mz = self.ixx * ap_, self.iyy * aq, self.izz * ar
        self.moments = (mx, my, mz)
        alloc.allocate(thrust, mx, my, mz, self.cmd)
        return self.cmd

    def idle(self, spin: float) -> list[float]:
        """Every live rotor at `spin` x maximum speed (armed on the ground), failed ones at 0."""
        w = spin * self.params.rotor.max_speed_rad_s
        f = self.alloc.failed
        for i in range(12):
            self.cmd[i] = 0.0 if i in f else w
        return self.cmd

    def stop(self) -> list[float]:
        for i in range(12):
            self.cmd[i] = 0.0
        return self.cmd

    def telemetry_targets(
        self,
    ) -> tuple[tuple[float, float, float] | None, tuple[float, float, float]]:
        """(the position controller's target (north, east, down; None while the horizontal loop
        is off), the shaped roll, pitch and yaw targets)."""
        target = None
        if self.xy_mode is XyMode.POSITION:
            tn, te = (
                self.pos_target if self.pos_target is not None else (self.ref_xy.n, self.ref_xy.e)
            )
            target = (tn, te, -(self.alt_cmd if self.z_mode is ZMode.ALTITUDE else self.ref_z.x))
        return target, (self.ref_roll.x, self.ref_pitch.x, self.ref_yaw.x)

    def state(self) -> tuple[float, ...]:
        """Every float of the loops' state (for the state digest)."""
        out: list[float] = []
        for r in (self.ref_z, self.ref_roll, self.ref_pitch, self.ref_yaw):
            out += (r.x, r.v, r.a)
        x = self.ref_xy
        out += (x.n, x.e, x.vn, x.ve, x.an, x.ae)
        for pid in (self.pid_vn, self.pid_ve, self.pid_vz, self.pid_p, self.pid_q, self.pid_r):
            out += (pid.integ, pid.last_meas, float(pid.primed))
        out += self.ang_i
        out += (self.vz_target, *self.accel_ne, *self.lean, self.thrust_n, *self.moments, *self.cmd)
        out += (
            self.roll_cmd,
            self.pitch_cmd,
            self.yaw_cmd,
            self.yaw_rate_cmd,
            self.throttle_cmd,
            self.climb_cmd,
            self.alt_cmd,
            *(self.pos_target or (math.nan, math.nan)),
            *self.vel_ff,
            self.xy_speed,
            self.ref_xy.speed,
            self.ref_z.vmax_up,
            self.ref_z.vmax_dn,
            _MODE_CODE[self.xy_mode],
            _MODE_CODE[self.z_mode],
            _MODE_CODE[self.yaw_mode],
        )
        return tuple(out)
