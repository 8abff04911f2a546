"""The compiled autopilot behind the reference's interface.

`CompiledCascade` is a `Cascade` whose state lives in the float64 array of `kernel.py` (`s`):
its setpoints (`roll_cmd`, `xy_mode`, `pos_target`, ...) are properties over that array and its
references and PIDs (`ref_z`, `pid_p`, ...) are views with the fields of `Reference1`,
`Reference2` and `Pid`, so the flight modes, the telemetry, the state digest and the step-response
stand read and write it exactly as they do the Python objects. `TruthView` and
`CompiledMonitor` do the same for the truth reading and the motor monitor. The vehicle calls the
compiled function (`kernel.STEP`) on `cascade.s` once or twice per autopilot tick;
`update_position` / `update_attitude` stay callable for other users.

The vehicle uses it whenever numba imports; `Vehicle(autopilot="python")` (or the environment
variable DODECA_AUTOPILOT=python) forces the reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.allocator import Allocator
from sitl.autopilot.control import _MODE_CODE, PAPER_TABLE1, Cascade, XyMode, YawMode, ZMode
from sitl.autopilot.pid import Pid
from sitl.autopilot.shaping import Reference1, Reference2
from sitl.autopilot.truth import Truth
from sitl.params import AutopilotParams, Params

_NO_X = np.zeros(1)  # the plant-state argument of a compiled call that does not read it
_XY = {0.0: XyMode.ANGLE, 1.0: XyMode.POSITION}
_Z = {0.0: ZMode.THROTTLE, 1.0: ZMode.CLIMB, 2.0: ZMode.ALTITUDE}
_YAW = {0.0: YawMode.ANGLE, 1.0: YawMode.RATE}


def _scalar(i: int, doc: str = "") -> property:
    def get(self: Any) -> float:
        return self._s.item(i)  # type: ignore[no-any-return]

    def put(self: Any, v: float) -> None:
        self._s[i] = v

    return property(get, put, doc=doc)


def _flag(i: int) -> property:
    def get(self: Any) -> bool:
        return self._s.item(i) != 0.0  # type: ignore[no-any-return]

    def put(self: Any, v: bool) -> None:
        self._s[i] = 1.0 if v else 0.0

    return property(get, put)


def _pair(i: int, n: int = 2) -> property:
    def get(self: Any) -> tuple[float, ...]:
        return tuple(self._s[i : i + n].tolist())

    def put(self: Any, v: tuple[float, ...]) -> None:
        self._s[i : i + n] = v

    return property(get, put)


def _mode(i: int, names: dict[float, Any]) -> property:
    def get(self: Any) -> Any:
        return names[self._s.item(i)]

    def put(self: Any, v: Any) -> None:
        self._s[i] = _MODE_CODE[v]

    return property(get, put)


def _field(off: int) -> property:
    def get(self: Any) -> float:
        return self._s.item(self._o + off)  # type: ignore[no-any-return]

    def put(self: Any, v: float) -> None:
        self._s[self._o + off] = v

    return property(get, put)


def _bool_field(off: int) -> property:
    def get(self: Any) -> bool:
        return self._s.item(self._o + off) != 0.0  # type: ignore[no-any-return]

    def put(self: Any, v: bool) -> None:
        self._s[self._o + off] = 1.0 if v else 0.0

    return property(get, put)


class _View:
    """Fields of one block of `s` at offset `_o`."""

    FIELDS: tuple[str, ...] = ()

    def __init__(self, s: np.ndarray, o: int) -> None:
        self._s = s
        self._o = o

    def copy_from(self, obj: Any) -> None:
        for name in self.FIELDS:
            setattr(self, name, getattr(obj, name))


class Reference1View(_View):
    """shaping.Reference1 over `s`."""

    FIELDS = ("x", "v", "a", "p", "accel", "vmax_up", "vmax_dn")
    x = _field(k.R1_X)
    v = _field(k.R1_V)
    a = _field(k.R1_A)
    p = _field(k.R1_P)
    accel = _field(k.R1_ACCEL)
    vmax_up = _field(k.R1_VUP)
    vmax_dn = _field(k.R1_VDN)
    reset = Reference1.reset
    update = Reference1.update


class Reference2View(_View):
    """shaping.Reference2 over `s`."""

    FIELDS = ("n", "e", "vn", "ve", "an", "ae", "p", "accel", "speed", "jerk", "kv")
    n = _field(k.R2_N)
    e = _field(k.R2_E)
    vn = _field(k.R2_VN)
    ve = _field(k.R2_VE)
    an = _field(k.R2_AN)
    ae = _field(k.R2_AE)
    p = _field(k.R2_P)
    accel = _field(k.R2_ACCEL)
    speed = _field(k.R2_SPEED)
    jerk = _field(k.R2_JERK)
    kv = _field(k.R2_KV)
    reset = Reference2.reset
    update = Reference2.update


class PidView(_View):
    """pid.Pid over `s`."""

    FIELDS = ("kp", "ki", "kd", "imax", "out_max", "integ", "last_meas", "primed")
    kp = _field(k.P_KP)
    ki = _field(k.P_KI)
    kd = _field(k.P_KD)
    imax = _field(k.P_IMAX)
    out_max = _field(k.P_OUT)
    integ = _field(k.P_INTEG)
    last_meas = _field(k.P_LAST)
    primed = _bool_field(k.P_PRIMED)
    reset = Pid.reset
    update = Pid.update


class TruthView(_View):
    """truth.Truth over `s` (what `kernel.ap_pre` read last, or what `read_truth` wrote)."""

    FIELDS = ("n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "p", "q", "r", "cos_tilt")
    n = _field(k.T_N)
    e = _field(k.T_E)
    d = _field(k.T_D)
    vn = _field(k.T_VN)
    ve = _field(k.T_VE)
    vd = _field(k.T_VD)
    roll = _field(k.T_ROLL)
    pitch = _field(k.T_PITCH)
    yaw = _field(k.T_YAW)
    p = _field(k.T_P)
    q = _field(k.T_Q)
    r = _field(k.T_R)
    cos_tilt = _field(k.T_COS)

    def __init__(self, s: np.ndarray) -> None:
        super().__init__(s, k.S_TRUTH)

    def __repr__(self) -> str:
        return f"TruthView({', '.join(f'{n}={getattr(self, n)!r}' for n in self.FIELDS)})"


class LinkedAllocator(Allocator):
    """An Allocator that writes its rows into `s` on every reconfiguration and keeps its
    saturation flags there (the compiled `allocate` sets them)."""

    def __init__(self, params: Params, spin_min: float, spin_max: float, s: np.ndarray) -> None:
        self._s = s
        super().__init__(params, spin_min, spin_max)

    sat_rp = _flag(k.S_SAT_RP)
    sat_yaw = _flag(k.S_SAT_YAW)
    sat_hi = _flag(k.S_SAT_HI)
    sat_lo = _flag(k.S_SAT_LO)
    yaw_scale = _scalar(k.S_YAW_SCALE)
    rp_scale = _scalar(k.S_RP_SCALE)
    thrust_out = _scalar(k.S_THRUST_OUT)

    def set_failed(self, failed: frozenset[int]) -> None:
        super().set_failed(failed)
        s, n = self._s, k.N
        s[k.S_A_U : k.S_A_U + n] = self.pu
        s[k.S_A_L : k.S_A_L + n] = self.pl
        s[k.S_A_M : k.S_A_M + n] = self.pm
        s[k.S_A_N : k.S_A_N + n] = self.pn
        s[k.S_A_TMIN : k.S_A_TMIN + n] = self.t_min
        s[k.S_A_TMAX : k.S_A_TMAX + n] = self.t_max
        s[k.S_A_INVK : k.S_A_INVK + n] = [1.0 / v for v in self.k]
        s[k.S_A_ALIVE : k.S_A_ALIVE + n] = [0.0 if i in self.failed else 1.0 for i in range(n)]
        s[k.S_A_WMIN] = self.w_min
        s[k.S_A_WMAX] = self.w_max


class CompiledMonitor:
    """motors.MotorMonitor over `s` (the compiled `ap_pre` runs the check)."""

    def __init__(self, s: np.ndarray, err_frac: float, hold_s: float) -> None:
        self._s = s
        n = k.N
        for o in (k.S_MON_TIMER, k.S_MON_LAST, k.S_MON_FLAGS, k.S_MON_NEW):
            s[o : o + n] = 0.0
        s[k.S_MON_PRIMED] = 0.0
        self.err_frac, self.hold_s = err_frac, hold_s
        self.failed: set[int] = set()

    err_frac = _scalar(k.S_MON_ERR)
    hold_s = _scalar(k.S_MON_HOLD)
    primed = _flag(k.S_MON_PRIMED)

    @property
    def timer(self) -> list[float]:
        return self._s[k.S_MON_TIMER : k.S_MON_TIMER + k.N].tolist()  # type: ignore[no-any-return]

    @property
    def last_w(self) -> list[float]:
        return self._s[k.S_MON_LAST : k.S_MON_LAST + k.N].tolist()  # type: ignore[no-any-return]

    @property
    def flags(self) -> list[float]:
        return self._s[k.S_MON_FLAGS : k.S_MON_FLAGS + k.N].tolist()  # type: ignore[no-any-return]

    def take_new(self) -> tuple[list[int], list[int]]:
        """(The rotors (0-based) the last check found failed, those it found healthy again), in
        order; records them."""
        s = self._s
        new = [i for i in range(k.N) if s[k.S_MON_NEW + i] > 0.0]
        back = [i for i in range(k.N) if s[k.S_MON_NEW + i] < 0.0]
        s[k.S_MON_NEW : k.S_MON_NEW + k.N] = 0.0
        self.failed.update(new)
        self.failed.difference_update(back)
        return new, back

    def state(self) -> tuple[float, ...]:
        return (*self.timer, *self.last_w, *self.flags)


class CompiledCascade(Cascade):
    """`Cascade` with its state in `self.s` and its loops compiled (`kernel.py`)."""

    compiled = True

    def __init__(self, params: Params, ap: AutopilotParams) -> None:
        self._s = np.zeros(k.S_SIZE)
        self._ready = False
        super().__init__(params, ap)
        s = self._s
        views: tuple[tuple[str, int, Callable[[np.ndarray, int], _View]], ...] = (
            ("ref_z", k.S_REF_Z, Reference1View),
            ("ref_roll", k.S_REF_ROLL, Reference1View),
            ("ref_pitch", k.S_REF_PITCH, Reference1View),
            ("ref_yaw", k.S_REF_YAW, Reference1View),
            ("ref_xy", k.S_REF_XY, Reference2View),
            ("pid_vn", k.S_PID_VN, PidView),
            ("pid_ve", k.S_PID_VE, PidView),
            ("pid_vz", k.S_PID_VZ, PidView),
            ("pid_p", k.S_PID_P, PidView),
            ("pid_q", k.S_PID_Q, PidView),
            ("pid_r", k.S_PID_R, PidView),
        )
        for name, off, cls in views:
            view = cls(s, off)
            view.copy_from(getattr(self, name))
            setattr(self, name, view)
        self.alloc = LinkedAllocator(params, ap.mot_spin_min, ap.mot_spin_max, s)
        for i, axis in enumerate(("roll", "pitch", "yaw")):
            s[k.S_PAPER_K + 3 * i : k.S_PAPER_K + 3 * i + 3] = PAPER_TABLE1[axis]
        self._ready = True
        self.configure(ap)

    @property
    def s(self) -> np.ndarray:
        """The state array the compiled functions work on."""
        return self._s

    def configure(self, ap: AutopilotParams) -> None:
        super().configure(ap)
        if not self._ready:
            return
        s = self._s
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

    # the setpoints and loop outputs, over `s`
    dt = _scalar(k.S_DT)
    dt_pos = _scalar(k.S_DT_POS)
    g = _scalar(k.S_G)
    ixx = _scalar(k.S_IXX)
    iyy = _scalar(k.S_IYY)
    izz = _scalar(k.S_IZZ)
    roll_cmd = _scalar(k.S_ROLL_CMD)
    pitch_cmd = _scalar(k.S_PITCH_CMD)
    yaw_cmd = _scalar(k.S_YAW_CMD)
    yaw_rate_cmd = _scalar(k.S_YAW_RATE_CMD)
    throttle_cmd = _scalar(k.S_THROTTLE_CMD)
    climb_cmd = _scalar(k.S_CLIMB_CMD)
    alt_cmd = _scalar(k.S_ALT_CMD)
    xy_speed = _scalar(k.S_XY_SPEED)
    vz_target = _scalar(k.S_VZ_TARGET)
    thrust_n = _scalar(k.S_THRUST)
    hover_n = _scalar(k.S_HOVER_N)
    t_max_nominal = _scalar(k.S_T_MAX_NOMINAL)
    paper = _flag(k.S_PAPER)
    accel_ne = _pair(k.S_ACCEL_NE)
    lean = _pair(k.S_LEAN)
    moments = _pair(k.S_MOMENTS, 3)
    vel_ff = _pair(k.S_VEL_FF)
    xy_mode = _mode(k.S_XY_MODE, _XY)
    z_mode = _mode(k.S_Z_MODE, _Z)
    yaw_mode = _mode(k.S_YAW_MODE, _YAW)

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
        """Cascade.reset_to with direct writes (the same values; it runs every tick on the
        ground)."""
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
        self,
    ) -> tuple[tuple[float, float, float] | None, tuple[float, float, float]]:
        s = self._s
        target = None
        if s.item(k.S_XY_MODE) == 1.0:
            if s.item(k.S_HAS_POS_T) != 0.0:
                tn, te = s.item(k.S_POS_T), s.item(k.S_POS_T + 1)
            else:
                tn, te = s.item(k.S_REF_XY + k.R2_N), s.item(k.S_REF_XY + k.R2_E)
            up = s.item(k.S_ALT_CMD) if s.item(k.S_Z_MODE) == 2.0 else s.item(k.S_REF_Z + k.R1_X)
            target = (tn, te, -up)
        att = (
            s.item(k.S_REF_ROLL + k.R1_X),
            s.item(k.S_REF_PITCH + k.R1_X),
            s.item(k.S_REF_YAW + k.R1_X),
        )
        return target, att

    #: the floats at the start of the state array that `telemetry_rows` reads
    TELEMETRY_FLOATS = k.S_YAW_MODE + 1

    @staticmethod
    def telemetry_rows(rows: np.ndarray, armed: np.ndarray) -> tuple[Any, Any, Any]:
        """`telemetry_targets` and the motor commands of many samples at once: `rows` holds
        the first TELEMETRY_FLOATS floats of the state array, one sample a row; `armed` says
        for each whether the vehicle was armed. (position targets, NaN where none or disarmed;
        attitude targets; the 12 commands), each one row a sample: the same floats."""
        has_xy = (rows[:, k.S_XY_MODE] == 1.0) & armed
        has_pos = rows[:, k.S_HAS_POS_T] != 0.0
        tn = np.where(has_pos, rows[:, k.S_POS_T], rows[:, k.S_REF_XY + k.R2_N])
        te = np.where(has_pos, rows[:, k.S_POS_T + 1], rows[:, k.S_REF_XY + k.R2_E])
        up = np.where(rows[:, k.S_Z_MODE] == 2.0, rows[:, k.S_ALT_CMD], rows[:, k.S_REF_Z + k.R1_X])
        target = np.where(has_xy[:, None], np.stack((tn, te, -up), axis=1), math.nan)
        att = rows[:, [k.S_REF_ROLL + k.R1_X, k.S_REF_PITCH + k.R1_X, k.S_REF_YAW + k.R1_X]]
        return target, att, rows[:, k.S_CMD : k.S_CMD + k.N]

    def state(self) -> tuple[float, ...]:
        """Cascade.state, the same floats in the same order, read from the array at once."""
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
        s, o = self._s, k.S_TRUTH
        s[o : o + 13] = (
            t.n, t.e, t.d, t.vn, t.ve, t.vd, t.roll, t.pitch, t.yaw, t.p, t.q, t.r, t.cos_tilt
        )  # fmt: skip

    def update_position(self, t: Truth) -> None:
        if not isinstance(t, TruthView) or t._s is not self._s:
            self._load_truth(t)
        k.STEP(self._s, _NO_X, k.OP_POSITION, False, False)

    def update_attitude(self, t: Truth) -> list[float]:
        if not isinstance(t, TruthView) or t._s is not self._s:
            self._load_truth(t)
        k.STEP(self._s, _NO_X, k.OP_POST, False, False)
        return self._s[k.S_CMD : k.S_CMD + k.N].tolist()  # type: ignore[no-any-return]

    def idle(self, spin: float) -> list[float]:
        w = spin * self.params.rotor.max_speed_rad_s
        f = self.alloc.failed
        cmd = [0.0 if i in f else w for i in range(k.N)]
        self._s[k.S_CMD : k.S_CMD + k.N] = cmd
        return cmd

    def stop(self) -> list[float]:
        self._s[k.S_CMD : k.S_CMD + k.N] = 0.0
        return [0.0] * k.N


__all__ = [
    "CompiledCascade",
    "CompiledMonitor",
    "LinkedAllocator",
    "TruthView",
]
