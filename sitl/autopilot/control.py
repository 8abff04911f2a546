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

The loops are computed once, in the compiled kernel (`sitl.autopilot.kernel`); `Cascade` is their
typed interface: its setpoints (`roll_cmd`, `xy_mode`, `pos_target`, ...) and loop outputs are
properties over the kernel's state array `s`, its references and PIDs (`ref_z`, `pid_p`, ...)
views of their blocks, so that the flight modes, the telemetry, the state digest and the
step-response stand read and write the kernel's state by name. The vehicle calls the kernel
(`kernel.STEP`) on `cascade.s` once or twice per autopilot tick; `update_position` /
`update_attitude` run its loops for other users.
"""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.allocator import Allocator
from sitl.autopilot.estimator_view import Estimator, estimator_params
from sitl.autopilot.kernel import XyMode, YawMode, ZMode
from sitl.autopilot.pid import Pid
from sitl.autopilot.shaping import Reference1, Reference2
from sitl.autopilot.truth import Truth
from sitl.autopilot.views import flag, pair, scalar
from sitl.params import AutopilotParams, Params

DEG = math.pi / 180.0
#: the largest heading error the attitude loop acts on (rad); the yaw reference is dragged along
#: beyond it (as ArduCopter limits its yaw error: when the rotors cannot hold the heading the
#: error would otherwise grow past 180 deg, flip sign and ask for yaw moment with the spin)
YAW_ERR_MAX = k._YAW_ERR_MAX

#: The paper's Table 1 (p. 11), used as the angle loop of the cascade (see docs/autopilot.md):
#: rate demand (rad/s) = Kp e + Ki integral(e) dt - Kd d(angle)/dt, e in rad.
PAPER_TABLE1: dict[str, tuple[float, float, float]] = {
    "roll": (1.0, 0.0001, 0.001),
    "pitch": (1.0, 0.0001, 0.001),
    "yaw": (0.99, 0.001, 0.01),
}

_NO_X, _NO_COV = k.NO_ARR, k.NO_COV  # the array arguments of a kernel call that reads none


def _mode(i: int, kind: type[enum.IntEnum]) -> property:
    """A mode attribute (an IntEnum) stored at s[i] as its code."""

    def get(self: Any) -> Any:
        return kind(int(self._s.item(i)))

    def put(self: Any, v: enum.IntEnum) -> None:
        self._s[i] = float(v)

    return property(get, put)


class Cascade:
    """All the loops between a setpoint and the 12 speed commands, over the kernel's state
    array `s`."""

    def __init__(self, params: Params, ap: AutopilotParams) -> None:
        self.params = params
        s = self._s = np.zeros(k.S_SIZE)
        self._targets_out = np.empty(6)  # telemetry_targets' scratch
        self.dt = 1.0 / params.rates.autopilot_hz
        self.dt_pos = 1.0 / params.rates.position_hz
        self.g = params.environment.gravity_m_s2
        self.ixx, self.iyy, self.izz = (
            params.inertia.ixx_kg_m2,
            params.inertia.iyy_kg_m2,
            params.inertia.izz_kg_m2,
        )
        self.alloc = Allocator(params, ap.mot_spin_min, ap.mot_spin_max, s)
        #: the error-state EKF; its arrays (`estimator.est`, `.cov`) are the kernel's est, cov
        self.estimator = Estimator(estimator_params(params), dt_s=self.dt)
        self.t_max_nominal = self.alloc.t_total_max
        # setpoints (the mode logic writes these)
        self.xy_mode = XyMode.ANGLE
        self.z_mode = ZMode.THROTTLE
        self.yaw_mode = YawMode.RATE
        self.pos_target = None
        self.xy_speed = ap.wpnav_speed
        # the loops' blocks
        self.ref_xy = Reference2(ap.psc_posxy_p, ap.wpnav_accel, ap.wpnav_speed, s=s, o=k.S_REF_XY)
        self.ref_z = Reference1(
            ap.psc_posz_p,
            ap.psc_accz_max,
            ap.pilot_speed_up,
            ap.pilot_speed_dn,
            s=s,
            o=k.S_REF_Z,
        )
        self.ref_roll = Reference1(1.0, 1.0, s=s, o=k.S_REF_ROLL)
        self.ref_pitch = Reference1(1.0, 1.0, s=s, o=k.S_REF_PITCH)
        self.ref_yaw = Reference1(1.0, 1.0, s=s, o=k.S_REF_YAW)
        self.pid_vn = Pid(0, 0, 0, 0, s=s, o=k.S_PID_VN)
        self.pid_ve = Pid(0, 0, 0, 0, s=s, o=k.S_PID_VE)
        self.pid_vz = Pid(0, 0, 0, 0, s=s, o=k.S_PID_VZ)
        self.pid_p = Pid(0, 0, 0, 0, s=s, o=k.S_PID_P)
        self.pid_q = Pid(0, 0, 0, 0, s=s, o=k.S_PID_Q)
        self.pid_r = Pid(0, 0, 0, 0, s=s, o=k.S_PID_R)
        for i, axis in enumerate(("roll", "pitch", "yaw")):
            s[k.S_PAPER_K + 3 * i : k.S_PAPER_K + 3 * i + 3] = PAPER_TABLE1[axis]
        self.configure(ap)

    @property
    def s(self) -> np.ndarray:
        """The state array the kernel's functions work on."""
        return self._s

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
        s = self._s
        s[k.S_DT], s[k.S_DT_POS], s[k.S_G] = self.dt, self.dt_pos, self.g
        s[k.S_IXX], s[k.S_IYY], s[k.S_IZZ] = self.ixx, self.iyy, self.izz
        s[k.S_POSXY_P], s[k.S_ANGLE_MAX], s[k.S_POSZ_P] = (
            ap.psc_posxy_p,
            ap.angle_max,
            ap.psc_posz_p,
        )
        s[k.S_PILOT_DN], s[k.S_PILOT_UP] = ap.pilot_speed_dn, ap.pilot_speed_up
        s[k.S_ANG_RLL_P], s[k.S_ANG_PIT_P], s[k.S_ANG_YAW_P] = (
            ap.atc_ang_rll_p,
            ap.atc_ang_pit_p,
            ap.atc_ang_yaw_p,
        )
        s[k.S_FENCE_ALT], s[k.S_FENCE_R] = ap.fence_alt_max, ap.fence_radius
        s[k.S_FENCE_ON], s[k.S_WP_RADIUS] = ap.fence_enable, ap.wpnav_radius
        s[k.S_EKF_TYPE] = ap.ahrs_ekf_type
        s[k.S_FS_EKF_R2] = ap.fs_ekf_thresh * ap.fs_ekf_thresh
        s[k.S_MOTCT] = ap.compass_motct
        self.estimator.set_compass_calibration(
            (ap.compass_ofs_x, ap.compass_ofs_y, ap.compass_ofs_z),
            (ap.compass_mot_x, ap.compass_mot_y, ap.compass_mot_z),
        )
        self.estimator.set_drag_mcoef(ap.ek3_drag_mcoef)

    def set_xy_speed(self, speed_m_s: float) -> None:
        self.xy_speed = speed_m_s
        self.ref_xy.speed = speed_m_s

    # --- resets ----------------------------------------------------------------------------

    def reset_integrators(self) -> None:
        """Zero every integrator (on the ground)."""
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
        """Restart the altitude reference at the vehicle's altitude and climb rate."""
        self.ref_z.reset(-t.d, -t.vd)

    # the setpoints and loop outputs, over `s`
    dt = scalar(k.S_DT)
    dt_pos = scalar(k.S_DT_POS)
    g = scalar(k.S_G)
    ixx = scalar(k.S_IXX)
    iyy = scalar(k.S_IYY)
    izz = scalar(k.S_IZZ)
    roll_cmd = scalar(k.S_ROLL_CMD)
    pitch_cmd = scalar(k.S_PITCH_CMD)
    yaw_cmd = scalar(k.S_YAW_CMD)
    yaw_rate_cmd = scalar(k.S_YAW_RATE_CMD)
    throttle_cmd = scalar(k.S_THROTTLE_CMD)
    climb_cmd = scalar(k.S_CLIMB_CMD)
    alt_cmd = scalar(k.S_ALT_CMD)
    xy_speed = scalar(k.S_XY_SPEED)
    vz_target = scalar(k.S_VZ_TARGET)
    thrust_n = scalar(k.S_THRUST)
    hover_n = scalar(k.S_HOVER_N)
    t_max_nominal = scalar(k.S_T_MAX_NOMINAL)
    paper = flag(k.S_PAPER)
    accel_ne = pair(k.S_ACCEL_NE)
    lean = pair(k.S_LEAN)
    moments = pair(k.S_MOMENTS, 3)
    vel_ff = pair(k.S_VEL_FF)
    xy_mode = _mode(k.S_XY_MODE, XyMode)
    z_mode = _mode(k.S_Z_MODE, ZMode)
    yaw_mode = _mode(k.S_YAW_MODE, YawMode)

    @property
    def pos_target(self) -> tuple[float, float] | None:
        s = self._s
        if s.item(k.S_HAS_POS_T) == 0.0:
            return None
        return (s.item(k.S_POS_T), s.item(k.S_POS_T + 1))

    @pos_target.setter
    def pos_target(self, v: tuple[float, float] | None) -> None:
        s = self._s
        if v is None:
            s[k.S_HAS_POS_T] = 0.0
            s[k.S_POS_T : k.S_POS_T + 2] = 0.0
        else:
            s[k.S_HAS_POS_T] = 1.0
            s[k.S_POS_T], s[k.S_POS_T + 1] = v

    @property
    def ang_i(self) -> list[float]:
        return self._s[k.S_ANG_I : k.S_ANG_I + 3].tolist()  # type: ignore[no-any-return]

    @ang_i.setter
    def ang_i(self, v: list[float]) -> None:
        self._s[k.S_ANG_I : k.S_ANG_I + 3] = v

    @property
    def cmd(self) -> list[float]:
        """The 12 commands of the last update (a copy: set them with `set_cmd`)."""
        return self._s[k.S_CMD : k.S_CMD + k.N].tolist()  # type: ignore[no-any-return]

    @cmd.setter
    def cmd(self, v: list[float]) -> None:
        self._s[k.S_CMD : k.S_CMD + k.N] = v

    def reset_to(self, t: Truth) -> None:
        """Start every reference at the current state (on arming, mode changes, at the ground;
        direct writes: it runs every tick on the ground)."""
        s = self._s
        n, e, up, roll, pitch, yaw = t.n, t.e, -t.d, t.roll, t.pitch, t.yaw
        o = k.S_REF_XY
        s[o + k.R2_N], s[o + k.R2_E] = n, e
        s[o + k.R2_VN : o + k.R2_AE + 1] = 0.0
        for o, x in (
            (k.S_REF_Z, up),
            (k.S_REF_ROLL, roll),
            (k.S_REF_PITCH, pitch),
            (k.S_REF_YAW, yaw),
        ):
            s[o + k.R1_X], s[o + k.R1_V], s[o + k.R1_A] = x, 0.0, 0.0
        for o in (k.S_PID_VN, k.S_PID_VE, k.S_PID_VZ, k.S_PID_P, k.S_PID_Q, k.S_PID_R):
            s[o + k.P_INTEG] = 0.0
            s[o + k.P_PRIMED] = 0.0
        s[k.S_ANG_I : k.S_ANG_I + 3] = 0.0
        s[k.S_HAS_POS_T], s[k.S_POS_T], s[k.S_POS_T + 1] = 1.0, n, e
        s[k.S_ALT_CMD], s[k.S_YAW_CMD] = up, yaw
        s[k.S_LEAN], s[k.S_LEAN + 1] = 0.0, 0.0

    def telemetry_targets(
        self, s: np.ndarray | None = None
    ) -> tuple[tuple[float, float, float] | None, tuple[float, float, float]]:
        """(the position controller's target (north, east, down, m; None while the horizontal
        loop is off), the shaped roll, pitch and yaw targets (rad)), read from the state array
        `s` (default: this cascade's, now); the rule is `kernel.telemetry_targets_into`."""
        out = self._targets_out
        k.telemetry_targets_into(self._s if s is None else s, True, out)
        n, e, d, roll, pitch, yaw = out.tolist()
        return (None if n != n else (n, e, d)), (roll, pitch, yaw)

    #: the floats at the start of the state array that `telemetry_rows` reads
    TELEMETRY_FLOATS = k.S_YAW_MODE + 1

    def telemetry_rows(self, rows: np.ndarray, armed: np.ndarray) -> tuple[Any, Any, Any]:
        """`telemetry_targets` and the motor commands of many samples at once (the recorder's
        /autopilot records): `rows` holds the first TELEMETRY_FLOATS floats of the state
        array, one sample a row; `armed` says for each whether the vehicle was armed. Returns
        (position targets, NaN where none or disarmed; attitude targets; the 12 commands), each
        one row a sample, by the same compiled rule (`kernel.telemetry_rows_into`)."""
        picked = np.empty((rows.shape[0], 6))
        k.telemetry_rows_into(rows, np.ascontiguousarray(armed, dtype=np.bool_), picked)
        return picked[:, :3], picked[:, 3:], rows[:, k.S_CMD : k.S_CMD + k.N]

    def state(self) -> tuple[float, ...]:
        """Every float of the loops' state (for the state digest), read from the array at once."""
        v = self._s[: k.S_YAW_MODE + 1].tolist()  # the loops and setpoints come first
        out: list[float] = []
        for o in (k.S_REF_Z, k.S_REF_ROLL, k.S_REF_PITCH, k.S_REF_YAW):
            out += v[o : o + 3]  # x, v, a
        out += v[k.S_REF_XY : k.S_REF_XY + 6]  # n, e, vn, ve, an, ae
        for o in (k.S_PID_VN, k.S_PID_VE, k.S_PID_VZ, k.S_PID_P, k.S_PID_Q, k.S_PID_R):
            out += (v[o + k.P_INTEG], v[o + k.P_LAST], v[o + k.P_PRIMED])
        out += v[k.S_ANG_I : k.S_CMD + k.N]  # ang_i, vz_target, accel, lean, thrust, moments, cmd
        out += v[k.S_ROLL_CMD : k.S_ALT_CMD + 1]
        out += v[k.S_POS_T : k.S_POS_T + 2] if v[k.S_HAS_POS_T] != 0.0 else (math.nan, math.nan)
        out += v[k.S_VEL_FF : k.S_VEL_FF + 2]
        out += (
            v[k.S_XY_SPEED],
            v[k.S_REF_XY + k.R2_SPEED],
            v[k.S_REF_Z + k.R1_VUP],
            v[k.S_REF_Z + k.R1_VDN],
            v[k.S_XY_MODE],
            v[k.S_Z_MODE],
            v[k.S_YAW_MODE],
        )
        return tuple(out)

    def set_cmd(self, cmd: list[float]) -> None:
        self._s[k.S_CMD : k.S_CMD + k.N] = cmd

    # --- loops -------------------------------------------------------------------------------

    def _load_truth(self, t: Truth) -> None:
        if t._s is not self._s:  # another cascade's reading
            self._s[k.S_TRUTH : k.S_TRUTH + Truth.SIZE] = t.values()

    def update_position(self, t: Truth) -> None:
        """The 50 Hz part (kernel.position_loop) on the reading `t`."""
        self._load_truth(t)
        k.STEP(self._s, _NO_X, _NO_X, _NO_X, _NO_COV, k.OP_POSITION, False, False)

    def update_attitude(self, t: Truth) -> list[float]:
        """The 250 Hz part (kernel.attitude_loop, the allocator) on the reading `t`: the 12
        commands (rad/s)."""
        self._load_truth(t)
        k.STEP(self._s, _NO_X, _NO_X, _NO_X, _NO_COV, k.OP_POST, False, False)
        return self._s[k.S_CMD : k.S_CMD + k.N].tolist()  # type: ignore[no-any-return]

    def idle(self, spin: float) -> list[float]:
        """Every live rotor at `spin` x maximum speed (armed on the ground), failed ones at 0."""
        w = spin * self.params.rotor.max_speed_rad_s
        f = self.alloc.failed
        cmd = [0.0 if i in f else w for i in range(k.N)]
        self._s[k.S_CMD : k.S_CMD + k.N] = cmd
        return cmd

    def stop(self) -> list[float]:
        self._s[k.S_CMD : k.S_CMD + k.N] = 0.0
        return [0.0] * k.N


__all__ = ["DEG", "PAPER_TABLE1", "YAW_ERR_MAX", "Cascade", "XyMode", "YawMode", "ZMode"]
