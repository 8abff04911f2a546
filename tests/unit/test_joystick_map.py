"""Stick maps (sitl.app.joystick): MANUAL_CONTROL's signs and ranges as QGroundControl sends them
(x + forward, y + right, r + twist right, z 0..1000), dead bands, calibration, map files and
their errors."""

from __future__ import annotations

import pytest

from sitl.app.cli import main
from sitl.app.joystick import MAPS, Action, Axis, load_map
from sitl.errors import SitlError

MIN, MAX = -32768, 32767


def sticks(stick_map, **raw):
    values = {int(k[1:]): v for k, v in raw.items()}  # a0=..., a1=...
    return stick_map.sticks(lambda axis: values.get(axis, 0))


def test_twist_map_signs_and_the_slider():
    m = MAPS["twist"]
    assert sticks(m, a1=MIN, a3=MAX) == (1000, 0, 0, 0)  # stick forward: pitch +1000; slider back
    assert sticks(m, a0=MAX, a3=MIN) == (0, 1000, 1000, 0)  # right: roll +1000; slider forward
    assert sticks(m, a2=MAX)[3] == 1000  # twist right: yaw +1000
    assert sticks(m, a0=MIN, a1=MAX, a2=MIN) == (-1000, -1000, 500, -1000)
    assert sticks(m, a0=1000, a1=-1500) == (0, 0, 500, 0)  # inside the 5 % dead band


def test_gamepad_throttle_is_centred_on_hover():
    m = MAPS["gamepad"]
    assert sticks(m, a1=0)[2] == 500  # released: hover, or hold the height in ALT_HOLD
    assert sticks(m, a1=MIN)[2] == 1000 and sticks(m, a1=MAX)[2] == 0
    assert sticks(m, a3=MAX, a4=MIN)[:2] == (1000, 1000)  # right stick forward and right
    assert m.buttons[7] is Action.ARM


def test_an_axis_is_calibrated_to_its_range_and_the_dead_band_is_removed():
    a = Axis(0, deadband=0.1, lo=0, hi=1000)
    assert a.value(500) == 0.0 and a.value(1000) == 1.0 and a.value(0) == -1.0
    assert a.value(540) == 0.0  # 0.08 of full deflection: in the band
    assert a.value(775) == pytest.approx((0.55 - 0.1) / 0.9)
    assert Axis(0, invert=True).value(MAX) == -1.0
    assert a.value(5000) == 1.0  # beyond the calibrated end: clamped


def test_a_map_file_is_read_and_its_mistakes_are_named(tmp_path):
    good = tmp_path / "stick.toml"
    good.write_text(
        'name = "mine"\nthrottle_centred = true\n'
        "[axes.roll]\naxis = 3\n[axes.pitch]\naxis = 4\ninvert = true\n"
        "[axes.yaw]\naxis = 0\ndeadband = 0.1\n[axes.throttle]\naxis = 1\ninvert = true\n"
        '[buttons]\n7 = "arm"\n0 = "alt_hold"\n'
    )
    m = load_map(str(good))
    assert m.name == "mine" and m.throttle_centred and m.pitch.invert and m.yaw.deadband == 0.1
    assert m.buttons == {7: Action.ARM, 0: Action.ALT_HOLD}
    cases = {
        "[axes.roll]\naxis = 0\n": "axes.pitch.axis",
        "nothing = 1\n": "no [axes] table",
        good.read_text().replace("deadband = 0.1", "deadband = 1.5"): "axes.yaw.deadband",
        good.read_text().replace("invert = true\n[axes.yaw]", "flip = true\n[axes.yaw]"): "'flip'",
        good.read_text().replace('"alt_hold"', '"hover"'): "buttons.0 = 'hover'",
        "[axes\n": "not TOML",
    }
    for text, want in cases.items():
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(SitlError, match=want.replace("[", r"\[").replace(".", r"\.")):
            load_map(str(bad))


def test_the_command_refuses_a_missing_map_with_one_line(capsys):
    assert main(["joystick", "--map", "/no/such/map.toml"]) == 2
    err = capsys.readouterr().err
    assert "--map /no/such/map.toml: not a shipped map (twist, gamepad)" in err
    assert main(["joystick", "--instance", "100"]) == 2
