"""Motor failures (issue 3 item 9): hover at 10 m, MTOW, GUIDED; each single rotor (12) and each
whole arm (6) stops with the plant's spin-down, undetected by anyone but the autopilot's monitor.
Within 10 deg of attitude, 2 m of altitude and 5 m of position for 20 s, then a controlled
landing (touchdown <= 1.5 m/s)."""

import pytest

from sitl.app.failcases import run_case, single_cases


@pytest.mark.parametrize("rotors", single_cases(), ids=lambda r: "+".join(map(str, r)))
def test_vehicle_survives_and_lands(params, rotors):
    c = run_case(params, rotors)
    assert c.max_attitude_deg <= 10.0
    assert c.max_altitude_err_m <= 2.0
    assert c.max_position_err_m <= 5.0
    assert c.detection_s < 0.5  # found from ESC speed against command
    assert c.touchdown_m_s <= 1.5
    assert c.passed
