"""Noise processes and their exact discretisations, shared by the sensor models.

A first-order Gauss-Markov process x with correlation time tau, driven by white noise of
density q (units of x per root second: E[w(t) w(t')] = q^2 delta(t - t')),

    dx/dt = -x / tau + w(t),

sampled every dt is exactly x_{k+1} = phi x_k + s n_k, n_k ~ N(0, 1), with

    phi = exp(-dt / tau),  s = q sqrt(tau / 2 (1 - phi^2))   (stationary sigma q sqrt(tau / 2)).

For dt << tau it is a random walk of density q (s -> q sqrt(dt)); this is the form of the
RotorS / PX4-gazebo IMU plugin's bias. The random streams are numpy Generators' standard normals
read in blocks (`SensorBank`); a uniform draw in (-1, 1) is made from a normal n as
erf(n / sqrt 2) (the normal's CDF mapped onto (-1, 1)), so that every sensor reads one kind of
block and takes a fixed number of draws per sample.
"""

from __future__ import annotations

import math

from sitl.physics.jit import hot, inner

SQRT_HALF = math.sqrt(0.5)


@inner
def gm_coefficients(dt_s: float, tau_s: float, q: float) -> tuple[float, float]:
    """(phi, s) of a Gauss-Markov process's exact step over `dt_s` (s) for correlation time
    `tau_s` (s) and driving density `q` (units per root second); see the module docstring."""
    phi = math.exp(-dt_s / tau_s)
    return phi, q * math.sqrt(0.5 * tau_s * -math.expm1(-2.0 * dt_s / tau_s))


@hot
def unit_gm_step(z: float, phi: float, n: float) -> float:
    """One step of a Gauss-Markov process of unit stationary variance: phi z + sqrt(1-phi^2) n."""
    return phi * z + math.sqrt(1.0 - phi * phi) * n


@hot
def uniform_of(n: float) -> float:
    """A uniform number in (-1, 1) from a standard normal n (its CDF, mapped)."""
    return math.erf(n * SQRT_HALF)


@hot
def digitise(v: float, range_: float, lsb: float) -> float:
    """`v` held in [-range_, range_] (saturation) and rounded to a multiple of `lsb` (0: none)."""
    if v > range_:
        v = range_
    elif v < -range_:
        v = -range_
    if lsb > 0.0:
        v = lsb * math.floor(v / lsb + 0.5)
    return v
