"""The compiled autopilot (sitl.autopilot.kernel) against the Python reference cascade, and
Vehicle.advance against Vehicle.step: the same flights, compared by the full state digest tick
by tick (equality, not a tolerance)."""

import math
import random

import numpy as np
import pytest

from sitl.autopilot import kernel
from sitl.inputs import (
    Arm,
    FlightMode,
    GcsHeartbeat,
    GuidedTarget,
    Land,
    MissionCommand,
    MissionItem,
    PilotInput,
    SetMode,
    SetParam,
    Takeoff,
    UploadMission,
)
from sitl.physics.plant import FailureKind, RotorFailure
from sitl.vehicle.facade import Vehicle


def _stopped(*rotors):
    return tuple(
        RotorFailure(FailureKind.STOPPED) if i + 1 in rotors else RotorFailure() for i in range(12)
    )


def _takeoff(v):
    v.handle(SetMode(FlightMode.GUIDED))
    v.handle(Arm())
    v.handle(Takeoff(10.0))


def _schedule(name):
    """(setup(vehicle), {tick: action(vehicle)}, ticks) of each differential flight."""
    if name == "takeoff_manoeuvres":
        return (
            _takeoff,
            {
                8000: lambda v: v.handle(GuidedTarget(pos_ned_m=(25.0, -10.0, -14.0))),
                14000: lambda v: v.handle(
                    GuidedTarget(pos_ned_m=(25.0, -10.0, -14.0), yaw_rad=2.0)
                ),
                17000: lambda v: v.handle(GuidedTarget(vel_ned_m_s=(3.0, 2.0, -0.5))),
            },
            20000,
        )
    if name == "motor_failure":
        return (
            lambda v: v.start_hover(10.0),
            {
                1000: lambda v: v.set_failures(_stopped(3)),
                6000: lambda v: v.set_failures(_stopped(3, 9)),
                9000: lambda v: v.handle(Land()),
            },
            30000,
        )
    if name == "recovery_and_deficit":
        # rotor 1 stops and spins again (found failed, probed, recovered), then 1, 2 and 7
        # together: a thrust deficit (LAND) with the allocator saturated
        return (
            lambda v: v.start_hover(10.0),
            {
                1000: lambda v: v.set_failures(_stopped(1)),
                2500: lambda v: v.set_failures(_stopped()),
                3500: lambda v: v.set_failures(_stopped(1, 2, 7)),
            },
            9000,
        )
    if name == "triple_yaw_gives_way":
        # rotors 1, 2 and 3: the yaw balance gives way to roll and pitch room; the heading
        # error reaches YAW_ERR_MAX (45 deg) after about 6.5 s and the reference is dragged
        return (
            lambda v: v.start_hover(10.0),
            {500: lambda v: v.set_failures(_stopped(1, 2, 3))},
            8000,
        )
    if name == "modes_and_landing":
        return (
            lambda v: (
                v.start_hover(4.0, FlightMode.LOITER),
                v.set_pilot(PilotInput(throttle=0.5)),
            ),
            {
                500: lambda v: v.set_pilot(
                    PilotInput(roll=0.6, pitch=-0.4, yaw=0.3, throttle=0.55)
                ),
                3000: lambda v: v.handle(SetMode(FlightMode.ALT_HOLD)),
                5000: lambda v: v.handle(SetMode(FlightMode.STABILIZE)),
                5001: lambda v: v.set_pilot(PilotInput(roll=-0.2, throttle=0.52)),
                7000: lambda v: v.handle(SetMode(FlightMode.RTL)),
                7500: lambda v: v.handle(SetMode(FlightMode.LAND)),
            },
            22000,
        )
    if name == "paper_gains_gusts":
        return (
            lambda v: (
                v.handle(SetParam("SIM_WIND_SPD", 8.0)),
                v.handle(SetParam("SIM_WIND_TURB", 10.0)),
                v.start_hover(10.0),
            ),
            {3000: lambda v: v.handle(GuidedTarget(pos_ned_m=(5.0, 5.0, -12.0)))},
            8000,
        )
    if name == "failsafes":
        # fence breach -> RTL and cleared; GCS heartbeat lost -> RTL; battery low -> RTL
        return (
            lambda v: (
                v.start_hover(10.0),
                v.handle(SetParam("FENCE_RADIUS", 12.0)),
                v.handle(SetParam("FS_GCS_ENABLE", 1.0)),
                v.handle(SetParam("FS_GCS_TIMEOUT", 0.5)),
            ),
            {
                10: lambda v: v.handle(GuidedTarget(pos_ned_m=(20.0, 0.0, -10.0))),
                7000: lambda v: v.handle(GcsHeartbeat()),  # lost 0.5 s later
                7700: lambda v: v.handle(GcsHeartbeat()),
                7701: lambda v: v.handle(SetMode(FlightMode.GUIDED)),
                9000: lambda v: v.handle(SetMode(FlightMode.GUIDED)),
                9001: lambda v: v.handle(
                    SetParam("BATT_LOW_MAH", round(v._remaining_mah() - 150.0))
                ),
            },
            12000,
        )
    if name == "mission":
        items = (
            MissionItem(1, MissionCommand.NAV_TAKEOFF, (0.0, 0.0, -6.0)),
            MissionItem(2, MissionCommand.DO_CHANGE_SPEED, param2=4.0),
            MissionItem(3, MissionCommand.NAV_WAYPOINT, (12.0, 0.0, -6.0), param1=1.0),
            MissionItem(4, MissionCommand.NAV_WAYPOINT, (12.0, 9.0, -5.0)),
            MissionItem(5, MissionCommand.NAV_LAND, (12.0, 9.0, 0.0)),
        )
        return (
            lambda v: (
                v.handle(UploadMission(items)),
                v.handle(SetMode(FlightMode.AUTO)),
                v.handle(Arm()),
            ),
            {},
            25000,
        )
    raise KeyError(name)


