"""The autopilot kernel (sitl.autopilot.kernel), the one implementation of the cascade, the
allocator and the motor monitor: its functions against independent oracles (analytic PID
outputs, the square-root controller's formula, the effectiveness matrix, the monitor's rule
counted out), the same flights run uncompiled (NUMBA_DISABLE_JIT=1, in a subprocess) within
1e-9, and Vehicle.advance against Vehicle.step (the full state digest, tick by tick).

Run as a script (`python test_autopilot_kernel.py NAME TICKS`) it flies one schedule and prints
its trajectory as JSON: the uncompiled half of the comparison.
"""

import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pinned import on_truth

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
from sitl.physics.layout import X_MOTOR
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


def _vehicle(params, name):
    params = on_truth(params)  # about the kernel compiled or not, flown from boot: the truth
    if name == "paper_gains_gusts":
        import dataclasses

        params = dataclasses.replace(
            params, autopilot=dataclasses.replace(params.autopilot, gain_set="paper")
        )
    return Vehicle(params, seed=3)


def fly(params, name, ticks=None):
    """Fly schedule `name` for `ticks` ticks (its own length when None): (the kernel's state
    array and the plant's position, velocity and attitude every 10 ticks, the events' kinds)."""
    setup, actions, n = _schedule(name)
    n = n if ticks is None else ticks
    v = _vehicle(params, name)
    setup(v)
    rows, kinds = [], []
    for tick in range(n):
        act = actions.get(tick)
        if act:
            act(v)
        v.step()
        if tick % 10 == 0:
            x = v.sample()
            rows.append([*x.pos_ned_m, *x.vel_ned_m_s, *x.q_body_to_ned, *x.motor_cmd_rad_s])
        kinds += [str(e.kind) for e in v.drain_events()]
    return {"s": v.cascade.s.tolist(), "rows": rows, "kinds": kinds, "v": v}


#: (schedule, ticks) flown both compiled and uncompiled: long enough to go through what each
#: exercises (a detection and the reconfiguration, a mode change, the paper gains with gusts)
UNCOMPILED = [
    ("takeoff_manoeuvres", 2500),
    ("motor_failure", 1800),
    ("recovery_and_deficit", 3000),
    ("modes_and_landing", 3200),
    ("paper_gains_gusts", 3400),
]


