"""Batched ticks and the state digest.

`Plant.step_n_unchecked(cmd, n)` must be n `step_unchecked(cmd)` calls bit for bit (==, not
approx): state, tick, ESC state, battery, events with their times and values, digest. The digest
must be a function of the state history: equal for equal inputs, different after a one-ulp
change anywhere in the state, restarted by `reset`.
"""

import math

import pytest

from sitl import FailureKind, InputError, Plant, RotorFailure, hover_trim
from sitl.physics import digest as digest_mod
from sitl.physics import layout
from sitl.physics import plant as plant_mod
from sitl.physics.core import NumbaKernel

pytestmark = pytest.mark.physics

KERNELS = [NumbaKernel]  # the one (compiled) model


def _plant(params, kernel, alt_m=1.0):
    trim = hover_trim(params)
    p = Plant(params, kernel=kernel(), track_digest=True)
    p.reset((0.0, 0.0, -alt_m), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    return p, trim


def _everything(p):
    """All a user can read of the plant, exactly."""
    return (
        p.tick,
        p.time_us,
        p.landed,
        list(p.x),
        list(p.esc.integ),
        list(p.esc.last_w),
        list(p.last_volts),
        p.bus_v,
        p.bus_current_a,
        p.digest,
        [(e.time_us, e.kind, e.value) for e in p.events],
    )


def _segment(trim):
    """(commands, ticks, failures or None) batches: descend and touch down, rest, lift off,
    a stopped and a stuck rotor in the climb, fall back and touch down again."""
    w0 = trim.speed_rad_s
    stopped = [RotorFailure()] * 12
    stopped[2] = RotorFailure(FailureKind.STOPPED)
    stopped[9] = RotorFailure(FailureKind.STUCK)
    return [
        ([0.93 * w for w in w0], 1700, None),  # touches down from 1 m
        ([0.93 * w for w in w0], 3, None),  # on the ground
        ([1.08 * w for w in w0], 400, None),  # lifts off
        ([1.02 * w for w in w0], 250, stopped),  # rotor failures in the climb
        ([0.0] * 12, 1, None),
        ([0.8 * w for w in w0], 900, None),  # falls back and touches down again
    ]


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_a_batch_is_the_one_by_one_loop_bit_for_bit(params, kernel):
    one, trim = _plant(params, kernel)
    batch, _ = _plant(params, kernel)
    for p in (one, batch):
        p.set_wind((1.5, -0.5, 0.0))
    for cmd, n, failures in _segment(trim):
        if failures is not None:
            one.set_failures(failures)
            batch.set_failures(failures)
        for _ in range(n):
            one.step_unchecked(cmd)
        batch.step_n_unchecked(cmd, n)
        assert _everything(batch) == _everything(one)
    kinds = [e.kind for e in one.events]
    assert kinds.count("touchdown") == 2 and kinds.count("liftoff") == 1  # as the segment says
    assert one.tick == sum(n for _, n, _ in _segment(trim))


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_a_batch_of_zero_does_nothing_and_a_bad_count_is_refused(params, kernel):
    p, trim = _plant(params, kernel)
    before = _everything(p)
    p.step_n_unchecked(list(trim.speed_rad_s), 0)
    assert _everything(p) == before
    for bad in (-3, 2.5, "4", None):
        with pytest.raises(InputError, match="ticks: expected a whole number"):
            p.step_n_unchecked(list(trim.speed_rad_s), bad)
    assert _everything(p) == before


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_same_inputs_same_digest_and_reset_restarts_it(params, kernel):
    a, trim = _plant(params, kernel)
    b, _ = _plant(params, kernel)
    assert a.digest == b.digest == plant_mod.DIGEST_SEED
    cmd = [1.01 * w for w in trim.speed_rad_s]
    seen = set()
    for _ in range(50):
        a.step_unchecked(cmd)
        b.step_unchecked(cmd)
        assert a.digest == b.digest
        seen.add(a.digest)
    assert len(seen) == 50  # it moves every tick
    # Back to the same state at the same tick: the digest starts again from the seed.
    a.reset((0.0, 0.0, -1.0), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    assert a.digest == plant_mod.DIGEST_SEED
    c, _ = _plant(params, kernel)
    c.step_n_unchecked(cmd, 50)  # c is at tick 50 too, like a
    c.reset((0.0, 0.0, -1.0), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v)
    for _ in range(20):
        a.step_unchecked(cmd)
        c.step_unchecked(cmd)
    assert a.digest == c.digest


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_one_ulp_in_the_start_state_changes_every_later_digest(params, kernel):
    trim = hover_trim(params)
    plants = [Plant(params, kernel=kernel(), track_digest=True) for _ in range(2)]
    for p, alt in zip(plants, (10.0, math.nextafter(10.0, 11.0)), strict=True):
        p.reset(
            (0.0, 0.0, -alt), motor_speed_rad_s=trim.speed_rad_s, motor_voltage_v=trim.voltage_v
        )
    for _ in range(200):
        for p in plants:
            p.step_unchecked(list(trim.speed_rad_s))
        assert plants[0].digest != plants[1].digest


def _nudge_esc_integrator(p, i):
    """One ulp more in ESC integrator i, in place (no public setter: reset would restart the
    digest), through the live view of the plant's state words."""
    words = p.state_words()
    k = layout.W_INTEG + i
    words[k] = math.nextafter(words[k], math.inf)


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_one_ulp_in_an_esc_integrator_mid_flight_changes_every_later_digest(params, kernel):
    a, trim = _plant(params, kernel, alt_m=10.0)
    b, _ = _plant(params, kernel, alt_m=10.0)
    cmd = list(trim.speed_rad_s)
    for p in (a, b):
        p.step_n_unchecked(cmd, 30)
    assert a.digest == b.digest
    _nudge_esc_integrator(b, 5)
    for _ in range(200):
        a.step_unchecked(cmd)
        b.step_unchecked(cmd)
        assert a.digest != b.digest


def test_a_plant_without_its_digest_reports_none_until_asked(params):
    trim = hover_trim(params)
    p = Plant(params, track_digest=False)
    assert p.track_digest is False and p.digest is None
    p.step_n_unchecked(list(trim.speed_rad_s), 3)
    p.track_digest = True  # restarts it, from this tick
    assert p.digest == plant_mod.DIGEST_SEED
    p.step_unchecked(list(trim.speed_rad_s))
    assert isinstance(p.digest, int) and 0 <= p.digest < 2**64
    assert Plant(params, kernel=NumbaKernel()).track_digest is True


def test_the_digest_folds_the_words_its_docstring_names():
    assert plant_mod.DIGEST_SEED == digest_mod.DIGEST_SEED == 0xCBF29CE484222325
    assert int(digest_mod.GOLDEN) == 0x9E3779B97F4A7C15
    assert int(digest_mod.MIX_1) == 0xBF58476D1CE4E5B9
    assert int(digest_mod.MIX_2) == 0x94D049BB133111EB
    words = layout.W_LAST_W + 12 - layout.W_X + 5  # x, ESCs, A, landed, tick, cutoff
    assert words == digest_mod.DIGEST_WORDS == 55
