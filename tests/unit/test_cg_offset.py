"""A CG offset in the plant (`geometry.cg_offset_frd_m`): the hubs, the gear and the sensors are
placed about the shifted CG, the inertia is taken about it, and the autopilot is not told.

Oracles independent of the plant's code: the moment balance of a hover (the thrusts about the
geometric centre must carry m g x d), r x F summed by hand over the hubs, the skid corners
enumerated by hand, the rangefinder's ray to the ground by hand, and the parallel-axis theorem
applied to point masses. The model's tests are marked `physics` (they run uncompiled too); the
last one flies the vehicle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pinned import on_truth

from sitl import Plant, hover_trim, load_params, rotor_layout
from sitl.inputs import StartHover
from sitl.params import Params
from sitl.physics import dynamics
from sitl.physics.layout import DRIVE, N_STATE, X_MOTOR, X_POS, X_QUAT, X_RATES, X_VEL
from sitl.physics.model import Model, StepInputs, inertia_about_cg, plant_const
from sitl.physics.trim import hover_wrench
from sitl.rotations import dcm_of, quat_of_euler


def _with_cg(params: Params, d: tuple[float, float, float], moved_kg: float = 0.0) -> Params:
    g = dataclasses.replace(params.geometry, cg_offset_frd_m=d, cg_moved_mass_kg=moved_kg)
    return dataclasses.replace(params, geometry=g)


@pytest.mark.physics
def test_no_offset_is_the_nominal_model_bit_for_bit():
    p = load_params()
    assert p.geometry.cg_offset_frd_m == (0.0, 0.0, 0.0)
    zero = _with_cg(p, (0.0, 0.0, 0.0), 50.0)  # a moved mass without an offset moves nothing
    a, b = plant_const(p, Model.from_params(p)), plant_const(zero, Model.from_params(zero))
    assert a.tobytes() == b.tobytes()
    lay = rotor_layout(p)
    m = Model.from_params(p)
    assert (m.rx, m.ry, m.rz) == (lay.x_m, lay.y_m, lay.z_m)


@pytest.mark.physics
def test_a_hover_with_an_offset_needs_the_thrust_moment_m_g_x_d():
    """The plant's trim about the shifted CG: about the geometric centre its thrusts carry
    M = d x F = (-m g d_y, m g d_x, 0) (front rotors work harder for a forward CG), and the
    plant's own dynamics see no moment about the CG at that trim."""
    p = load_params()
    d = (0.06, -0.04, 0.1)
    q = _with_cg(p, d)
    tr = hover_trim(q)
    lay = rotor_layout(p)  # the nominal hubs: from the geometric centre
    k_t, eta = p.rotor.thrust_coeff_n_per_rad_s2, p.coax.thrust_factor
    thrust = [k_t * (1.0 if i < 6 else eta) * w * w for i, w in enumerate(tr.speed_rad_s)]
    mg = p.vehicle.mass_kg * p.environment.gravity_m_s2
    assert sum(thrust) == pytest.approx(mg, rel=1e-9)
    pitch_c = sum(x * t for x, t in zip(lay.x_m, thrust, strict=True))  # M = +sum(x T)
    roll_c = -sum(y * t for y, t in zip(lay.y_m, thrust, strict=True))  # L = -sum(y T)
    assert pitch_c == pytest.approx(mg * d[0], rel=1e-6)
    assert roll_c == pytest.approx(-mg * d[1], rel=1e-6)
    front = sum(t for t, x in zip(thrust, lay.x_m, strict=True) if x > 0.0)
    rear = sum(t for t, x in zip(thrust, lay.x_m, strict=True) if x < 0.0)
    assert front > rear
    wrench = hover_wrench(q, tr)
    assert wrench[0] == pytest.approx(mg, rel=1e-6)
    assert max(abs(v) for v in wrench[1:4]) < 1e-6 * mg
    # the nominal trim on the offset vehicle leaves the moment -d x F about the CG
    nominal = hover_wrench(q, hover_trim(p))
    assert nominal[2] == pytest.approx(-mg * d[0], rel=1e-3)
    assert nominal[1] == pytest.approx(mg * d[1], rel=1e-3)