def _vehicle(params, autopilot, name):
    if name == "paper_gains_gusts":
        import dataclasses

        params = dataclasses.replace(
            params, autopilot=dataclasses.replace(params.autopilot, gain_set="paper")
        )
    v = Vehicle(params, seed=3, autopilot=autopilot)
    return v


@pytest.mark.parametrize(
    "name",
    [
        "takeoff_manoeuvres",
        "motor_failure",
        "recovery_and_deficit",
        "triple_yaw_gives_way",
        "modes_and_landing",
        "paper_gains_gusts",
        "failsafes",
        "mission",
    ],
)
def test_compiled_autopilot_flies_bit_for_bit_as_the_reference(params, name):
    setup, actions, ticks = _schedule(name)
    ref, fast = _vehicle(params, "python", name), _vehicle(params, "compiled", name)
    assert (ref.autopilot, fast.autopilot) == ("python", "compiled")
    for v in (ref, fast):
        setup(v)
    events = []
    for tick in range(ticks):
        act = actions.get(tick)
        answers = [act(v) for v in (ref, fast)] if act else None
        if answers:
            assert answers[0] == answers[1]
        ref.step()
        fast.step()
        if tick % 10 == 0 or ref._events or fast._events:
            assert ref.state_digest() == fast.state_digest(), f"{name}: tick {tick}"
        got = ref.drain_events(), fast.drain_events()
        assert got[0] == got[1]
        events += got[0]
    assert ref.telemetry() == fast.telemetry()
    kinds = {e.kind for e in events}
    # each flight did what it was meant to exercise
    want = {
        "takeoff_manoeuvres": {"liftoff"},
        "motor_failure": {"motor_failure_detected", "touchdown"},
        "recovery_and_deficit": {"motor_failure_detected", "motor_recovered", "thrust_deficit"},
        "triple_yaw_gives_way": {"motor_failure_detected"},
        "modes_and_landing": {"mode", "touchdown", "disarmed"},
        "paper_gains_gusts": set(),
        "failsafes": {
            "failsafe_fence",
            "failsafe_fence_cleared",
            "failsafe_gcs",
            "failsafe_gcs_cleared",
            "failsafe_battery",
        },
        "mission": {"mission_item_reached", "mission_complete", "touchdown", "disarmed"},
    }[name]
    assert want <= kinds, kinds
    if name == "motor_failure":
        assert fast.telemetry().motors_failed == (3, 9)
    if name == "paper_gains_gusts":
        assert fast.cascade.paper and abs(fast.truth.n - 5.0) < 2.0


def test_advance_is_n_steps(params):
    """Vehicle.advance(n) == n Vehicle.step() calls: takeoff (liftoff), gusts, a landing
    (touchdown, disarm), batches of every size, with both autopilots."""
    rng = random.Random(7)
    for autopilot in ("compiled", "python"):
        a = Vehicle(params, seed=1, autopilot=autopilot)
        b = Vehicle(params, seed=1, autopilot=autopilot)
        for v in (a, b):
            v.handle(SetParam("SIM_WIND_SPD", 4.0))
            v.handle(SetParam("SIM_WIND_TURB", 8.0))
            _takeoff(v)
        total = 0
        land_at = 9000 if autopilot == "compiled" else None
        while total < 34000:
            k = rng.choice((1, 2, 3, 4, 5, 7, 19, 20, 33, 250))
            if land_at is not None and total < land_at < total + k:
                k = land_at - total
            a.advance(k)
            for _ in range(k):
                b.step()
            total += k
            if total == land_at:
                assert a.handle(Land()) == b.handle(Land())
            assert a.tick == b.tick == total
            assert a.state_digest() == b.state_digest(), (autopilot, total)
            assert a.drain_events() == b.drain_events()
            if autopilot == "python" and total > 6000:
                break
        if autopilot == "compiled":
            assert not a.armed and a.plant.landed  # landed and disarmed
    for bad in (-1, 2.5, "4", None):
        with pytest.raises(ValueError, match="expected a whole number"):
            a.advance(bad)
    a.advance(np.int64(3))
    assert a.tick == total + 3


