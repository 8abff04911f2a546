"""Parameter files: the defaults load; every kind of bad file gives a ParamError that names it."""

import math
import subprocess
import sys
from pathlib import Path

import pytest

from sitl import ParamError, load_params
from sitl.params import default_params_path

DEFAULT = default_params_path()


def test_default_and_empty_airframes_load():
    full = load_params()
    empty = load_params(DEFAULT.parent / "dodeca_pav_empty.toml")
    assert full.vehicle.mass_kg == 300.0
    assert empty.vehicle.mass_kg == 200.0
    assert empty.inertia.ixx_kg_m2 == 116.0
    # inherited from the base file
    assert empty.rotor == full.rotor and empty.battery == full.battery
    assert full.rates.ticks(full.rates.autopilot_hz) == 4


def _variant(tmp_path: Path, body: str) -> Path:
    f = tmp_path / "bad.toml"
    f.write_text(f'extends = "{DEFAULT}"\n' + body)
    return f


@pytest.mark.parametrize(
    "body, key, expected",
    [
        ("[vehicle]\nmass_kg = -3.0\n", "vehicle.mass_kg", "(0, "),
        ("[rotor]\nthrust_coeff_n_per_rad_s2 = 0.0\n", "rotor.thrust_coeff_n_per_rad_s2", "(0, "),
        ("[vehicle]\nmass_kg = nan\n", "vehicle.mass_kg", "finite"),
        ("[vehicle]\nmass_kg = inf\n", "vehicle.mass_kg", "finite"),
        ('[vehicle]\nmass_kg = "heavy"\n', "vehicle.mass_kg", "a number"),
        ("[vehicle]\nmass_kg = true\n", "vehicle.mass_kg", "a number"),
        ("[vehicle]\nwings = 2\n", "vehicle.wings", "known keys"),
        ("[tail]\nx = 1\n", "tail", "known keys"),
        ("[rates]\nautopilot_hz = 300\n", "rates.autopilot_hz", "whole ticks"),
        ("[rates]\nphysics_hz = 1000.0\n", "rates.physics_hz", "an integer"),
        ("[inertia]\nixy_kg_m2 = 200.0\n", "inertia", "positive definite"),
        ('[esc]\ngain_set = "fast"\n', "esc.gain_set", "gain sets"),
        (
            "[battery]\nocv_soc = [0.5, 0.2]\nocv_cell_v = [3.5, 3.6]\n",
            "battery.ocv_soc",
            "ascending",
        ),
    ],
)
def test_bad_values_name_file_key_value_and_expectation(tmp_path, body, key, expected):
    f = _variant(tmp_path, body)
    with pytest.raises(ParamError) as info:
        load_params(f)
    err = info.value
    assert err.file == str(f)
    assert err.key == key
    assert expected in str(err)
    assert str(f) in str(err)


def test_missing_key_is_named(tmp_path):
    text = DEFAULT.read_text().replace("cda_z_m2 = 3.0", "")
    f = tmp_path / "missing.toml"
    f.write_text(text)
    with pytest.raises(ParamError) as info:
        load_params(f)
    assert info.value.key == "drag.cda_z_m2"
    assert "missing" in str(info.value)


def test_bad_toml_and_missing_file(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[vehicle\nmass_kg = 1")
    with pytest.raises(ParamError, match="valid TOML"):
        load_params(f)
    with pytest.raises(ParamError, match="existing parameter file"):
        load_params(tmp_path / "nope.toml")


def test_extends_cycle_is_refused(tmp_path):
    a = tmp_path / "a.toml"
    b = tmp_path / "b.toml"
    a.write_text('extends = "b.toml"\n')
    b.write_text('extends = "a.toml"\n')
    with pytest.raises(ParamError, match="does not extend itself"):
        load_params(a)


def test_values_are_frozen(params):
    with pytest.raises((AttributeError, TypeError)):
        params.vehicle.mass_kg = 1.0  # type: ignore[misc]
    assert math.isfinite(params.vehicle.mass_kg)


def test_command_line_prints_one_line_and_exits_2(tmp_path):
    f = _variant(tmp_path, "[vehicle]\nmass_kg = -3.0\n")
    proc = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "demo", "--params", str(f)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "vehicle.mass_kg" in lines[0] and "-3.0" in lines[0] and str(f) in lines[0]
