"""The ground under the plant: landing gear, ground effect, touchdowns that tip over.

Oracles: Cheeseman & Bennett's T_IGE / T_OGE = 1/(1 - (R/4z)^2) at constant power (airframe
reference 4.3: from z/R = 0.5, capped at 1.3), the gear geometry of the parameter file, free fall.
"""

import math
from dataclasses import replace

import pytest

from sitl import FailureKind, Plant, RotorFailure, hover_trim
from sitl.inputs import Severity
from sitl.physics.core import NumbaKernel
from sitl.vehicle.facade import Vehicle

KERNELS = {"numba": NumbaKernel}  # the one (compiled) model; uncompiled: -m physics
STOPPED = [RotorFailure(FailureKind.STOPPED)] * 12


def cheeseman_bennett(z_m, radius_m, cap=1.3):
    """T_IGE / T_OGE at hub height z: the formula from z/R = 0.5 (below: its value there),
    capped."""
    z = max(z_m, 0.5 * radius_m)
    return min(cap, 1.0 / (1.0 - (radius_m / (4.0 * z)) ** 2))


def hub_heights(params, alt_m):
    """Level vehicle, CG alt_m above its landed height: upper and lower hub heights (m)."""
    g = params.geometry
    return g.gear_height_m + alt_m - g.upper_rotor_z_m, g.gear_height_m + alt_m - g.lower_rotor_z_m