def test_hypot_is_cpythons_to_the_bit():
    rng = np.random.default_rng(5)
    mags = rng.choice([1e-310, 1e-200, 1e-8, 0.01, 1.0, 3.0, 100.0, 1e8, 1e307], size=(30000, 2))
    vals = rng.standard_normal((30000, 2)) * mags
    specials = [(0.0, 0.0), (-0.0, 3.0), (math.inf, 1.0), (1.0, -math.inf), (math.nan, 1.0),
                (3.0, 4.0), (5e-324, 5e-324), (1.7e308, 1.7e308)]  # fmt: skip
    s = np.zeros(kernel.S_SIZE)
    for x, y in [*map(tuple, vals.tolist()), *specials]:
        kernel.STEP(s, np.array([x, y]), kernel.OP_HYPOT, False, False)
        want = math.hypot(x, y)
        assert s[0] == want or (math.isnan(want) and math.isnan(s[0])), (x, y)


def test_the_reference_can_be_forced(params, monkeypatch):
    assert Vehicle(params).autopilot == "compiled"  # numba is a core dependency
    assert Vehicle(params, autopilot="python").autopilot == "python"
    monkeypatch.setenv("DODECA_AUTOPILOT", "python")
    assert Vehicle(params).autopilot == "python"
    monkeypatch.setenv("DODECA_AUTOPILOT", "fast")
    with pytest.raises(ValueError, match="compiled, python"):
        Vehicle(params)


def test_scenario_runs_agree_between_the_autopilots(params):
    """The scenario API (which advances between samples and scheduled items) gives the same
    trajectory with the compiled autopilot as with the reference, to the bit."""
    from sitl.vehicle.scenario import Failures, Scenario, Wind

    trajs = []
    for autopilot in ("python", "compiled"):
        sc = Scenario(params, vehicle=Vehicle(params, seed=2, autopilot=autopilot)).hover(10.0)
        sc.at(0.5, GuidedTarget(pos_ned_m=(8.0, 3.0, -11.0)))
        sc.at(2.013, Failures.stopped(5))
        sc.at(3.0, Wind((2.0, -1.0, 0.0)))
        trajs.append(sc.run(6.0, sample_hz=100.0))
    a, b = trajs
    for name in ("t_s", "pos_ned_m", "euler_rad", "motor_cmd_rad_s", "attitude_target_rad"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.events == b.events and a.events_of("motor_failure_detected")
    assert abs(a.pos_ned_m[-1, 0] - 8.0) < 1.0


def test_compiled_cascade_reads_as_the_reference_does(params):
    """What others read of the cascade (state for the digest, telemetry targets) is the same
    whether read through the reference's attribute code or the compiled cascade's own."""
    import struct

    from sitl.autopilot.control import Cascade

    v = Vehicle(params, autopilot="compiled")
    _takeoff(v)
    c = v.cascade
    for step in range(6):
        v.advance(1500)
        if step == 2:
            v.handle(GuidedTarget(vel_ned_m_s=(2.0, -1.0, 0.0)))  # no position target
        if step == 4:
            v.handle(SetMode(FlightMode.LAND))
        a, b = Cascade.state(c), c.state()
        assert struct.pack(f"{len(a)}d", *a) == struct.pack(f"{len(b)}d", *b)
        assert Cascade.telemetry_targets(c) == c.telemetry_targets()


def test_compiled_autopilot_on_the_reference_plant(params):
    """The compiled autopilot also flies the pure-Python plant (it reads the state list), to the
    bit as the reference autopilot does."""
    a = Vehicle(params, autopilot="python")  # the one plant model (issue 14)
    b = Vehicle(params, autopilot="compiled")
    for v in (a, b):
        v.start_hover(10.0)
        v.handle(GuidedTarget(pos_ned_m=(2.0, 1.0, -10.5)))
        v.advance(1500)
    assert a.state_digest() == b.state_digest()
    assert b.truth.n > 0.05  # it moved towards the target
