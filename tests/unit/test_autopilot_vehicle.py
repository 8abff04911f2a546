"""The Vehicle's modes, arming and GUIDED flight, closed loop on the full nonlinear plant."""

import math

import numpy as np
import pytest
from pinned import on_truth

from sitl.geo import Home
from sitl.inputs import (
    Arm,
    Disarm,
    FlightMode,
    GuidedTarget,
    Land,
    PilotInput,
    Result,
    SetHome,
    SetMode,
    SetParam,
    Takeoff,
)
from sitl.vehicle.facade import LandedState, SystemStatus, Vehicle


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about something else and fly from boot (pinned.py)."""
    return on_truth(params)


def run_until(v, cond, limit_s):
    """Step until cond(v) holds, at most limit_s of sim time; return the sim time it took."""
    n = int(limit_s * v.params.rates.physics_hz)
    for k in range(n):
        if cond(v):
            return k / v.params.rates.physics_hz
        v.step()
    return math.inf


def test_boots_disarmed_in_stabilize(params):
    v = Vehicle(params)
    t = v.telemetry()
    assert t.mode is FlightMode.STABILIZE and not t.armed
    assert t.landed_state is LandedState.ON_GROUND and t.system_status is SystemStatus.STANDBY
    assert t.armable


def test_arming_refusals_carry_reasons(params):
    v = Vehicle(params)
    v.set_pilot(PilotInput(throttle=0.6))
    r = v.handle(Arm())
    assert r.result is Result.DENIED and r.reason == "Arm: throttle not low"
    assert not v.telemetry().armable
    v.set_pilot(PilotInput(throttle=0.0))
    assert v.handle(Arm()).ok
    assert v.handle(Disarm()).ok
    assert v.handle(SetMode(FlightMode.LAND)).ok
    r = v.handle(Arm())
    assert r.result is Result.DENIED and "LAND" in r.reason
    assert v.handle(SetMode(FlightMode.GUIDED)).ok
    assert v.handle(SetParam("BATT_LOW_MAH", -5.0)).result is Result.DENIED  # below its range
    assert v.handle(SetParam("BATT_LOW_MAH", 170000.0)).ok
    v.step()
    r = v.handle(Arm())
    assert r.result is Result.DENIED and r.reason == "Arm: battery below reserve"
    assert v.handle(SetMode(FlightMode.AUTO)).reason == "Mode AUTO: no mission"


def test_takeoff_refused_when_disarmed_or_in_stabilize(params):
    v = Vehicle(params)
    r = v.handle(Takeoff(10.0))
    assert r.result is Result.FAILED and "STABILIZE" in r.reason
    v.handle(SetMode(FlightMode.GUIDED))
    assert v.handle(Takeoff(10.0)).reason == "Takeoff: not armed"


def test_guided_takeoff_move_land_disarm(params):
    v = Vehicle(params)
    assert v.handle(SetMode(FlightMode.GUIDED)).ok
    assert v.handle(Arm()).ok  # no pilot input at all: a scripted vehicle arms in GUIDED
    assert v.handle(Takeoff(10.0)).ok
    assert v.telemetry().system_status is SystemStatus.ACTIVE
    took = run_until(v, lambda v: abs(-v.truth.d - 10.0) < 0.1, 12.0)
    assert took < 10.0
    peak = 0.0
    for _ in range(3000):
        v.step()
        peak = max(peak, -v.truth.d)
    assert peak < 10.2 and abs(-v.truth.d - 10.0) < 0.05
    assert v.handle(GuidedTarget(pos_ned_m=(10.0, 5.0, -12.0))).ok
    run_until(v, lambda v: False, 12.0)
    t = v.truth
    assert math.hypot(t.n - 10.0, t.e - 5.0) < 0.3 and abs(-t.d - 12.0) < 0.2
    assert v.handle(Land()).ok and v.mode is FlightMode.LAND
    v.drain_events()
    landed = run_until(v, lambda v: v.plant.landed, 40.0)
    assert landed < 40.0
    events = v.drain_events()
    touchdown = [e for e in events if e.kind == "touchdown"]
    assert touchdown and touchdown[0].value <= 0.6  # LAND_SPEED 0.5 m/s
    assert v.armed
    took = run_until(v, lambda v: not v.armed, 5.0)
    assert 2.9 < took < 3.2  # automatic disarm 3 s after landing
    assert [e.kind for e in v.drain_events()] == ["disarmed"]


def test_disarm_in_flight_refused(params):
    v = Vehicle(params)
    v.start_hover(10.0)
    r = v.handle(Disarm())
    assert r.result is Result.DENIED and r.reason == "Disarm: vehicle flying"
    assert v.handle(Disarm(force=True)).ok


def test_set_param_validates_and_applies_next_tick(params):
    v = Vehicle(params)
    names = [p.name for p in v.param_table()]
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    for needed in (
        "ATC_RAT_RLL_P",
        "PSC_POSZ_P",
        "MOT_THST_HOVER",
        "RC_OVERRIDE_TIME",
        "SYSID_MYGCS",
        "SIM_MOT_FAIL",
        "SIM_WIND_SPD",
        "SIM_WIND_DIR",
        "SIM_WIND_TURB",
        "FS_THR_ENABLE",
    ):
        assert needed in names
    assert v.handle(SetParam("NO_SUCH_PARAM", 1.0)).result is Result.UNSUPPORTED
    assert v.handle(SetParam("ANGLE_MAX", math.nan)).result is Result.DENIED
    assert v.handle(SetParam("ANGLE_MAX", math.inf)).result is Result.DENIED
    assert v.handle(SetParam("FS_THR_ENABLE", 1.5)).result is Result.DENIED
    assert v.handle(SetParam("ANGLE_MAX", 15.0)).ok
    assert v.get_param("ANGLE_MAX") == 15.0
    assert v.ap.angle_max == 20.0  # not yet: at the next tick
    v.step()
    assert v.ap.angle_max == 15.0


@pytest.mark.parametrize("bad", [math.nan, -1.0, 1e9])
def test_takeoff_bad_altitude_refused(params, bad):
    v = Vehicle(params)
    v.handle(SetMode(FlightMode.GUIDED))
    v.handle(Arm())
    if math.isnan(bad):
        with pytest.raises(ValueError):
            Takeoff(bad)
        return
    assert v.handle(Takeoff(bad)).result is Result.FAILED


def test_guided_velocity_target_is_flown_then_times_out(params):
    from sitl.vehicle.scenario import Scenario

    sc = Scenario(params).hover(10.0)
    sc.at(0.5, GuidedTarget(vel_ned_m_s=(0.0, 3.0, 0.0)))  # 3 m/s east, refreshed once
    sc.at(2.5, GuidedTarget(vel_ned_m_s=(0.0, 3.0, 0.0)))
    tr = sc.run(12.0, sample_hz=50)
    ve = tr.vel_ned_m_s[:, 1]
    assert ve[tr.at(5.0)] == pytest.approx(3.0, abs=0.15)
    assert max(ve) < 3.3  # at most 10 % over
    lean = np.degrees(np.abs(tr.euler_rad[:, :2])).max()
    assert lean <= params.autopilot.angle_max
    # GUID_TIMEOUT = 3 s after the last target: stops and holds
    assert abs(ve[tr.at(6.0)]) < 3.0 and np.max(np.abs(ve[tr.window(9.0, 12.0)])) < 0.1
    assert min(ve[tr.window(5.5, 12.0)]) > -0.3  # no big swing back
    assert abs(tr.altitude_m[-1] - 10.0) < 0.1


def test_armed_idle_on_the_ground_disarms_after_disarm_idle(params):
    v = Vehicle(params)
    v.handle(SetMode(FlightMode.GUIDED))
    assert v.handle(Arm()).ok
    took = run_until(v, lambda v: not v.armed, 12.0)
    assert 9.9 < took < 10.1  # DISARM_IDLE, not the 3 s after a touchdown


def test_the_per_tick_sample_is_the_telemetrys_state(params):
    """Vehicle.sample(): the tick, the mode and arming, the commands and attitude targets in
    effect and the plant's state (its PlantState attributes by name), as telemetry() has them."""
    from sitl.physics.plant import PlantState

    v = Vehicle(params)
    v.handle(SetMode(FlightMode.GUIDED))
    v.handle(Arm())
    v.handle(Takeoff(5.0))
    v.advance(3001)
    s, t = v.sample(), v.telemetry()
    assert (s.tick, s.time_us) == (3001, v.time_us)
    assert s.mode is FlightMode.GUIDED and s.armed and not s.landed
    assert s.plant == t.plant and isinstance(s.plant, PlantState)
    for name in PlantState.__dataclass_fields__:
        assert getattr(s, name) == getattr(s.plant, name), name
    assert s.motor_cmd_rad_s == tuple(t.motor_cmd_rad_s)
    assert s.attitude_target_rad == tuple(t.attitude_target_rad)
    assert -s.pos_ned_m[2] > 1.0  # climbing


def test_the_vehicle_is_a_facade():
    """Vehicle (sitl/vehicle/facade.py) stays a facade: at most 400 lines and 40 methods; the
    concepts live in the modules beside it."""
    import inspect
    from pathlib import Path

    import sitl.vehicle.facade as facade

    assert len(Path(facade.__file__).read_text().splitlines()) <= 400
    methods = [n for n, f in vars(Vehicle).items() if inspect.isfunction(f)]
    assert len(methods) <= 40, methods


def test_the_home_in_degrees_is_on_the_one_tangent_plane(params):
    """The telemetry's home (lat, lon, alt) converts back to the home's local NED on the
    tangent plane the bridge uses (sitl.geo, WGS-84 radii): one conversion, not two earths."""
    v = Vehicle(params)
    home = params.home
    plane = Home(home.lat_deg, home.lon_deg, home.alt_m)
    for ned in ((0.0, 0.0, 0.0), (250.0, -400.0, -30.0), (-1200.0, 900.0, 5.0)):
        assert v.handle(SetHome(ned)).result is Result.ACCEPTED
        t = v.telemetry()
        back = plane.to_ned(t.home_lat_deg, t.home_lon_deg, t.home_alt_m)
        assert math.dist(back, ned) < 1e-6, (ned, back)