def _plant(params, kernel, alt_m, speeds, volts=None):
    plant = Plant(params, kernel=KERNELS[kernel]())
    plant.reset((0.0, 0.0, -alt_m), motor_speed_rad_s=speeds, motor_voltage_v=volts)
    return plant


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_the_landed_vehicle_stands_on_its_gear(params, kernel):
    plant = Plant(params, kernel=KERNELS[kernel]())
    s = plant.state()
    assert s.landed and s.pos_ned_m[2] == 0.0  # altitude 0 at home, as telemetry reads it
    up, low = hub_heights(params, 0.0)
    assert (up, low) == pytest.approx((1.50, 1.20), abs=1e-12)  # ref 4.3: 1.2-1.5 m above the skids
    assert plant.rotor_heights_m() == pytest.approx((up,) * 6 + (low,) * 6, abs=1e-12)
    # Spun up on the ground (not enough to lift), each rotor feels the ground from its own hub
    trim = hover_trim(params, alt_m=0.0)
    slow = [0.8 * w for w in trim.speed_rad_s]
    plant.reset(motor_speed_rad_s=slow, motor_voltage_v=[0.8 * v for v in trim.voltage_v])
    on_ground = plant.state().rotor_thrust_n
    high = _plant(params, kernel, 1.0e6, slow).state().rotor_thrust_n
    r = 0.5 * params.geometry.rotor_diameter_m
    for i in range(12):
        k = cheeseman_bennett(up if i < 6 else low, r)
        assert on_ground[i] / high[i] == pytest.approx(k, rel=1e-9)
    assert plant.state().landed


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize(
    "gear_m, alt_m", [(1.05, 0.0), (1.05, 0.5), (1.05, 3.0), (0.3, 0.0), (0.1, 0.05)]
)
def test_ground_effect_per_rotor_is_cheeseman_bennett_at_constant_power(
    params, kernel, gear_m, alt_m
):
    # The same rotor speed and drag torque (the same shaft power) in and out of ground effect:
    # the thrust ratio is the formula of the hub's own height. The short gears reach z/R < 0.5
    # (held at the z/R = 0.5 value) and the 1.3 cap.
    p = replace(params, geometry=replace(params.geometry, gear_height_m=gear_m))
    trim = hover_trim(p, alt_m=100.0)
    near = _plant(p, kernel, alt_m, trim.speed_rad_s, trim.voltage_v)
    far = _plant(p, kernel, 1.0e5, trim.speed_rad_s, trim.voltage_v)
    a, b = near.outputs(), far.outputs()
    r = 0.5 * p.geometry.rotor_diameter_m
    up, low = hub_heights(p, alt_m)
    for i in range(12):
        z = up if i < 6 else low
        assert a.torque_nm[i] == b.torque_nm[i]  # same speed, same torque: same power
        assert a.thrust_n[i] / b.thrust_n[i] == pytest.approx(cheeseman_bennett(z, r), rel=2e-3)
    if gear_m == 0.1:  # the lower hubs 0.30 m up (z/R = 0.39): held at the cap
        assert a.thrust_n[6] / b.thrust_n[6] == pytest.approx(1.3, rel=1e-9)


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_hover_speed_near_the_ground_matches_the_formula(params, kernel):
    # Out of ground effect the vehicle hangs on the OGE trim speeds w_i. Near the ground, the
    # same speed shape scaled by s hangs the vehicle where sum_i k(z_i) T_i s^2 = m g, i.e.
    # s = (sum_i k(z_i) T_i / m g)^-1/2 with T_i the OGE trim thrusts (k of each hub's height).
    alt_m = 0.25  # gear 0.25 m above the ground: hubs at 1.70 and 1.40 m (z/R = 2.2 and 1.8)
    oge = hover_trim(params, alt_m=1.0e5)
    far = _plant(params, kernel, 1.0e5, oge.speed_rad_s, oge.voltage_v)
    thrust_oge = far.outputs().thrust_n
    weight = params.vehicle.mass_kg * params.environment.gravity_m_s2
    assert sum(thrust_oge) == pytest.approx(weight, rel=1e-9)
    r = 0.5 * params.geometry.rotor_diameter_m
    up, low = hub_heights(params, alt_m)
    k = [cheeseman_bennett(up if i < 6 else low, r) for i in range(12)]
    s_formula = (sum(ki * t for ki, t in zip(k, thrust_oge, strict=True)) / weight) ** -0.5

    def climb_accel(s):
        speeds = [s * w for w in oge.speed_rad_s]
        return -_plant(params, kernel, alt_m, speeds).state().accel_ned_m_s2[2]

    lo, hi = 0.9, 1.0  # bisection on the plant's own vertical acceleration
    assert climb_accel(lo) < 0.0 < climb_accel(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if climb_accel(mid) < 0.0 else (lo, mid)
    s_plant = 0.5 * (lo + hi)
    assert s_plant == pytest.approx(s_formula, rel=2e-3)
    assert s_plant < 0.995  # a real saving: about 1 % less speed, 3 % less shaft power
    # and it does hang there, speed-controlled through its ESCs, for 0.5 s
    trim_near = hover_trim(params, alt_m=alt_m)
    plant = _plant(params, kernel, alt_m, trim_near.speed_rad_s, trim_near.voltage_v)
    for _ in range(500):
        plant.step(trim_near.speed_rad_s)
    st = plant.state()
    assert abs(st.pos_ned_m[2] + alt_m) < 1e-3 and not st.landed
    ratios = [a / b for a, b in zip(trim_near.speed_rad_s, oge.speed_rad_s, strict=True)]
    mean_ratio = sum(ratios) / 12
    assert mean_ratio == pytest.approx(s_formula, rel=2e-3)


def _drop(params, kernel, alt_m, roll_deg=0.0, vel_frd=(0.0, 0.0, 0.0)):
    """Rotors stopped, released at rest from CG height -alt_m: run until it has landed."""
    plant = Plant(params, kernel=KERNELS[kernel]())
    plant.reset((0.0, 0.0, -alt_m), (math.radians(roll_deg), 0.0, 0.3), vel_frd)
    plant.set_failures(STOPPED)
    events = []
    for _ in range(3000):
        plant.step([0.0] * 12)
        events += plant.drain_events()
        if plant.landed:
            break
    return plant, events


def _gear_drop(params, roll_rad):
    """How far the low skid hangs below the level gear plane at a bank (m): track / 2 sin phi
    - h (1 - cos phi)."""
    g = params.geometry
    half_track = 0.5 * g.gear_track_m
    return half_track * math.sin(abs(roll_rad)) - g.gear_height_m * (1 - math.cos(roll_rad))


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_a_banked_touchdown_lands_on_its_low_skid_and_settles_level(params, kernel):
    roll = math.radians(20.0)  # below the tip-over limit
    plant, events = _drop(params, kernel, 0.5, 20.0)
    touch = [e for e in events if e.kind == "touchdown"]
    assert [e.kind for e in events] == ["touchdown"]
    # The low skid touches when the CG has fallen to -drop: free fall time sqrt(2 d / g)
    fall_m = 0.5 - _gear_drop(params, roll)
    g = params.environment.gravity_m_s2
    assert touch[0].time_us * 1e-6 == pytest.approx(math.sqrt(2 * fall_m / g), abs=2e-3)
    assert touch[0].value == pytest.approx(math.sqrt(2 * g * fall_m), rel=0.01)
    s = plant.state()
    assert s.landed and s.pos_ned_m[2] == 0.0
    assert abs(s.euler_rad[0]) < 1e-12 and abs(s.euler_rad[1]) < 1e-12
    assert s.euler_rad[2] == pytest.approx(0.3, abs=1e-9)  # levelled about its heading


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_a_tipped_touchdown_is_a_crash_held_at_its_attitude(params, kernel):
    roll = math.radians(50.0)  # beyond tipover_bank_deg = 37
    plant, events = _drop(params, kernel, 0.5, 50.0)
    assert [e.kind for e in events] == ["touchdown", "crash"]
    crash = events[1]
    assert crash.value == pytest.approx(50.0, abs=0.5)  # tilt at contact (deg)
    assert crash.detail.startswith("tipped over: bank 50.0 deg > 37")
    s = plant.state()
    assert s.landed and s.vel_ned_m_s == (0.0, 0.0, 0.0)
    assert s.euler_rad[0] == pytest.approx(roll, abs=1e-3)  # not levelled
    assert s.pos_ned_m[2] == pytest.approx(-_gear_drop(params, roll), abs=1e-9)  # on its low skid
    for _ in range(500):  # and it stays there
        plant.step([0.0] * 12)
    assert plant.state().euler_rad[0] == pytest.approx(roll, abs=1e-3)
    assert plant.drain_events() == []


@pytest.mark.physics
@pytest.mark.parametrize("kernel", KERNELS)
def test_a_fast_sideways_touchdown_is_a_crash(params, kernel):
    # level, 4 m/s across the skids (body y, at yaw 0.3 rad), above tipover_side_speed_m_s = 3.2
    _, events = _drop(params, kernel, 0.2, 0.0, (0.0, 4.0, 0.0))
    assert [e.kind for e in events] == ["touchdown", "crash"]
    detail = events[1].detail  # (body drag takes a little of the 4 m/s on the way down)
    assert detail.startswith("tipped over: sideways 3.9") and detail.endswith(" m/s > 3.2")
    # and along the skids it slides out: no crash
    _, events = _drop(params, kernel, 0.2, 0.0, (4.0, 0.0, 0.0))
    assert [e.kind for e in events] == ["touchdown"]


def test_a_vehicle_that_tips_over_at_touchdown_stops_its_motors_and_disarms(params):
    v = Vehicle(params)
    v.start_hover(2.0)
    trim = hover_trim(params, alt_m=0.5)
    # knocked to a 45 deg bank just above the ground, sinking at 2.5 m/s (NED, straight down):
    # the attitude loop cannot level it in the 0.1 s left
    bank = math.radians(45.0)
    v.plant.reset(
        (0.0, 0.0, -0.5),
        (bank, 0.0, 0.0),
        (0.0, 2.5 * math.sin(bank), 2.5 * math.cos(bank)),
        motor_speed_rad_s=trim.speed_rad_s,
        motor_voltage_v=trim.voltage_v,
    )
    v.reset_estimator()  # the teleport: the estimate (AHRS_EKF_TYPE 3) starts at the new state
    v.refresh_truth()
    v.drain_events()
    v.run(2.0)
    events = v.drain_events()
    kinds = [e.kind for e in events]
    assert "touchdown" in kinds and "crash" in kinds and "disarmed" in kinds
    crash = next(e for e in events if e.kind == "crash")
    assert crash.text == "Crash: tipped over" and crash.severity is Severity.CRITICAL
    assert crash.value > params.vehicle.tipover_bank_deg
    disarmed = next(e for e in events if e.kind == "disarmed")
    assert disarmed.time_us - crash.time_us <= 4000  # within the autopilot tick
    assert not v.armed and v.motor_cmd_rad_s == [0.0] * 12
    assert max(v.plant.state().motor_speed_rad_s) < 5.0  # spun down in the 2 s
    assert v.plant.landed
    v.refresh_truth()
    assert v.prearm_failure() == "Arm: not level"  # it lies tipped: no arming without force


@pytest.mark.parametrize(
    "body, key, expected",
    [
        ("[motor]\nesc_efficiency = 0.0\n", "motor.esc_efficiency", "(0, 1]"),
        ("[motor]\nesc_efficiency = 1.2\n", "motor.esc_efficiency", "(0, 1]"),
        ("[geometry]\ngear_height_m = 0.0\n", "geometry.gear_height_m", "(0, 20]"),
        (
            "[geometry]\ngear_height_m = 0.1\nlower_rotor_z_m = 0.3\n",
            "geometry.gear_height_m",
            "lowest rotor",
        ),
        ("[vehicle]\ntipover_bank_deg = 95.0\n", "vehicle.tipover_bank_deg", "(0, 90]"),
        ("[rotor]\nground_effect_max = 0.9\n", "rotor.ground_effect_max", "[1, 2]"),
    ],
)
def test_bad_gear_and_power_parameters_are_refused_by_name(tmp_path, body, key, expected):
    from sitl import load_params
    from sitl.errors import ParamError
    from sitl.params import default_params_path

    f = tmp_path / "bad.toml"
    f.write_text(f'extends = "{default_params_path()}"\n' + body)
    with pytest.raises(ParamError) as err:
        load_params(f)
    assert err.value.key == key and expected in str(err.value) and str(f) in str(err.value)
