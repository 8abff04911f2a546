"""Dryden turbulence (sitl/physics/turbulence.py, airframe.md §4.4): the scales of MIL-F-8785C, the exact
discretisation against scipy's matrix exponential (Van Loan), the filters against the Dryden
spectra realised independently (scipy.signal.tf2ss), a 10^5 s run's variance and correlation
time per axis against the formulas, and the vehicle's gusts as the generator's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pinned import on_truth
from scipy import integrate, linalg, signal

from sitl.inputs import FlightMode, SetParam
from sitl.physics.turbulence import (
    BLOCK_STEPS,
    DrydenTurbulence,
    dryden_scales,
    dryden_step,
    first_order_coefficients,
    second_order_coefficients,
)
from sitl.vehicle.facade import Vehicle


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about something else and fly from boot (pinned.py)."""
    return on_truth(params)


FT = 0.3048
DT = 0.02  # s: the vehicle's update interval (20 ticks at 1 kHz)


def _van_loan(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = expm(A dt) and Qd = int_0^dt e^{At} B B^T e^{A^T t} dt (Van Loan 1978)."""
    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = b @ b.T
    m[n:, n:] = a.T
    f = linalg.expm(m * dt)
    phi = f[n:, n:].T
    return phi, phi @ f[:n, n:]


# --- the scales ---------------------------------------------------------------------------------


@pytest.mark.physics
def test_scales_are_mil_f_8785c_low_altitude_held_below_10_ft_and_above_1000_ft():
    # at 1000 ft the low-altitude model meets the high-altitude one: L_u = L_w = 1000 ft,
    # sigma_u = sigma_w (the standard's figs. 10-11)
    l_u, l_w, s_u, s_w = dryden_scales(1000.0 * FT, 20.0)
    assert l_u == pytest.approx(1000.0 * FT, rel=1e-12) and l_w == pytest.approx(1000.0 * FT)
    assert s_u == pytest.approx(2.0, rel=1e-12) and s_w == pytest.approx(2.0, rel=1e-12)
    # at 100 ft, in feet: L_u = 100 / 0.2593^1.2 = 505.17 ft, sigma_u = sigma_w / 0.2593^0.4
    l_u, l_w, s_u, s_w = dryden_scales(100.0 * FT, 15.0)
    assert l_u / FT == pytest.approx(505.17, abs=0.01)
    assert l_w / FT == pytest.approx(100.0, rel=1e-12)
    assert s_w == pytest.approx(1.5, rel=1e-12) and s_u == pytest.approx(1.5 / 0.58280, rel=1e-4)
    # held: on the ground (and at its gear) as at 10 ft; above 1000 ft as at 1000 ft
    ten_ft = dryden_scales(10.0 * FT, 15.0)
    assert dryden_scales(0.0, 15.0) == ten_ft and dryden_scales(-5.0, 15.0) == ten_ft
    assert ten_ft[0] / FT == pytest.approx(10.0 / 0.18523**1.2, rel=1e-4)  # 75.6 ft
    assert dryden_scales(2000.0, 15.0) == dryden_scales(1000.0 * FT, 15.0)
    # intensities scale with W20; scales do not depend on it
    a, b = dryden_scales(30.0, 7.5), dryden_scales(30.0, 15.0)
    assert a[:2] == b[:2] and a[2] * 2.0 == pytest.approx(b[2]) and a[3] * 2.0 == b[3]


# --- the exact discretisation -------------------------------------------------------------------


def _qd_by_quadrature(a: np.ndarray, b: np.ndarray, dt: float) -> np.ndarray:
    """Qd = int_0^dt e^{At} B B^T e^{A^T t} dt entry by entry, e^{At} from scipy's expm: good
    to rounding relative to each entry at any dt, where Van Loan's block exponential loses
    the small entries (~dt^3) in the rounding of its O(1) ones."""

    def entry(i: int, j: int) -> float:
        def f(t: float) -> float:
            g = linalg.expm(a * t) @ b
            return float((g @ g.T)[i, j])

        return integrate.quad(f, 0.0, dt, epsabs=0.0, epsrel=1e-13, limit=200)[0]

    n = a.shape[0]
    q = np.array([[entry(i, j) if j <= i else 0.0 for j in range(n)] for i in range(n)])
    return q + np.tril(q, -1).T


@pytest.mark.physics
@pytest.mark.parametrize("x", [1e-6, 3e-5, 1e-3, 0.0625, 0.124, 0.126, 0.4, 1.0, 3.0])
def test_coefficients_are_the_matrix_exponential_and_van_loan_covariance(x):
    """x = V dt / L, the update in time constants: 1e-6 (1 m/s through L = 300 m in 0.3 ms) to
    3 (a fast, low flight); 0.124 / 0.126 straddle the switch from series to closed form.
    Phi against expm(A x); Qd against Van Loan (x >= 0.01, where its rounding allows) and
    against the defining integral of expm (every x)."""
    a_1, b_1 = first_order_coefficients(x)
    a, b = np.array([[-1.0]]), np.array([[math.sqrt(2.0)]])
    assert a_1 == pytest.approx(linalg.expm(a * x)[0, 0], rel=1e-12)
    assert b_1**2 == pytest.approx(_qd_by_quadrature(a, b, x)[0, 0], rel=1e-11)
    if x >= 0.01:
        assert b_1**2 == pytest.approx(_van_loan(a, b, x)[1][0, 0], rel=1e-10)
    e, xe, l11, l21, l22 = second_order_coefficients(x)
    a, b = np.array([[-1.0, 0.0], [1.0, -1.0]]), np.array([[1.0], [0.0]])
    phi = linalg.expm(a * x)
    np.testing.assert_allclose([e, xe, 0.0, e], phi.ravel()[[0, 2, 1, 3]], rtol=1e-12, atol=0)
    factor = np.array([[l11, 0.0], [l21, l22]])
    made = factor @ factor.T
    np.testing.assert_allclose(made, _qd_by_quadrature(a, b, x), rtol=1e-11, atol=0)
    if x >= 0.01:
        np.testing.assert_allclose(made, _van_loan(a, b, x)[1], rtol=1e-9, atol=0)


def _probe(h_m: float, v_m_s: float, w20_m_s: float):
    """dryden_step is linear in (state, noise): read its Phi, noise gain and output rows by
    unit probes, per axis: (Phi, G, C) with z' = Phi z + G n, out = C z'."""

    def run(z, n):
        r = dryden_step(*z, *n, h_m, v_m_s, w20_m_s, DT)
        return np.array(r[:5]), np.array(r[5:])

    eye = np.eye(5)
    phi = np.column_stack([run(eye[i], np.zeros(5))[0] for i in range(5)])
    gain = np.column_stack([run(np.zeros(5), eye[i])[0] for i in range(5)])
    # out = C z': probe with the noise so that z' = e_i
    c = np.column_stack([run(np.zeros(5), np.linalg.solve(gain, eye[i]))[1] for i in range(5)])
    axes = ([0], [1, 2], [3, 4])
    return [(phi[np.ix_(s, s)], gain[np.ix_(s, s)], c[np.ix_([k], s)]) for k, s in enumerate(axes)]


@pytest.mark.physics
@pytest.mark.parametrize("h_m, v_m_s", [(10.0, 10.0), (1.0, 1.0), (150.0, 0.2), (3.5, 40.0)])
def test_each_axis_samples_the_dryden_filter_exactly(h_m, v_m_s):
    """The output's autocovariance at lags 0..6 updates is the continuous Dryden filter's,
    sampled: against tf2ss of H_u = sigma sqrt(2L/V) / (1 + (L/V)s) and
    H_v,w = sigma sqrt(L/V) (1 + sqrt3 (L/V)s) / (1 + (L/V)s)^2 driven by unit white noise,
    discretised by Van Loan (an independent realisation), and against the analytic
    R_u = sigma^2 e^{-tau/T}, R_v,w = sigma^2 (1 - tau/(2T)) e^{-tau/T}."""
    w20 = 15.0
    l_u, l_w, s_u, s_w = dryden_scales(h_m, w20)
    v = max(v_m_s, 1.0)  # the model's floor
    specs = (
        (l_u, s_u, [s_u * math.sqrt(2.0 * l_u / v)], [l_u / v, 1.0], True),
        (l_u, s_u, [s_u * math.sqrt(l_u / v) * math.sqrt(3.0) * l_u / v, s_u * math.sqrt(l_u / v)],
         [(l_u / v) ** 2, 2.0 * l_u / v, 1.0], False),
        (l_w, s_w, [s_w * math.sqrt(l_w / v) * math.sqrt(3.0) * l_w / v, s_w * math.sqrt(l_w / v)],
         [(l_w / v) ** 2, 2.0 * l_w / v, 1.0], False),
    )  # fmt: skip
    lags = np.arange(7)
    for (phi, g, c), (length, sigma, num, den, first) in zip(
        _probe(h_m, v_m_s, w20), specs, strict=True
    ):
        p = linalg.solve_discrete_lyapunov(phi, g @ g.T)
        mine = np.array([(c @ np.linalg.matrix_power(phi, k) @ p @ c.T).item() for k in lags])
        a, b, co, _ = signal.tf2ss(num, den)
        phi_o, q_o = _van_loan(a, b, DT)
        p_o = linalg.solve_discrete_lyapunov(phi_o, q_o)
        oracle = np.array(
            [(co @ np.linalg.matrix_power(phi_o, k) @ p_o @ co.T).item() for k in lags]
        )
        np.testing.assert_allclose(mine, oracle, rtol=1e-9)
        tau_t = lags * DT * v / length
        analytic = sigma**2 * np.exp(-tau_t) * (1.0 if first else 1.0 - tau_t / 2.0)
        np.testing.assert_allclose(mine, analytic, rtol=1e-9)


@pytest.mark.physics
def test_run_is_n_steps_and_a_restart_begins_in_steady_state():
    """run(n) (compiled) gives the gusts of n step() calls (the vehicle's path) bit for bit,
    across blocks of the stream; stop() clears the state."""
    a = DrydenTurbulence(np.random.default_rng(7), DT)
    b = DrydenTurbulence(np.random.default_rng(7), DT)
    n = BLOCK_STEPS + 500
    stepped = np.array([a.step(12.0, 6.0, 15.0) for _ in range(n)])
    ran = np.vstack([b.run(700, 12.0, 6.0, 15.0), b.run(n - 700, 12.0, 6.0, 15.0)])
    assert np.array_equal(stepped, ran)
    assert a.state() == b.state() and a.draws == 5 * (n + 1)
    a.stop()
    assert a.state()[:6] == (0.0,) * 6
    first = a.step(12.0, 6.0, 15.0)
    assert all(g != 0.0 for g in first)  # the filters start drawn from their steady state
    with pytest.raises(ValueError, match="expected a number > 0"):
        DrydenTurbulence(np.random.default_rng(0), 0.0)


# --- the long run: variance and correlation time per axis ---------------------------------------


def _estimator_rel_std(spec, re_k, t_over_total: float) -> float:
    """Sampling std of a statistic that is the time average of x(t) (k * x)(t) over a record of
    T_total, for a stationary Gaussian x, relative to T (or to sigma^2 for the variance):

        Var = (1 / (pi T_total)) int S(w)^2 Re(K(w))^2 dw            (Isserlis + Parseval)

    with S(w) = sigma^2 T spec(T w) and K the kernel's Fourier transform; in nu = T w this is
    (T / T_total) (1/pi) int spec(nu)^2 Re K(nu)^2 dnu. For the variance (K = 1) it is
    2 T / T_total (u) and 5 T / (4 T_total) (v, w). A ratio (integral of the sample
    autocorrelation, sample autocorrelation at a lag) is linearised: its K subtracts the
    normalisation's share."""
    nu = np.linspace(0.0, 4000.0, 1_600_001)
    f = spec(nu) ** 2 * re_k(nu) ** 2
    integral = 2.0 * np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(nu))  # even in nu
    return math.sqrt(t_over_total * integral / math.pi)


def _spec_u(nu: np.ndarray) -> np.ndarray:
    """The u spectrum over sigma^2 T, in nu = T w."""
    return 2.0 / (1.0 + nu**2)


def _spec_vw(nu: np.ndarray) -> np.ndarray:
    """The v and w spectrum over sigma^2 T, in nu = T w."""
    return (1.0 + 3.0 * nu**2) / (1.0 + nu**2) ** 2


def _k_variance(nu: np.ndarray) -> np.ndarray:
    """Re K of mean(x^2): the kernel is a delta at lag 0."""
    return np.ones_like(nu)


def _k_integral(c: float, t_c: float):
    """Re K of the integral of the sample autocorrelation over lags 0..cT (in units of T),
    normalised by the sample variance: sin(c nu)/nu - t_c, t_c = its expected value / T."""

    def re_k(nu: np.ndarray) -> np.ndarray:
        safe = np.where(nu > 0.0, nu, 1.0)
        return np.where(nu > 0.0, np.sin(c * nu) / safe, c) - t_c

    return re_k


def _k_lag(c: float, r: float):
    """Re K of the sample autocorrelation at lag cT whose expected value is r: cos(c nu) - r."""

    def re_k(nu: np.ndarray) -> np.ndarray:
        return np.cos(c * nu) - r

    return re_k


def test_a_1e5_second_run_has_each_axis_variance_and_correlation_time_of_the_formulas():
    """10^5 s at 50 Hz (5e6 updates) in a hover at 10 m in a 10 m/s wind, moderate turbulence
    (W20 = 15 m/s): per axis, against the formulas,

    - the variance mean(x^2) against sigma^2;
    - the correlation time as the integral of the sample autocorrelation over 0..3T
      (T = L/V) against the formula's integral over the same window: u: T (1 - e^{-3}),
      v, w: T (1/2 + e^{-3}) (their full integral time scale is T/2);
    - the shape: the sample autocorrelation at lag T against e^{-1} (u) and e^{-1}/2 (v, w),
      where a first-order filter of the same integral time scale would give e^{-2}.

    Tolerance: 4 sampling standard deviations of each estimator, derived in
    `_estimator_rel_std` from the axis's own spectrum and the record length (for the variance:
    sqrt(2T/T_total) relative for u, sqrt(5T/(4 T_total)) for v, w). A fixed seed: the test is
    reproducible; the tolerance says how far an honest generator may stray."""
    h, v, w20 = 10.0, 10.0, 15.0
    total_s = 1.0e5
    n = int(round(total_s / DT))
    gen = DrydenTurbulence(np.random.default_rng(np.random.SeedSequence(2024)), DT)
    gusts = gen.run(n, h, v, w20)
    l_u, l_w, s_u, s_w = dryden_scales(h, w20)
    report = []
    for axis, (length, sigma, first) in enumerate(
        ((l_u, s_u, True), (l_u, s_u, False), (l_w, s_w, False))
    ):
        x = gusts[:, axis]
        t_s = length / v
        spec = _spec_u if first else _spec_vw
        # variance
        var = float(np.mean(x * x))
        tol_var = 4.0 * _estimator_rel_std(spec, _k_variance, t_s / total_s)
        closed = math.sqrt((2.0 if first else 1.25) * t_s / total_s)
        assert tol_var / 4.0 == pytest.approx(closed, rel=1e-3)
        # integral of the sample autocorrelation over lags 0..M (trapezoid), M dt ~ 3T
        m = int(round(3.0 * t_s / DT))
        c = m * DT / t_s
        cs = np.concatenate(([0.0], np.cumsum(x)))
        head = x[: n - m]
        window = cs[m + 1 : n + 1] - cs[: n - m] - 0.5 * (head + x[m:])
        c0 = float(np.mean(head * head))
        tau_int = float(np.mean(head * window)) * DT / c0
        if first:
            want = t_s * (1.0 - math.exp(-c))
        else:
            want = t_s * (0.5 + math.exp(-c) * (c - 1.0) / 2.0)
        t_c = want / t_s
        tol_tau = 4.0 * _estimator_rel_std(spec, _k_integral(c, t_c), t_s / total_s)
        # the sample autocorrelation at lag T
        j = int(round(t_s / DT))
        c1 = j * DT / t_s
        r1 = math.exp(-c1) * (1.0 if first else 1.0 - c1 / 2.0)
        rho_hat = float(np.mean(x[: n - j] * x[j:])) / float(np.mean(x[: n - j] ** 2))
        tol_rho = 4.0 * _estimator_rel_std(spec, _k_lag(c1, r1), t_s / total_s)
        report.append(
            f"{'uvw'[axis]}: var {var:.4f} vs {sigma**2:.4f} m2/s2 ({var / sigma**2 - 1:+.2%},"
            f" tol {tol_var:.2%}); tau_int(0..{c:.2f}T) {tau_int:.3f} vs {want:.3f} s"
            f" ({tau_int / want - 1:+.2%}, tol {tol_tau * t_s / want:.2%}); rho(T) {rho_hat:.4f}"
            f" vs {r1:.4f} (tol {tol_rho:.4f})"
        )
        assert var == pytest.approx(sigma**2, rel=tol_var), report[-1]
        assert tau_int == pytest.approx(want, abs=tol_tau * t_s), report[-1]
        assert rho_hat == pytest.approx(r1, abs=tol_rho), report[-1]
    print("\n" + "\n".join(report))


# --- the vehicle's gusts ------------------------------------------------------------------------


def test_the_vehicle_flies_the_generator_with_its_height_speed_and_axes(params):
    """A GUIDED hover at 10 m in 8 m/s from the east (the air moves west) with W20 = 15 m/s:
    the plant's wind is the mean wind plus the generator's gust, updated every 20 ticks with
    h = -down (held at 10 ft), V = max(|v - mean wind|, |mean wind|, 1 m/s), u along the mean
    wind (west), v to its right (north), w down; turbulence off: the mean wind alone."""
    v = Vehicle(params, seed=5)
    v.start_hover(10.0, FlightMode.GUIDED)
    v.handle(SetParam("SIM_WIND_SPD", 8.0))
    v.handle(SetParam("SIM_WIND_DIR", 90.0))
    v.run(0.1)
    mean = np.array(v.plant.step_inputs_now().wind_ned_m_s)
    np.testing.assert_allclose(mean, (0.0, -8.0, 0.0), rtol=0, atol=1e-12)
    for _ in range(20):  # turbulence off: the mean wind alone
        v.run(0.1)
        assert v.plant.step_inputs_now().wind_ned_m_s == tuple(mean)
    v.advance(20 - v.plant.tick % 20 + 1)
    v.handle(SetParam("SIM_WIND_TURB", 15.0))
    v.advance(19)  # it applies; the first update is at the next tick, a multiple of 20
    assert v.plant.tick % 20 == 0
    seq = np.random.SeedSequence(5).spawn(1)[0]  # the vehicle's turbulence stream
    fed = DrydenTurbulence(np.random.default_rng(seq), DT)  # fed by hand from the plant state
    gusts = []
    for _ in range(1500):  # 30 s
        s = v.plant.state()
        speed = max(np.linalg.norm(np.array(s.vel_ned_m_s) - mean), 8.0)
        u, w_right, w_down = fed.step(-s.pos_ned_m[2], speed, 15.0)
        v.advance(20)
        want = mean + np.array([w_right, -u, w_down])  # u west, v north, w down
        wind = np.array(v.plant.step_inputs_now().wind_ned_m_s)
        np.testing.assert_allclose(wind, want, rtol=0, atol=1e-12)
        gusts.append(wind - mean)
    g = np.array(gusts)
    assert np.std(g[:, 2]) > 0.5 and np.std(g[:, 1]) > 1.0  # it really blows
    assert abs(v.plant.state().pos_ned_m[2] + 10.0) < 1.5
    v.handle(SetParam("SIM_WIND_TURB", 0.0))
    v.run(0.1)
    assert v.plant.step_inputs_now().wind_ned_m_s == tuple(mean)
