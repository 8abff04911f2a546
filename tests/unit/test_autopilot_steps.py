"""The paper's step requirements on the full nonlinear plant, default gains (issue 3 item 2),
flown on the default AHRS_EKF_TYPE 3 (the estimate; the response is the plant's truth)."""

import json
import subprocess
import sys

import pytest

from sitl.vehicle.teststand import axis_step, with_gain_set


@pytest.mark.parametrize(
    "axis, settle_s, overshoot_pct",
    [
        ("roll", 2.0, 1.0),
        ("pitch", 2.0, 1.0),
        ("yaw", 3.0, 1.0),
        ("altitude", 4.0, 2.0),
    ],
)
def test_default_gains_meet_the_requirements(params, axis, settle_s, overshoot_pct):
    r = axis_step(params, axis)
    f = r.figures
    assert f.settling_s < settle_s
    assert f.overshoot_pct <= overshoot_pct
    assert abs(f.steady_state_error_pct) < 1.0
    assert r.passed
    # the right way: + roll = right wing down, + pitch = nose up, + yaw = nose right
    assert r.response[-1] == pytest.approx(r.target, abs=0.02 * (r.target - r.start))


def test_paper_gain_set_is_selectable_and_differs(params):
    default = axis_step(params, "roll").figures
    paper = axis_step(with_gain_set(params, "paper"), "roll").figures
    assert paper != default
    assert (
        paper.steady_state_error_pct > default.steady_state_error_pct
    )  # Kp = 1 /s corrects slowly


def test_step_response_cli_json_shape_and_plots(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "sitl.app.cli",
            "step-response",
            "--json",
            "--plot",
            str(tmp_path),
        ],  # fmt: skip
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    data = json.loads(out.stdout)
    assert data["gains"] == "default"
    assert set(data["axes"]) == {"motor", "roll", "pitch", "yaw", "altitude"}
    for axis in data["axes"].values():
        assert set(axis) == {
            "rise_s",
            "settling_s",
            "overshoot_pct",
            "steady_state_error_pct",
            "pass",
        }
        assert axis["pass"] is True
    for name in ("step_motor_default.png", "step_attitude_default.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
