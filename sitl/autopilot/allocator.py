"""Control allocation: collective thrust and roll, pitch, yaw moments -> 12 rotor speeds.

The 4x12 effectiveness matrix B (`sitl.airframe.effectiveness_matrix`, coaxial factors
included) maps rotor thrusts T to [U1, L, M, N]. The allocator uses its pseudo-inverse
P = B^T (B B^T)^-1 over the rotors it believes alive, split into the columns for thrust, roll,
pitch and yaw, and handles saturation in priority order:

1. thrust + roll + pitch: if a rotor leaves [T_min, T_max], the collective is shifted (as far as
   the other rotors allow) and then the roll/pitch part is scaled down until all fit;
2. yaw gives way first: its part is added scaled by the largest factor in [0, 1] that fits.

Speeds are w_i = sqrt(T_i / k_i) with k_i = k_T (upper) or eta_T k_T (lower). When a rotor is
marked failed its column is removed, and a lower rotor whose upper rotor has failed works in
free air: its thrust gain goes back to k_T and its torque ratio to k_D / k_T.
Failed rotors are commanded 0. The per-tick work is scalar Python over 12 rotors.
"""

from __future__ import annotations

import math

import numpy as np

from ..airframe import N_ARMS, N_ROTORS, effectiveness_matrix, rotor_layout
from ..params import Params


