"""Dryden turbulence, MIL-F-8785C low altitude (../shared/reference/airframe.md §4.4).

Scales and intensities from the height h above the ground (the standard's formulas in feet):

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

W20 is the wind speed at 20 ft (light 15 kt, moderate 30 kt, severe 45 kt). The height is held
in [10 ft, 1000 ft] (`H_MIN_M`, `H_MAX_M`): below 10 ft the standard's curves (MIL-F-8785C figs.
10-11) stop, and L_w = h would go to zero, so the vertical gust would turn into white noise of
unbounded bandwidth that no fixed update rate can represent (JSBSim and PX4's gazebo wind plugin
clip at 10 ft as well); above 1000 ft the medium/high-altitude model takes over, which this
simulator does not have (its vehicle flies far lower), so the 1000 ft values are held.

Shaping filters (frozen turbulence, V the speed through the air mass), driven by unit white
noise n(t) (E[n(t) n(t')] = delta(t - t'); hence no 1/pi, see the reference):

    H_u(s)     = sigma_u sqrt(2 T_u) / (1 + T_u s)                       T_u = L_u / V
    H_{v,w}(s) = sigma sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2           T = L_v / V or L_w / V

Their autocorrelations: R_u(tau) = sigma_u^2 exp(-tau/T_u) and
R_{v,w}(tau) = sigma^2 (1 - tau/(2T)) exp(-tau/T), so the integral time scales are T_u and T/2.

State (dimensionless, in time theta = t / T, so that the stationary covariance does not depend
on V or L: a change of speed or height changes how fast the gust varies, never makes it jump;
sigma scales the output):

    u-filter:     dz/dtheta  = -z + sqrt(2) n'                           u = sigma_u z
    v/w-filters:  dz1/dtheta = -z1 + n',  dz2/dtheta = -z2 + z1
                  v (or w) = sigma (sqrt3 z1 + (1 - sqrt3) z2)

(n' unit white noise in theta). Stationary covariances: 1, and P = [[1/2, 1/4], [1/4, 1/4]],
both giving the output variance sigma^2.

Exact discretisation over one update (x = V dt / L, the step in theta), as for any linear filter
driven by continuous white noise: z_{k+1} = Phi z_k + w_k, Phi = expm(A x), w_k ~ N(0, Qd),
Qd = int_0^x e^{A s} B B^T e^{A^T s} ds (Van Loan), in closed form:

    u:    Phi = e^{-x},  Qd = 1 - e^{-2x}
    v/w:  Phi = e^{-x} [[1, 0], [x, 1]]
          Qd  = e^{-y} [[y phi1/2, y^2 phi2/4], [., y^3 phi3/4]],  y = 2x,
          phi_k(y) = sum_n y^n / (n + k)!   (phi1 = (e^y - 1)/y, phi2 = (phi1 - 1)/y, ...)

The phi functions are summed as a series for small y (no cancellation: all terms positive) and
the Cholesky factor of Qd is taken as l11 = sqrt(Q11), l21 = Q12/l11,
l22 = sqrt(e^{-y} y^3 (2 phi1 phi3 - phi2^2) / (8 phi1)), which cancels nothing at any y, so the
coefficients are exact to rounding for steps from 1e-6 to well above 1 time constant.
tests/unit/test_turbulence.py checks them against scipy.linalg.expm / Van Loan.

Axes are the caller's; the vehicle puts u along the horizontal mean wind, v to its right and w
down (NED), as MathWorks' low-altitude Dryden block aligns its axes with the mean wind.

`dryden_step` is the one model: the vehicle calls it as plain Python at each update (no
compilation in the loop), and `DrydenTurbulence.run` advances n updates at fixed (h, V) with the
same function compiled by numba (`register_jitable`), drawing the same normals in the same order,
so n `step` calls and one `run(n)` give the same gusts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

try:  # numba compiles the batch loop; without it the same functions run as Python
    from numba import njit
    from numba.extending import register_jitable
except ImportError:  # pragma: no cover - numba is a dependency; this keeps a bare install working
    njit = None  # type: ignore[assignment]

    def register_jitable(fn: Callable[..., Any]) -> Callable[..., Any]:  # type: ignore[no-redef]
        return fn


FT_M = 0.3048
H_MIN_M = 10.0 * FT_M  # m: below this the height is held (the standard's curves start at 10 ft)
H_MAX_M = 1000.0 * FT_M  # m: the low-altitude model's ceiling; held above
V_MIN_M_S = 1.0  # m/s: the least speed through the air (frozen turbulence fails as V -> 0)
N_Z = 5  # state values: u-filter z, v-filter z1, z2, w-filter z1, z2
DRAWS_PER_STEP = 5  # standard normals per update: 1 for u, 2 each for v and w
BLOCK_STEPS = 1024  # updates per block of normals drawn from the stream at once
SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)
_PHI_SERIES_Y = 0.25  # y below which phi3 is summed as a series (11 terms: exact to rounding)
# phi3's series coefficients 1/(n+3)!, n = 0..10 (the first term left out, 0.25^11 / 14!, is
# 2e-17 of phi3)
_F0, _F1, _F2, _F3, _F4, _F5, _F6, _F7, _F8, _F9, _F10 = (
    1.0 / math.factorial(n + 3) for n in range(11)
)


@register_jitable
def dryden_scales(h_m: float, w20_m_s: float) -> tuple[float, float, float, float]:
    """(L_u = L_v (m), L_w (m), sigma_u = sigma_v (m/s), sigma_w (m/s)) at height `h_m` above
    the ground (held in [H_MIN_M, H_MAX_M]) for the 20 ft wind speed `w20_m_s`."""
    h_ft = min(max(h_m, H_MIN_M), H_MAX_M) / FT_M
    base = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20_m_s
    return (h_ft / base**1.2 * FT_M, h_ft * FT_M, sigma_w / base**0.4, sigma_w)


@register_jitable
def first_order_coefficients(x: float) -> tuple[float, float]:
    """(a, b) of the u-filter's exact step z' = a z + b eps (eps ~ N(0, 1)) for a step of x
    time constants (x = V dt / L_u > 0): a = e^{-x}, b = sqrt(1 - a^2)."""
    return (math.exp(-x), math.sqrt(-math.expm1(-2.0 * x)))


@register_jitable
def second_order_coefficients(x: float) -> tuple[float, float, float, float, float]:
    """(e, xe, l11, l21, l22) of the v/w-filter's exact step for a step of x time constants
    (x = V dt / L > 0), with eps1, eps2 ~ N(0, 1):

        z1' = e z1 + l11 eps1
        z2' = xe z1 + e z2 + l21 eps1 + l22 eps2

    (Phi = e^{-x} [[1, 0], [x, 1]]; [[l11, 0], [l21, l22]] is the Cholesky factor of Qd)."""
    y = 2.0 * x
    if y < _PHI_SERIES_Y:
        # Horner, unrolled: the vehicle runs this as Python, twice per update
        phi3 = _F0 + y * (_F1 + y * (_F2 + y * (_F3 + y * (_F4 + y * (
            _F5 + y * (_F6 + y * (_F7 + y * (_F8 + y * (_F9 + y * _F10)))))))))  # fmt: skip
        phi2 = 0.5 + y * phi3
        phi1 = 1.0 + y * phi2
    else:
        phi1 = math.expm1(y) / y
        phi2 = (phi1 - 1.0) / y
        phi3 = (phi2 - 0.5) / y
    e = math.exp(-x)
    ey = e * e  # e^{-y}
    l11 = math.sqrt(0.5 * ey * y * phi1)
    l21 = 0.25 * ey * y * y * phi2 / l11
    l22 = math.sqrt(ey * y * y * y * (2.0 * phi1 * phi3 - phi2 * phi2) / (8.0 * phi1))
    return (e, x * e, l11, l21, l22)


@register_jitable
def dryden_step(
    zu: float,
    zv1: float,
    zv2: float,
    zw1: float,
    zw2: float,
    n0: float,
    n1: float,
    n2: float,
    n3: float,
    n4: float,
    h_m: float,
    v_m_s: float,
    w20_m_s: float,
    dt_s: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """One exact update of the three filters over `dt_s` (s) at height `h_m` (m above the
    ground), speed through the air `v_m_s` (m/s, taken as at least V_MIN_M_S) and 20 ft wind
    `w20_m_s` (m/s), with five standard normals n0..n4. Returns the new state
    (zu, zv1, zv2, zw1, zw2) and the gust (u, v, w) in m/s."""
    l_uv, l_w, sigma_uv, sigma_w = dryden_scales(h_m, w20_m_s)
    v = max(v_m_s, V_MIN_M_S)
    x_uv = v * dt_s / l_uv
    a, b = first_order_coefficients(x_uv)
    zu = a * zu + b * n0
    e, xe, l11, l21, l22 = second_order_coefficients(x_uv)
    zv2 = xe * zv1 + e * zv2 + l21 * n1 + l22 * n2
    zv1 = e * zv1 + l11 * n1
    e, xe, l11, l21, l22 = second_order_coefficients(v * dt_s / l_w)
    zw2 = xe * zw1 + e * zw2 + l21 * n3 + l22 * n4
    zw1 = e * zw1 + l11 * n3
    c2 = 1.0 - SQRT3
    return (
        zu,
        zv1,
        zv2,
        zw1,
        zw2,
        sigma_uv * zu,
        sigma_uv * (SQRT3 * zv1 + c2 * zv2),
        sigma_w * (SQRT3 * zw1 + c2 * zw2),
    )


@register_jitable
def stationary_state(
    n0: float, n1: float, n2: float, n3: float, n4: float
) -> tuple[float, float, float, float, float]:
    """A state drawn from the filters' stationary distribution (u: N(0, 1); v, w: N(0, P),
    P = [[1/2, 1/4], [1/4, 1/4]], Cholesky [[1/sqrt2, 0], [sqrt2/4, 1/(2 sqrt2)]]), from five
    standard normals: turbulence that starts is already in its steady state."""
    r = 1.0 / SQRT2
    return (n0, r * n1, 0.5 * r * (n1 + n2), r * n3, 0.5 * r * (n3 + n4))


def _run_block_py(
    z: np.ndarray,
    normals: np.ndarray,
    first: int,
    steps: int,
    h_m: float,
    v_m_s: float,
    w20_m_s: float,
    dt_s: float,
    out: np.ndarray,
    row: int,
) -> None:
    """`steps` updates of `dryden_step` with the normals from index `first` on; the state `z`
    (5) is updated in place and the gusts written to out[row : row + steps]."""
    zu, zv1, zv2, zw1, zw2 = z[0], z[1], z[2], z[3], z[4]
    j = first
    for k in range(steps):
        zu, zv1, zv2, zw1, zw2, u, v, w = dryden_step(
            zu,
            zv1,
            zv2,
            zw1,
            zw2,
            normals[j],
            normals[j + 1],
            normals[j + 2],
            normals[j + 3],
            normals[j + 4],
            h_m,
            v_m_s,
            w20_m_s,
            dt_s,
        )
        j += DRAWS_PER_STEP
        out[row + k, 0] = u
        out[row + k, 1] = v
        out[row + k, 2] = w
    z[0], z[1], z[2], z[3], z[4] = zu, zv1, zv2, zw1, zw2


_run_block: Callable[..., None] = (
    njit(cache=True, nogil=True)(_run_block_py) if njit is not None else _run_block_py
)


class DrydenTurbulence:
    """The three gust filters on their own random stream, updated every `dt_s` seconds.

    `step` advances one update (the vehicle's path: plain Python); `run` advances n updates at
    a fixed height and speed (compiled; the same `dryden_step`, the same draws in the same
    order). The stream is read in blocks of BLOCK_STEPS updates, so the sequence depends only
    on the generator's seed and the number of updates, however they are split between `step`
    and `run`. Until the first update after `stop()` (or construction) the filters are off
    (state zero); that update first draws a state from the stationary distribution.
    """

    def __init__(self, rng: np.random.Generator, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"turbulence update interval {dt_s!r} s: expected a number > 0")
        self.dt_s = float(dt_s)
        self._rng = rng
        self._normals = np.empty(0)
        self._list: list[float] | None = None  # `_normals` as a list, made when `step` reads it
        self._next = 0  # index of the next unused normal in the block
        self._end = 0  # `_next` at which `step` must take its slow path (a refill, a start)
        #: standard normals taken from the stream so far (the rerun digest counts them)
        self.draws = 0
        self.running = False
        #: the filter state (dimensionless, see the module docstring): zu, zv1, zv2, zw1, zw2
        self.z: tuple[float, ...] = (0.0,) * N_Z

    def stop(self) -> None:
        """Turbulence off: the state is cleared; the next update starts it afresh."""
        self.running = False
        self.z = (0.0,) * N_Z
        self._end = 0

    def state(self) -> tuple[float, ...]:
        """running, the five state values and the draws so far, as numbers (for digests)."""
        return (float(self.running), *self.z, float(self.draws))

    def _take(self) -> int:
        """Index in `_list` of the next five normals (the block refilled when used up)."""
        i = self._next
        if i + DRAWS_PER_STEP > self._normals.size:
            self._refill()
            i = 0
        if self._list is None:
            self._list = self._normals.tolist()
        self._next = i + DRAWS_PER_STEP
        self.draws += DRAWS_PER_STEP
        return i

    def _refill(self) -> None:
        self._normals = self._rng.standard_normal(DRAWS_PER_STEP * BLOCK_STEPS)
        self._list = None
        self._next = 0

    def _start(self) -> None:
        i = self._take()
        self.z = stationary_state(*self._list[i : i + DRAWS_PER_STEP])  # type: ignore[index]
        self.running = True

    def step(self, h_m: float, v_m_s: float, w20_m_s: float) -> tuple[float, float, float]:
        """One update: the gust (u, v, w) in m/s at height `h_m` (m above the ground), speed
        through the air `v_m_s` (m/s) and 20 ft wind speed `w20_m_s` (m/s)."""
        i = self._next
        if i >= self._end:  # a start, a refill or a list to make: then the common path
            if not self.running:
                self._start()
            i = self._take()
            self._end = self._normals.size - DRAWS_PER_STEP + 1
        else:
            self._next = i + DRAWS_PER_STEP
            self.draws += DRAWS_PER_STEP
        b: Any = self._list
        z = self.z
        r = dryden_step(
            z[0], z[1], z[2], z[3], z[4], b[i], b[i + 1], b[i + 2], b[i + 3], b[i + 4],
            h_m, v_m_s, w20_m_s, self.dt_s,
        )  # fmt: skip
        self.z = r[:5]
        return r[5:]

    def run(self, n: int, h_m: float, v_m_s: float, w20_m_s: float) -> np.ndarray:
        """n updates at fixed height, speed and 20 ft wind, as n `step` calls: the gusts as an
        (n, 3) array (m/s; columns u, v, w)."""
        if n < 0:
            raise ValueError(f"{n!r} updates: expected a whole number >= 0")
        out = np.empty((n, 3))
        if n == 0:
            return out
        if not self.running:
            self._start()
        self._end = 0  # `step` rechecks the block after a run
        z = np.array(self.z)
        row = 0
        while row < n:
            if self._next + DRAWS_PER_STEP > self._normals.size:
                self._refill()
            k = min(n - row, (self._normals.size - self._next) // DRAWS_PER_STEP)
            _run_block(
                z, self._normals, self._next, k, float(h_m), float(v_m_s), float(w20_m_s),
                self.dt_s, out, row,
            )  # fmt: skip
            self._next += k * DRAWS_PER_STEP
            self.draws += k * DRAWS_PER_STEP
            row += k
        self.z = tuple(z.tolist())
        return out


__all__ = [
    "BLOCK_STEPS",
    "DRAWS_PER_STEP",
    "FT_M",
    "H_MAX_M",
    "H_MIN_M",
    "V_MIN_M_S",
    "DrydenTurbulence",
    "dryden_scales",
    "dryden_step",
    "first_order_coefficients",
    "second_order_coefficients",
    "stationary_state",
]
