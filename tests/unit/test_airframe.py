"""The frame and the 4x12 effectiveness matrix against the paper's eqs. 8-11."""

import math

import numpy as np
import pytest

from sitl import ARDUPILOT_MOTOR_OF_ROTOR, effectiveness_matrix, rotor_layout


def test_roll_and_pitch_rows_match_eqs_9_and_10(params):
    b = effectiveness_matrix(params)
    arm_m = params.geometry.arm_length_m
    c60, s60 = math.cos(math.pi / 3), math.sin(math.pi / 3)
    # eq. 9: U2 = l(-T2 - T8 + T5 + T11 + cos(pi/3)(-T1 - T7 - T3 - T9 + T4 + T10 + T6 + T12))
    roll = {
        2: -1,
        8: -1,
        5: 1,
        11: 1,
        1: -c60,
        7: -c60,
        3: -c60,
        9: -c60,
        4: c60,
        10: c60,
        6: c60,
        12: c60,
    }
    # eq. 10: U3 = l sin(pi/3)(T1 + T7 - T3 - T9 - T4 - T10 + T6 + T12)
    pitch = {
        1: s60,
        7: s60,
        3: -s60,
        9: -s60,
        4: -s60,
        10: -s60,
        6: s60,
        12: s60,
        2: 0.0,
        8: 0.0,
        5: 0.0,
        11: 0.0,
    }
    for rotor in range(1, 13):
        assert b[1, rotor - 1] == pytest.approx(arm_m * roll[rotor], abs=1e-12), rotor
        assert b[2, rotor - 1] == pytest.approx(arm_m * pitch[rotor], abs=1e-12), rotor
    np.testing.assert_array_equal(b[0], np.ones(12))  # eq. 8


def test_yaw_row_is_opposite_to_eq_11(params):
    """eq. 11 says U4 = kD/kT (sum T_CW - sum T_CCW); in NED the CCW rotors yaw right (+)."""
    b = effectiveness_matrix(params)
    kd_kt = params.rotor.torque_coeff_nm_per_rad_s2 / params.rotor.thrust_coeff_n_per_rad_s2
    lower = kd_kt * params.coax.torque_factor / params.coax.thrust_factor
    for i in range(6):
        assert b[3, i] == pytest.approx(-kd_kt)  # upper, CW: nose left
        assert b[3, i + 6] == pytest.approx(lower)  # lower, CCW: nose right


def test_layout_matches_paper_notes_and_ardupilot_table(params):
    lay = rotor_layout(params)
    arm_m = params.geometry.arm_length_m
    expected_arms = [
        (0.866, 0.5),
        (0.0, 1.0),
        (-0.866, 0.5),
        (-0.866, -0.5),
        (0.0, -1.0),
        (0.866, -0.5),
    ]
    for i in range(12):
        ex, ey = expected_arms[i % 6]
        assert lay.x_m[i] == pytest.approx(ex * arm_m, abs=1e-3 * arm_m)
        assert lay.y_m[i] == pytest.approx(ey * arm_m, abs=1e-3 * arm_m)
        assert lay.spin[i] == (1 if i < 6 else -1)
        assert lay.z_m[i] == (
            params.geometry.upper_rotor_z_m if i < 6 else params.geometry.lower_rotor_z_m
        )
    # ArduPilot dodeca-hexa factors (ardupilot.md): roll = -sin(angle), pitch = cos(angle), yaw +CCW.
    ap_angle = {
        1: 30,
        2: 30,
        3: 90,
        4: 90,
        5: 150,
        6: 150,
        7: -150,
        8: -150,
        9: -90,
        10: -90,
        11: -30,
        12: -30,
    }
    ap_ccw = {1, 4, 5, 8, 9, 12}
    assert sorted(ARDUPILOT_MOTOR_OF_ROTOR) == list(range(1, 13))
    for i, ap in enumerate(ARDUPILOT_MOTOR_OF_ROTOR):
        ang = math.radians(ap_angle[ap])
        assert lay.x_m[i] == pytest.approx(arm_m * math.cos(ang), abs=1e-9)
        assert lay.y_m[i] == pytest.approx(arm_m * math.sin(ang), abs=1e-9)
        assert (lay.spin[i] == -1) == (ap in ap_ccw)