class Allocator:
    __slots__ = (
        "params",
        "failed",
        "k",
        "t_min",
        "t_max",
        "pu",
        "pl",
        "pm",
        "pn",
        "w_min",
        "w_max",
        "sat_rp",
        "sat_yaw",
        "sat_hi",
        "sat_lo",
        "yaw_scale",
        "rp_scale",
        "thrust_out",
        "t_total_max",
        "_rows",
        "_dead",
        "_base",
        "_rp",
        "_t",
    )

    def __init__(self, params: Params, spin_min: float, spin_max: float) -> None:
        self.params = params
        self.failed: frozenset[int] = frozenset()
        self.w_max = spin_max * params.rotor.max_speed_rad_s
        self.w_min = spin_min * params.rotor.max_speed_rad_s
        self.sat_rp = self.sat_yaw = self.sat_hi = self.sat_lo = False
        self.yaw_scale = self.rp_scale = 1.0
        self.thrust_out = 0.0
        self.set_failed(frozenset())

    def set_limits(self, spin_min: float, spin_max: float) -> None:
        self.w_max = spin_max * self.params.rotor.max_speed_rad_s
        self.w_min = spin_min * self.params.rotor.max_speed_rad_s
        self.set_failed(self.failed)

    def set_failed(self, failed: frozenset[int]) -> None:
        """Reconfigure for the rotors (0-based indices) believed failed."""
        p = self.params
        self.failed = frozenset(failed)
        b = effectiveness_matrix(p)
        lay = rotor_layout(p)
        k_t, k_d = p.rotor.thrust_coeff_n_per_rad_s2, p.rotor.torque_coeff_nm_per_rad_s2
        k = [k_t if i < N_ARMS else p.coax.thrust_factor * k_t for i in range(N_ROTORS)]
        for i in range(N_ARMS, N_ROTORS):
            if (i - N_ARMS) in self.failed:  # the lower rotor is in free air now
                k[i] = k_t
                b[3, i] = -lay.spin[i] * k_d / k_t
        for i in self.failed:
            b[:, i] = 0.0
        pinv = np.linalg.pinv(b)  # 12 x 4
        self.k = k
        self.t_max = [0.0 if i in self.failed else k[i] * self.w_max**2 for i in range(N_ROTORS)]
        self.t_min = [0.0 if i in self.failed else k[i] * self.w_min**2 for i in range(N_ROTORS)]
        self.t_total_max = sum(
            k[i] * p.rotor.max_speed_rad_s**2 for i in range(N_ROTORS) if i not in self.failed
        )
        self.pu = [float(v) for v in pinv[:, 0]]
        self.pl = [float(v) for v in pinv[:, 1]]
        self.pm = [float(v) for v in pinv[:, 2]]
        self.pn = [float(v) for v in pinv[:, 3]]
        self._rows = tuple(
            (
                i,
                self.pu[i],
                self.pl[i],
                self.pm[i],
                self.pn[i],
                self.t_min[i],
                self.t_max[i],
                1.0 / k[i],
            )
            for i in range(N_ROTORS)
            if i not in self.failed
        )
        self._dead = tuple(sorted(self.failed))
        self._base = [0.0] * N_ROTORS
        self._rp = [0.0] * N_ROTORS
        self._t = [0.0] * N_ROTORS

    def allocate(
        self, thrust_n: float, roll_nm: float, pitch_nm: float, yaw_nm: float, out: list[float]
    ) -> None:
        """Fill `out` with the 12 speed commands (rad/s) for the demanded wrench."""
        rows = self._rows
        base = self._base
        rp = self._rp
        t = self._t
        # 1. thrust + roll + pitch; note whether anything leaves its range
        bad = False
        for i, u, c_roll, c_pitch, _n, lo, hi, _k in rows:
            b = u * thrust_n
            r = c_roll * roll_nm + c_pitch * pitch_nm
            base[i] = b
            rp[i] = r
            v = b + r
            t[i] = v
            if v > hi or v < lo:
                bad = True
        self.sat_hi = self.sat_lo = self.sat_rp = False
        thrust = thrust_n
        s = 1.0
        if bad:
            # collective shift: down if a rotor is above T_max (as far as the others allow),
            # up if one is below T_min
            over = under = -math.inf
            room_dn = room_up = math.inf
            for i, u, _l, _m, _n, lo, hi, _k in rows:
                if u <= 0.0:
                    continue
                v = t[i]
                o = (v - hi) / u
                d = (v - lo) / u
                over = o if o > over else over
                room_up = -o if -o < room_up else room_up
                under = -d if -d > under else under
                room_dn = d if d < room_dn else room_dn
            shift = 0.0
            if over > 0.0:
                shift = -min(over, max(room_dn, 0.0))
                self.sat_hi = True
            elif under > 0.0:
                shift = min(under, max(room_up, 0.0))
                self.sat_lo = True
            thrust = thrust_n + shift
            # scale roll/pitch until every rotor fits
            for i, u, _l, _m, _n, lo, hi, _k in rows:
                b = u * thrust
                base[i] = b
                r = rp[i]
                if b + r > hi and r > 0.0:
                    q = (hi - b) / r
                    s = q if q < s else s
                elif b + r < lo and r < 0.0:
                    q = (lo - b) / r
                    s = q if q < s else s
            if s < 0.0:
                s = 0.0
            for i, *_ in rows:
                t[i] = base[i] + s * rp[i]
            self.sat_rp = s < 1.0
        self.rp_scale = s
        # 2. yaw gives way
        sy = 1.0
        if yaw_nm != 0.0:
            for i, _u, _l, _m, n, lo, hi, _k in rows:
                y = n * yaw_nm
                v = t[i] + y
                if y > 0.0 and v > hi:
                    q = (hi - t[i]) / y
                    sy = q if q < sy else sy
                elif y < 0.0 and v < lo:
                    q = (lo - t[i]) / y
                    sy = q if q < sy else sy
            if sy < 0.0:
                sy = 0.0
        self.yaw_scale = sy
        self.sat_yaw = sy < 1.0
        self.thrust_out = thrust
        wmax, wmin = self.w_max, self.w_min
        sqrt = math.sqrt
        for i in self._dead:
            out[i] = 0.0
        ys = sy * yaw_nm
        for i, _u, _l, _m, n, _lo, _hi, inv_k in rows:
            ti = t[i] + ys * n
            w = sqrt(ti * inv_k) if ti > 0.0 else 0.0
            out[i] = wmax if w > wmax else (wmin if w < wmin else w)