def _hand_wrench(model: Model, x: list[float], out: dynamics.Outputs, k_h: float) -> np.ndarray:
    """Force and moment about the CG by hand: at each hub r_i (from the CG) the thrust
    (0, 0, -T_i) and the H drag -k_h w_i (v + omega x r_i)_xy, summed as F and r x F; the
    body drag at the CG."""
    v = np.array(x[X_VEL : X_VEL + 3])
    om = np.array(x[X_RATES : X_RATES + 3])
    f = np.zeros(3)
    m = np.zeros(3)
    for i in range(12):
        r = np.array([model.rx[i], model.ry[i], model.rz[i]])
        w = x[X_MOTOR + i]
        vh = v + np.cross(om, r)
        fi = np.array([-k_h * w * vh[0], -k_h * w * vh[1], -out.thrust_n[i]])
        f += fi
        m += np.cross(r, fi)
    f -= np.array(model.half_rho_cda) * np.abs(v) * v
    return np.concatenate([f, m])


@pytest.mark.physics
def test_the_moments_about_the_shifted_cg_are_r_cross_f_by_hand():
    p = load_params()
    d = (0.08, 0.05, -0.03)
    q = _with_cg(p, d)
    nominal, shifted = Model.from_params(p), Model.from_params(q)
    lay = rotor_layout(p)
    assert shifted.rx == tuple(xi - d[0] for xi in lay.x_m)
    x = [0.0] * N_STATE
    x[X_QUAT : X_QUAT + 4] = quat_of_euler(0.1, -0.05, 0.3)
    x[X_POS + 2] = -20.0
    x[X_VEL : X_VEL + 3] = [3.0, -2.0, 0.5]
    x[X_RATES : X_RATES + 3] = [0.2, -0.3, 0.4]
    x[X_MOTOR : X_MOTOR + 12] = [120.0 + 3.0 * i for i in range(12)]
    u = StepInputs((40.0,) * 12, (DRIVE,) * 12, (1.0,) * 12, (0.0, 0.0, 0.0), 90.0)
    k_h = p.rotor.inplane_drag_n_per_m_s_rad_s
    yaw_drive = {}
    for name, model in (("nominal", nominal), ("shifted", shifted)):
        out = dynamics.outputs(x, u, model)
        hand = _hand_wrench(model, x, out, k_h)
        got = np.array([*out.force_frd_n, *out.moment_frd_nm])
        # the rotors' drive reactions act on yaw only, and do not depend on where the hubs are
        yaw_drive[name] = got[5] - hand[5]
        np.testing.assert_allclose(got[:5], hand[:5], rtol=1e-12, atol=1e-9)
    assert yaw_drive["shifted"] == pytest.approx(yaw_drive["nominal"], abs=1e-9)


@pytest.mark.physics
def test_the_inertia_about_the_cg_takes_the_moved_mass_parallel_axis_term():
    """Point masses: a vehicle of M with m moved by s from the centre has its CG at d = m s / M;
    the inertia about the new CG, summed over the points, is the file's plus m (1 - m/M) J(s)."""
    p = load_params()
    big_m, small_m = p.vehicle.mass_kg, 40.0
    s = np.array([0.5, -0.3, 0.2])
    d = tuple(float(v) for v in small_m * s / big_m)
    rng = np.random.default_rng(1)
    rest = rng.normal(0.0, 0.8, size=(50, 3))
    rest -= rest.mean(axis=0)  # the rest's CG at the centre; the moved mass starts there too
    rest_m = (big_m - small_m) / 50

    def j(points: np.ndarray, masses: np.ndarray, about: np.ndarray) -> np.ndarray:
        out = np.zeros((3, 3))
        for r, mi in zip(points - about, masses, strict=True):
            out += mi * (r @ r * np.eye(3) - np.outer(r, r))
        return out

    masses = np.array([rest_m] * 50 + [small_m])
    before = j(np.vstack([rest, [0.0, 0.0, 0.0]]), masses, np.zeros(3))
    after = j(np.vstack([rest, s]), masses, np.array(d))
    i = dataclasses.replace(
        p.inertia,
        ixx_kg_m2=before[0, 0],
        iyy_kg_m2=before[1, 1],
        izz_kg_m2=before[2, 2],
        ixy_kg_m2=-before[0, 1],
        ixz_kg_m2=-before[0, 2],
        iyz_kg_m2=-before[1, 2],
    )
    q = dataclasses.replace(_with_cg(p, d, small_m), inertia=i)
    np.testing.assert_allclose(np.array(inertia_about_cg(q)), after, rtol=1e-12)
    assert inertia_about_cg(_with_cg(p, d)) == p.inertia.matrix()  # no moved mass: as given


