"""Control allocation: collective thrust and roll, pitch, yaw moments -> 12 rotor speeds.

The 4x12 effectiveness matrix B (`sitl.physics.airframe.effectiveness_matrix`, coaxial factors
included) maps rotor thrusts T to [U1, L, M, N]. The allocator uses its pseudo-inverse
P = B^T (B B^T)^-1 over the rotors it believes alive, split into the columns for thrust, roll,
pitch and yaw (the roll, pitch and yaw columns give pure moments: no thrust, no other moment).

The thrust column is the pseudo-inverse's while it needs at most UTIL_PINV_MAX of any rotor's
limit to hover (every healthy, single and most double failures). The pseudo-inverse spreads the
thrust by least squares, not by the rotors' limits: with rotors 1, 2 and 7 stopped it asks 110 %
of rotor 8's limit while rotor 10 idles at 4 %, although a hover needs only 95 % of the plant's
maximum from the most loaded rotor. Beyond UTIL_PINV_MAX the column moves (the least distance)
towards the linear program's one that minimises the largest utilisation with zero moments
(`margin.min_max_allocation`); when that needs more than UTIL_HOVER_MAX the hover is called a
thrust deficit (`deficit`: the vehicle says so and lands) and the column gives up the yaw
balance, least first: the smallest yaw moment with zero roll and pitch moments within
UTIL_HOVER_MAX, else the no-yaw minimum (then the collective is what gives way). The programs
keep each rotor off its minimum (FLOORS), or roll and pitch could not take thrust off it.

Saturation is handled in priority order (issue 13: roll and pitch, then collective, yaw last):

1. roll and pitch first: if a rotor leaves [T_min, T_max], their part is scaled by the largest
   factor in [0, 1] for which some collective fits every rotor;
2. then the collective: the nearest to the demand within that range (sat_hi / sat_lo when it is
   not the demand: the vertical loop's integrator stops);
3. yaw last: its part is added scaled by the largest factor in [0, 1] that fits.

Speeds are w_i = sqrt(T_i / k_i) with k_i = k_T (upper) or eta_T k_T (lower). When a rotor is
marked failed its column is removed, and a lower rotor whose upper rotor has failed works in
free air: its thrust gain goes back to k_T and its torque ratio to k_D / k_T.
Failed rotors are commanded MOT_SPIN_MIN (the monitor's probe: a rotor that tracks it is healthy
again). The per-tick allocation is the kernel's (`sitl.autopilot.kernel.allocate`, over the rows
this class writes into the kernel's state array); `Allocator.set_failed` (the reconfiguration on
a detected failure or recovery) does the linear algebra and programs, in Python.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot import kernel as k
from sitl.autopilot.views import flag, scalar
from sitl.params import Params
from sitl.physics.airframe import N_ROTORS, effectiveness_with_stopped

#: the pseudo-inverse's thrust column is kept while a hover needs at most this fraction of every
#: rotor's limit (T_max at MOT_SPIN_MAX)
UTIL_PINV_MAX = 0.85
#: a hover that needs more than this fraction of some rotor's limit with zero moments is a
#: thrust deficit (the rest is left to roll and pitch control)
UTIL_HOVER_MAX = 0.97
#: the allocation programs keep each rotor this fraction of its limit above zero where they can
#: (the first that fits), so that roll and pitch control can take thrust off it
FLOORS = (0.15, 0.10, 0.05, 0.0)
DEFICIT_FLOOR = 0.10


class Allocator:
    """The allocator's configuration (rows per rotor, limits, hover utilisation, deficit) and its
    outputs, over the kernel's state array `s` (an array of its own when None)."""

    def __init__(
        self, params: Params, spin_min: float, spin_max: float, s: np.ndarray | None = None
    ) -> None:
        self.params = params
        self._s = np.zeros(k.S_SIZE) if s is None else s
        self.failed: frozenset[int] = frozenset()
        self.w_max = spin_max * params.rotor.max_speed_rad_s
        self.w_min = spin_min * params.rotor.max_speed_rad_s
        self.sat_rp = self.sat_yaw = self.sat_hi = self.sat_lo = False
        self.yaw_scale = self.rp_scale = 1.0
        self.thrust_out = 0.0
        self.set_failed(frozenset())

    #: roll and pitch were scaled down (their integrators stop)
    sat_rp = flag(k.S_SAT_RP)
    #: yaw was scaled down
    sat_yaw = flag(k.S_SAT_YAW)
    #: the collective was clipped high / low (the vertical integrator stops that way)
    sat_hi = flag(k.S_SAT_HI)
    sat_lo = flag(k.S_SAT_LO)
    yaw_scale = scalar(k.S_YAW_SCALE, "the factor (0..1) the yaw moment was scaled by")
    rp_scale = scalar(k.S_RP_SCALE, "the factor (0..1) the roll and pitch moments were scaled by")
    thrust_out = scalar(k.S_THRUST_OUT, "the collective (N) allocated")

    def set_limits(self, spin_min: float, spin_max: float) -> None:
        self.w_max = spin_max * self.params.rotor.max_speed_rad_s
        self.w_min = spin_min * self.params.rotor.max_speed_rad_s
        self.set_failed(self.failed)

    def set_failed(self, failed: frozenset[int]) -> None:
        """Reconfigure for the rotors (0-based indices) believed failed: the rows the kernel
        allocates with."""
        p = self.params
        self.failed = frozenset(failed)
        b, kk = effectiveness_with_stopped(p, self.failed)
        pinv = np.linalg.pinv(b)  # 12 x 4
        self.k = kk
        self.t_max = [0.0 if i in self.failed else kk[i] * self.w_max**2 for i in range(N_ROTORS)]
        self.t_min = [0.0 if i in self.failed else kk[i] * self.w_min**2 for i in range(N_ROTORS)]
        self.t_total_max = sum(
            kk[i] * p.rotor.max_speed_rad_s**2 for i in range(N_ROTORS) if i not in self.failed
        )
        self.pu = self._thrust_column(b, [float(v) for v in pinv[:, 0]])
        self.pl = [float(v) for v in pinv[:, 1]]
        self.pm = [float(v) for v in pinv[:, 2]]
        self.pn = [float(v) for v in pinv[:, 3]]
        s, n = self._s, k.N
        s[k.S_A_U : k.S_A_U + n] = self.pu
        s[k.S_A_L : k.S_A_L + n] = self.pl
        s[k.S_A_M : k.S_A_M + n] = self.pm
        s[k.S_A_N : k.S_A_N + n] = self.pn
        s[k.S_A_TMIN : k.S_A_TMIN + n] = self.t_min
        s[k.S_A_TMAX : k.S_A_TMAX + n] = self.t_max
        s[k.S_A_INVK : k.S_A_INVK + n] = [1.0 / v for v in kk]
        s[k.S_A_ALIVE : k.S_A_ALIVE + n] = [0.0 if i in self.failed else 1.0 for i in range(n)]
        s[k.S_A_WMIN] = self.w_min
        s[k.S_A_WMAX] = self.w_max

    def _thrust_column(self, b: np.ndarray, pu: list[float]) -> list[float]:
        """The thrust column (rotor thrust per N of collective) for the effectiveness matrix `b`
        (dead rotors' columns zero), starting from the pseudo-inverse's `pu`; sets hover_util
        (the largest fraction of a rotor's limit a hover at m g needs with it) and deficit.

        The programs keep every rotor at least FLOOR of its limit above zero where they can
        (the first of FLOORS that fits): a rotor left at its minimum could not go down, and any
        roll or pitch demand that needs it to would be refused whole."""
        p = self.params
        w = p.vehicle.mass_kg * p.environment.gravity_m_s2
        alive = [i for i in range(N_ROTORS) if i not in self.failed]
        t_max, t_min = self.t_max, self.t_min

        def util(col: list[float] | np.ndarray) -> float:
            return max(col[i] * w / t_max[i] for i in alive)

        if not alive:  # every rotor found failed (an unpowered bus): nothing to allocate
            self.deficit = True
            self.hover_util = math.inf
            return pu
        self.deficit = False
        u0 = util(pu)
        self.hover_util = u0
        if u0 <= UTIL_PINV_MAX and min(pu[i] * w - t_min[i] for i in alive) >= 0.0:
            return pu
        from sitl.autopilot.margin import min_max_allocation, min_yaw_allocation

        hi = np.array(t_max)

        def floor(f: float) -> np.ndarray:
            return np.array(
                [max(t_min[i], f * t_max[i]) if i in alive else 0.0 for i in range(N_ROTORS)]
            )

        # can the rotors hover with zero moments at all (the thrust deficit test)?
        u_any, _ = min_max_allocation(b, hi, np.array([w, 0.0, 0.0, 0.0]), floor(0.0))
        self.deficit = u_any > UTIL_HOVER_MAX
        for f in FLOORS:
            lo = floor(f)
            u_lp, t_lp = min_max_allocation(b, hi, np.array([w, 0.0, 0.0, 0.0]), lo)
            if u_lp <= UTIL_HOVER_MAX:
                lp = t_lp / w
                # the least step from the pseudo-inverse towards the program's column that
                # brings every rotor within UTIL_PINV_MAX and above the floor (both columns
                # give the same wrench, and so does every mixture)
                lam = 0.0
                for i in alive:
                    a_i, b_i = pu[i] * w / t_max[i], lp[i] * w / t_max[i]
                    if a_i > UTIL_PINV_MAX:
                        lam = max(lam, (a_i - UTIL_PINV_MAX) / (a_i - b_i) if a_i > b_i else 1.0)
                    if pu[i] * w < lo[i]:
                        d = lp[i] * w - pu[i] * w
                        lam = max(lam, (lo[i] - pu[i] * w) / d if d > 0.0 else 1.0)
                lam = min(lam, 1.0)
                col = [(1.0 - lam) * pu[i] + lam * float(lp[i]) for i in range(N_ROTORS)]
                self.hover_util = util(col)
                return col
            # no yaw balance with this much room: yaw gives way to roll and pitch (the least
            # yaw moment with zero roll and pitch moments and the rotors within the room)
            t_yaw = min_yaw_allocation(b, UTIL_HOVER_MAX * hi, w, lo)
            if t_yaw is not None:
                col = [float(v) / w for v in t_yaw]
                self.hover_util = util(col)
                return col
        # no hover with zero roll and pitch moments: the collective gives way
        self.deficit = True
        u_ny, t_ny = min_max_allocation(b[:3], hi, np.array([w, 0.0, 0.0]), floor(DEFICIT_FLOOR))
        if not math.isfinite(u_ny):
            return pu
        col = [float(v) / w for v in t_ny]
        self.hover_util = util(col)
        return col

    def allocate(
        self, thrust_n: float, roll_nm: float, pitch_nm: float, yaw_nm: float, out: list[float]
    ) -> None:
        """Fill `out` with the 12 speed commands (rad/s) for the demanded wrench (N, N m):
        kernel.allocate, which also sets the saturation flags and scales above."""
        s = self._s
        k.allocate(s, thrust_n, roll_nm, pitch_nm, yaw_nm)
        out[:] = s[k.S_CMD : k.S_CMD + k.N].tolist()