@pytest.mark.slow
@pytest.mark.parametrize("name, ticks", UNCOMPILED)
def test_uncompiled_kernel_flies_as_the_compiled_one(params, name, ticks):
    """The same functions run as plain Python (NUMBA_DISABLE_JIT=1) give the same flight within
    1e-9 (relative to the size of each value, or absolute below 1): numba compiles the same
    arithmetic, only libm and rounding of fused operations may differ in the last bits."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run(
        [sys.executable, "-W", "ignore", str(Path(__file__)), name, str(ticks)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=True,
    )
    slow = json.loads(out.stdout)
    fast = fly(params, name, ticks)
    assert slow["kinds"] == fast["kinds"]
    for a, b in ((slow["s"], fast["s"]), *zip(slow["rows"], fast["rows"], strict=True)):
        a, b = np.array(a), np.array(b)
        fin = np.isfinite(b)
        assert np.array_equal(fin, np.isfinite(a)), name
        np.testing.assert_allclose(a[fin], b[fin], rtol=1e-9, atol=1e-9, err_msg=name)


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
def test_each_flight_does_what_it_exercises(params, name):
    """Each schedule flies to its end and goes through what it is meant to exercise (the events
    of detection, recovery, thrust deficit, failsafes, mission progress)."""
    got = fly(params, name)
    v, kinds = got["v"], set(got["kinds"])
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
    assert all(math.isfinite(w) for w in v.motor_cmd_rad_s)
    if name == "motor_failure":
        assert v.telemetry().motors_failed == (3, 9)
    if name == "paper_gains_gusts":
        assert v.cascade.paper and abs(v.truth.n - 5.0) < 2.0
    if name == "takeoff_manoeuvres":  # the velocity target of tick 17000 is being flown
        assert v.truth.vn == pytest.approx(3.0, abs=0.3) and v.truth.ve == pytest.approx(
            2.0, abs=0.3
        )


def test_advance_is_n_steps(params):
    """Vehicle.advance(n) == n Vehicle.step() calls: takeoff (liftoff), gusts, a landing
    (touchdown, disarm), batches of every size."""
    rng = random.Random(7)
    a = Vehicle(params, seed=1)
    b = Vehicle(params, seed=1)
    for v in (a, b):
        v.handle(SetParam("SIM_WIND_SPD", 4.0))
        v.handle(SetParam("SIM_WIND_TURB", 8.0))
        _takeoff(v)
    total = 0
    land_at = 9000
    while total < 34000:
        k = rng.choice((1, 2, 3, 4, 5, 7, 19, 20, 33, 250))
        if total < land_at < total + k:
            k = land_at - total
        a.advance(k)
        for _ in range(k):
            b.step()
        total += k
        if total == land_at:
            assert a.handle(Land()) == b.handle(Land())
        assert a.tick == b.tick == total
        assert a.state_digest() == b.state_digest(), total
        assert a.drain_events() == b.drain_events()
    assert not a.armed and a.plant.landed  # landed and disarmed
    for bad in (-1, 2.5, "4", None):
        with pytest.raises(ValueError, match="expected a whole number"):
            a.advance(bad)
    a.advance(np.int64(3))
    assert a.tick == total + 3


@pytest.mark.physics  # the kernel alone (no Vehicle): also run uncompiled
def test_pid_gives_the_analytic_outputs():
    """kernel.pid_update on a block: P, I (rectangular, clamped, held while saturated), D on
    measurement (none on the first call), feed-forward and the output limit, by hand."""
    c = np.zeros(kernel.P_SIZE)
    c[kernel.P_KP], c[kernel.P_KI], c[kernel.P_KD] = 2.0, 10.0, 0.5
    c[kernel.P_IMAX], c[kernel.P_OUT] = 0.3, 100.0
    dt = 0.004
    # first call: 2 e + 10 e dt, no derivative
    assert kernel.pid_update(c, 1.0, 0.0, dt, 0.0, False, False) == pytest.approx(2.0 + 0.04)
    # second: the measurement moved by 0.1 -> D = -0.5 * 0.1 / dt; integral 0.08
    out = kernel.pid_update(c, 1.0, 0.1, dt, 0.25, False, False)
    assert out == pytest.approx(0.25 + 2.0 * 0.9 + 0.04 + 0.036 - 0.5 * 0.1 / dt)
    # held high: a positive error does not grow the integrator
    integ = c[kernel.P_INTEG]
    kernel.pid_update(c, 1.0, 0.1, dt, 0.0, True, False)
    assert c[kernel.P_INTEG] == integ
    for _ in range(1000):  # clamped at IMAX
        kernel.pid_update(c, 1.0, 0.1, dt, 0.0, False, False)
    assert c[kernel.P_INTEG] == 0.3
    c[kernel.P_KP] = 1e6  # the output limit
    assert kernel.pid_update(c, 1.0, 0.1, dt, 0.0, False, False) == 100.0


@pytest.mark.physics  # the kernel alone (no Vehicle): also run uncompiled
def test_sqrt_controller_formula():
    """p e within accel / p^2 of the target, sqrt(2 a (|e| - a / 2p^2)) beyond, at most |e|/dt."""
    p, a, dt = 2.0, 4.0, 0.02
    for err in (-5.0, -1.0, -0.5, 0.0, 0.3, 1.0, 7.5):
        lin = a / p**2
        want = (
            p * err
            if abs(err) <= lin
            else math.copysign(math.sqrt(2 * a * (abs(err) - lin / 2)), err)
        )
        want = max(-abs(err) / dt, min(abs(err) / dt, want))
        assert kernel.sqrt_controller(err, p, a, dt) == pytest.approx(want, rel=1e-12, abs=1e-15)


@pytest.mark.physics  # the kernel alone (no Vehicle): also run uncompiled
def test_allocation_reproduces_the_asked_wrench(params):
    """kernel.allocate: with no rotor at a limit the commanded speeds give back the asked thrust
    and moments through the effectiveness matrix, with and without a failed rotor."""
    from sitl.autopilot.allocator import Allocator
    from sitl.physics.airframe import effectiveness_with_stopped

    mg = params.vehicle.mass_kg * params.environment.gravity_m_s2
    for failed in (frozenset(), frozenset({4})):
        alloc = Allocator(params, 0.15, 0.98)
        alloc.set_failed(failed)
        s = alloc._s
        b, k = effectiveness_with_stopped(params, failed)
        for demand in ((mg, 300.0, -200.0, 50.0), (0.9 * mg, -150.0, 0.0, -40.0)):
            kernel.allocate(s, *demand)
            w = s[kernel.S_CMD : kernel.S_CMD + 12]
            t = np.array([0.0 if i in failed else k[i] * w[i] ** 2 for i in range(12)])
            assert not (alloc.sat_rp or alloc.sat_yaw or alloc.sat_hi or alloc.sat_lo)
            np.testing.assert_allclose(b @ t, demand, rtol=1e-9, atol=1e-6)
            for i in failed:
                assert w[i] == alloc.w_min  # the probe


def _monitor(params):
    from sitl.autopilot.control import Cascade
    from sitl.autopilot.motors import MotorMonitor

    c = Cascade(params, params.autopilot)
    return c, MotorMonitor(c.s, params.autopilot.mot_fail_err, params.autopilot.mot_fail_time)


def _checks_to_hold(hold_s, dt):
    """How many checks a condition must hold: the timer adds dt per check from the second."""
    timer, n = 0.0, 0
    while timer < hold_s:
        timer += dt
        n += 1
    return n


@pytest.mark.physics  # the kernel alone (no Vehicle): also run uncompiled
def test_monitor_detects_a_shortfall_and_a_recovery(params):
    """The monitor's rule, counted out: a rotor far below its command and not spinning up is
    found failed after MOT_FAIL_TIME of checks (the first check only primes it); a rotor just
    short, or spinning up, is not; a failed rotor that holds its probe steady is healthy again
    after MOT_FAIL_TIME."""
    c, mon = _monitor(params)
    dt, hold = c.dt, params.autopilot.mot_fail_time
    s = c.s
    x = np.zeros(26)
    x[6] = 1.0  # level
    s[kernel.S_CMD : kernel.S_CMD + 12] = 400.0
    x[X_MOTOR : X_MOTOR + 12] = 400.0
    x[X_MOTOR + 3] = 300.0  # rotor 4 short by 100 rad/s, steady
    x[X_MOTOR + 5] = 400.0 - 0.5 * params.autopilot.mot_fail_err * 400.0  # just short
    n = _checks_to_hold(hold, dt)
    assert mon.check(x) == ([], [])  # primes
    for _ in range(n - 1):
        assert mon.check(x) == ([], [])
    assert mon.check(x) == ([3], [])
    assert mon.failed == {3}
    # spinning up (more than 20 rad/s^2) is not a failure
    c2, mon2 = _monitor(params)
    c2.s[kernel.S_CMD : kernel.S_CMD + 12] = 400.0
    y = x.copy()
    y[X_MOTOR + 3] = 100.0
    for _ in range(3 * n):
        y[X_MOTOR + 3] += 30.0 * dt * 2.0
        assert mon2.check(y) == ([], [])
    # the failed rotor holds its probe command: healthy again after the hold time
    probe = 0.15 * params.rotor.max_speed_rad_s
    s[kernel.S_CMD + 3] = probe
    x[X_MOTOR + 3] = probe
    assert mon.check(x) == ([], [])  # the speed jumped to the probe: not steady yet
    for _ in range(n - 1):
        assert mon.check(x) == ([], [])
    assert mon.check(x) == ([], [3])
    assert mon.failed == set()
    # disarmed or on the ground (not active): no check
    s[kernel.S_CMD + 3] = 400.0
    x[X_MOTOR + 3] = 0.0
    for _ in range(3 * n):
        assert mon.check(x, active=False) == ([], [])


def test_telemetry_targets_read_the_setpoints(params):
    """The cascade's telemetry targets and state, read from the kernel's array at once, are
    what its named attributes hold (the flight modes write those)."""
    from sitl.autopilot.control import XyMode, ZMode

    v = Vehicle(params)
    _takeoff(v)
    c = v.cascade
    for step in range(6):
        v.advance(1500)
        if step == 2:
            v.handle(GuidedTarget(vel_ned_m_s=(2.0, -1.0, 0.0)))  # no position target
        if step == 4:
            v.handle(SetMode(FlightMode.LAND))
        target, att = c.telemetry_targets()
        assert att == (c.ref_roll.x, c.ref_pitch.x, c.ref_yaw.x)
        if c.xy_mode is XyMode.POSITION:
            tn, te = c.pos_target if c.pos_target is not None else (c.ref_xy.n, c.ref_xy.e)
            up = c.alt_cmd if c.z_mode is ZMode.ALTITUDE else c.ref_z.x
            assert target == (tn, te, -up)
        else:
            assert target is None
        st = c.state()
        assert st[:3] == (c.ref_z.x, c.ref_z.v, c.ref_z.a)
        assert st[-3:] == (float(c.xy_mode), float(c.z_mode), float(c.yaw_mode))


def test_the_environment_picks_no_autopilot(params, monkeypatch):
    """There is one autopilot: DODECA_AUTOPILOT is gone and changes nothing."""
    a = Vehicle(params, seed=1)
    monkeypatch.setenv("DODECA_AUTOPILOT", "python")
    b = Vehicle(params, seed=1)
    for v in (a, b):
        v.start_hover(10.0)
        v.advance(500)
    assert a.state_digest() == b.state_digest() and b.autopilot == "compiled"
    with pytest.raises(TypeError):
        Vehicle(params, autopilot="python")


if __name__ == "__main__":
    from sitl import load_params

    got = fly(load_params(), sys.argv[1], int(sys.argv[2]))
    del got["v"]
    print(json.dumps(got))