def _corners_drop(params: Params, roll: float, pitch: float) -> float:
    """The lowest skid end below the level-landed gear plane, by enumerating the four ends at
    (+-a, +-b, h) from the geometric centre, i.e. less d from the CG."""
    g = params.geometry
    d = np.array(g.cg_offset_frd_m)
    r = np.array(dcm_of(*quat_of_euler(roll, pitch, 0.4))).reshape(3, 3)
    ends = [
        np.array([sa * g.gear_length_m / 2, sb * g.gear_track_m / 2, g.gear_height_m]) - d
        for sa in (-1, 1)
        for sb in (-1, 1)
    ]
    return max((r @ e)[2] for e in ends) - (g.gear_height_m - d[2])


@pytest.mark.physics
def test_the_gear_touches_where_its_skids_are_about_the_shifted_cg():
    p = load_params()
    q = _with_cg(p, (0.2, -0.1, 0.15))
    m = Model.from_params(q)
    for roll, pitch in ((0.0, 0.0), (0.15, 0.0), (0.0, -0.2), (-0.1, 0.25)):
        x = [0.0] * N_STATE
        x[X_QUAT : X_QUAT + 4] = quat_of_euler(roll, pitch, 0.4)
        x[X_POS + 2] = 0.5  # below the ground: touching whatever the attitude
        assert dynamics.gear_drop_m(x, m) == pytest.approx(_corners_drop(q, roll, pitch), abs=1e-12)


@pytest.mark.physics
def test_the_imu_lever_arm_is_from_the_shifted_cg():
    """An IMU 0.1 m ahead of and 0.2 m above the centre, the CG 0.3 m ahead and 0.1 m below it:
    the lever arm is r = (-0.2, 0, -0.3); spinning at 2 rad/s (yaw), accelerating at 1 rad/s^2:
    alpha x r = (0, -0.2, 0), omega x (omega x r) = (-omega^2 r_x, 0, 0) = (0.8, 0, 0)."""
    from sensor_setup import G, quiet_imu, sensors_with

    from sitl.physics.sensors.bank import SensorBank

    b = SensorBank.from_seed(
        sensors_with(imu=quiet_imu(pos_frd_m=(0.1, 0.0, -0.2))),
        np.random.SeedSequence(7),
        physics_hz=1000,
        home_alt_m=0.0,
        cg_frd_m=(0.3, 0.0, 0.1),
    )
    b.set_truth(
        time_us=1000, rates_frd_rad_s=(0.0, 0.0, 2.0), rate_accel_frd_rad_s2=(0.0, 0.0, 1.0)
    )
    b.tick()
    assert b.imu().accel_frd_m_s2 == pytest.approx((0.8, -0.2, -G), abs=1e-12)


