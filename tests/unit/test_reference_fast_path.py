"""The reference kernel's fast path against the plain model, to the bit.

`dynamics.rk4_step` evaluates the dynamics through a healthy-rotor loop (no mode or scale reads)
when every rotor is driven at full thrust; `derivative` and `outputs` always take the general
loop. Both must give the same numbers exactly: the textbook RK4 written out here on
`dynamics.derivative` must equal `rk4_step` (==), over random states, healthy or not, with and
without wind, so a change to one loop that is not made to the other fails here.
"""

import math
import random

import pytest

from sitl import hover_trim
from sitl.physics import dynamics
from sitl.physics.dynamics import Model, StepInputs


def _textbook_rk4(x, u, m, dt):
    f = dynamics.derivative
    h = 0.5 * dt
    k1 = f(x, u, m)
    k2 = f([a + h * b for a, b in zip(x, k1, strict=True)], u, m)
    k3 = f([a + h * b for a, b in zip(x, k2, strict=True)], u, m)
    k4 = f([a + dt * b for a, b in zip(x, k3, strict=True)], u, m)
    s = dt / 6.0
    out = [
        a + s * (b1 + 2.0 * (b2 + b3) + b4)
        for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
    ]
    qw, qx, qy, qz = out[6:10]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)  # not sum(): 3.12 compensates it
    out[6:10] = [v / n for v in out[6:10]]
    return out


def _random_case(rng, trim, healthy, windy):
    x = [rng.uniform(-5.0, 5.0) for _ in range(13)]
    x += [w * rng.uniform(0.0, 1.3) for w in trim.speed_rad_s] + [rng.uniform(0.0, 10.0)]
    n = math.sqrt(sum(v * v for v in x[6:10]))
    x[6:10] = [v / n for v in x[6:10]]
    if rng.random() < 0.2:
        x[13 + rng.randrange(12)] = 0.0  # a stopped rotor: the wake fade branch
    if healthy:
        modes, scales = (dynamics.DRIVE,) * 12, (1.0,) * 12
    else:
        modes = tuple(
            rng.choice((dynamics.DRIVE, dynamics.FREEWHEEL, dynamics.STUCK)) for _ in range(12)
        )
        scales = tuple(rng.choice((1.0, 0.7, 0.0)) for _ in range(12))
    wind = (rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(-2, 2)) if windy else (0.0,) * 3
    volts = tuple(v * rng.uniform(-0.2, 1.6) for v in trim.voltage_v)  # some past the limits
    return x, StepInputs(volts, modes, scales, wind, rng.uniform(60.0, 100.0))


@pytest.mark.parametrize("healthy", [True, False], ids=["healthy", "failures"])
@pytest.mark.parametrize("windy", [False, True], ids=["still", "wind"])
def test_rk4_step_is_the_textbook_rk4_of_derivative_to_the_bit(params, healthy, windy):
    trim = hover_trim(params)
    model = Model.from_params(params)
    rng = random.Random(7)
    for _ in range(150):
        x, u = _random_case(rng, trim, healthy, windy)
        assert dynamics.rk4_step(x, u, model, 1e-3) == _textbook_rk4(x, u, model, 1e-3)


def test_the_healthy_loop_is_the_general_loop_to_the_bit(params):
    trim = hover_trim(params)
    model = Model.from_params(params)
    rng = random.Random(11)
    for _ in range(300):
        x, u = _random_case(rng, trim, True, rng.random() < 0.5)
        fast = dynamics._slope(
            x, u.motor_v, u.mode, u.thrust_scale, u.wind_ned_m_s, u.bus_v, model, None, True
        )
        assert fast == dynamics.derivative(x, u, model)