@pytest.mark.physics
def test_the_rangefinder_looks_from_its_place_on_the_frame():
    """The rangefinder is fixed to the frame: its ray from p_cg + R (r_s - d) to the ground at
    z = gear_h - d_z (where the landed skids put it), along the body's down axis."""
    p = load_params()
    rng = dataclasses.replace(p.sensors.rangefinder, noise_m=0.0)
    p = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, rangefinder=rng))
    d = (0.3, -0.2, 0.25)
    q = _with_cg(p, d)
    for roll, pitch in ((0.0, 0.0), (0.2, -0.15)):
        plant = Plant(q)
        tr = hover_trim(q)
        plant.reset(
            (0.0, 0.0, -6.0),
            (roll, pitch, 0.0),
            motor_speed_rad_s=tr.speed_rad_s,
            motor_voltage_v=tr.voltage_v,
        )
        for _ in range(50):  # one rangefinder period (20 Hz)
            plant.step(tr.speed_rad_s)
        st = plant.state()
        r = np.array(dcm_of(*st.q_body_to_ned)).reshape(3, 3)
        sensor = np.array(st.pos_ned_m) + r @ (np.array(rng.pos_frd_m) - np.array(d))
        ground = p.geometry.gear_height_m - d[2]
        expect = (ground - sensor[2]) / r[2, 2]
        got = plant.sensors.rangefinder()
        assert got.distance_m == pytest.approx(expect, abs=2e-3)  # sampled within the last tick


def test_the_autopilot_holds_a_vehicle_whose_cg_it_does_not_know():
    """Flown with the nominal mixer, the loops' integrators trim the moment: after 8 s the
    thrusts about the centre carry m g x d (within 1 %; 4e-5 measured) and the vehicle holds
    its point (within 0.2 m; 5.6 cm measured)."""
    from sitl.vehicle.facade import Vehicle

    p = on_truth(load_params())
    d = (0.08, -0.06, 0.0)
    v = Vehicle(_with_cg(p, d), seed=2)
    assert v.handle(StartHover(10.0)).ok
    lay = rotor_layout(p)
    mg = p.vehicle.mass_kg * p.environment.gravity_m_s2
    worst = 0.0
    pitch_c, roll_c = [], []
    for k in range(400):  # 8 s in 20 ms steps
        v.advance(20)
        st = v.plant.state()
        worst = max(worst, math.hypot(st.pos_ned_m[0], st.pos_ned_m[1]), abs(st.pos_ned_m[2] + 10))
        if k >= 300:
            t = st.rotor_thrust_n
            pitch_c.append(sum(x * ti for x, ti in zip(lay.x_m, t, strict=True)))
            roll_c.append(-sum(y * ti for y, ti in zip(lay.y_m, t, strict=True)))
    assert worst < 0.2
    assert float(np.mean(pitch_c)) == pytest.approx(mg * d[0], rel=0.01)
    assert float(np.mean(roll_c)) == pytest.approx(-mg * d[1], rel=0.01)


@pytest.mark.parametrize(
    ("line", "key"),
    [
        ("cg_offset_frd_m = [0.1, 0.0]", "geometry.cg_offset_frd_m"),
        ("cg_offset_frd_m = [0.1, 5.0, 0.0]", r"geometry.cg_offset_frd_m\[1\]"),
        ("cg_offset_frd_m = 0.1", "geometry.cg_offset_frd_m"),
        ("cg_moved_mass_kg = 400.0", "geometry.cg_moved_mass_kg"),
    ],
)
def test_an_airframe_file_with_a_bad_cg_names_the_key(tmp_path, line, key):
    from sitl.errors import ParamError
    from sitl.params import default_params_path

    f = tmp_path / "cg.toml"
    f.write_text(f'extends = "{default_params_path()}"\n[geometry]\n{line}\n')
    with pytest.raises(ParamError, match=key):
        load_params(f)


def test_an_airframe_file_gives_the_plant_its_cg(tmp_path):
    from sitl.params import default_params_path

    f = tmp_path / "cg.toml"
    f.write_text(
        f'extends = "{default_params_path()}"\n[geometry]\ncg_offset_frd_m = [0.1, 0, -0.05]\n'
    )
    p = load_params(f)
    assert p.geometry.cg_offset_frd_m == (0.1, 0.0, -0.05)
    m = Model.from_params(p)
    assert m.gear_height_m == pytest.approx(p.geometry.gear_height_m + 0.05)
    assert m.rz[0] == pytest.approx(p.geometry.upper_rotor_z_m + 0.05)
