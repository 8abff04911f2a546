"""Campaign specs (sitl.app.campaign.spec): grids, sampled designs (scipy.stats.qmc, seeded),
the cases' ids and seeds as a function of the spec alone, and one clear error per mistake."""

from __future__ import annotations

import pytest

from sitl.app.campaign.spec import load_spec
from sitl.errors import SitlError

BASE = """
name = "t"
seed = 5
[scenario]
hold_s = 10.0
[vary]
"""


def _spec(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(BASE + text)
    return load_spec(p)


def test_a_grid_is_every_combination_with_ids_and_seeds_from_the_spec(tmp_path):
    s = _spec(tmp_path, 'rotors = "pairs"\nwind_speed_m_s = [0.0, 5.0]\nmass_kg = [250.0, 300.0]\n')
    assert len(s.cases) == 66 * 2 * 2 and s.design == "grid"
    assert s.cases[0].rotors == (1, 2) and s.cases[-1].rotors == (11, 12)
    assert [c.case_id for c in s.cases[:3]] == ["00000", "00001", "00002"]
    again = _spec(
        tmp_path, 'rotors = "pairs"\nwind_speed_m_s = [0.0, 5.0]\nmass_kg = [250.0, 300.0]\n'
    )
    assert again.cases == s.cases and again.digest == s.digest  # the same file, the same cases
    assert len({c.seed for c in s.cases}) == len(s.cases)  # each case its own stream


def test_sampled_designs_stay_in_their_ranges_and_follow_the_seed(tmp_path):
    text = 'rotors = "singles"\nmass_kg = {lo = 200.0, hi = 300.0}\nwind_speed_m_s = {lo = 0.0, hi = 8.0}\n'
    for kind in ("sobol", "lhs"):
        s = _spec(tmp_path, text + f'[design]\nkind = "{kind}"\nn = 16\n')
        assert len(s.cases) == 16
        assert all(200.0 <= c.mass_kg <= 300.0 and 0.0 <= c.wind_speed_m_s <= 8.0 for c in s.cases)
        assert len({c.rotors for c in s.cases}) > 4  # the rotor set is a dimension too
        other = load_spec_with_seed(tmp_path, text + f'[design]\nkind = "{kind}"\nn = 16\n', 6)
        assert [c.mass_kg for c in other.cases] != [c.mass_kg for c in s.cases]


def load_spec_with_seed(tmp_path, text, seed):
    p = tmp_path / "seeded.toml"
    p.write_text(BASE.replace("seed = 5", f"seed = {seed}") + text)
    return load_spec(p)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("colour = 1\n", "vary.colour: unknown key"),
        ('rotors = "quads"\n', "vary.rotors: 'quads'"),
        ("rotors = [[1, 13]]\n", "vary.rotors: [1, 13]"),
        ("mass_kg = [20.0]\n", "vary.mass_kg: 20.0"),
        (
            "mass_kg = {lo = 200.0, hi = 300.0}\n",
            "vary.mass_kg: a range {lo, hi} needs a sampled design",
        ),
        ('[design]\nkind = "random"\n', "design.kind: 'random'"),
        ('[design]\nkind = "sobol"\n', "design.n: a sampled design needs n >= 1"),
        ("[design]\nn = -1\n", "design.n: -1"),
    ],
)
def test_a_mistake_is_one_error_naming_the_key(tmp_path, text, key):
    with pytest.raises(
        SitlError, match=key.replace("[", r"\[").replace("{", r"\{").replace("(", r"\(")
    ):
        _spec(tmp_path, text)


def test_a_scenario_mistake_names_its_key(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[scenario]\nhold_s = "long"\n')
    with pytest.raises(SitlError, match="scenario.hold_s"):
        load_spec(p)
    p.write_text("not toml [")
    with pytest.raises(SitlError, match="not TOML"):
        load_spec(p)


CG_FAULTS = """rotors = [[], [1, 7]]
cg_offset_m = {x = [0.0, 0.08], y = -0.03}
inertia_scale = [1.0, 1.2]
sensor_faults = [{}, {SIM_GPS1_ENABLE = 0}, {SIM_MAG1_FAIL = 1}]
"""


def test_cg_offset_inertia_scale_and_sensor_faults_are_axes_recorded_in_the_row(tmp_path):
    s = _spec(tmp_path, CG_FAULTS)
    assert len(s.cases) == 2 * 3 * 2 * 2
    assert {(c.cg_x_m, c.cg_y_m) for c in s.cases} == {(0.0, -0.03), (0.08, -0.03)}
    assert {c.inertia_scale for c in s.cases} == {1.0, 1.2}
    assert {c.sensor_faults for c in s.cases} == {
        (),
        (("SIM_GPS1_ENABLE", 0.0),),
        (("SIM_MAG1_FAIL", 1.0),),
    }
    row = s.cases[-1].inputs()
    assert row["rotors"] == "1,7" and row["sensor_faults"] == "SIM_MAG1_FAIL=1"
    assert (row["cg_x_m"], row["cg_y_m"], row["inertia_scale"]) == (0.08, -0.03, 1.2)
    plain = _spec(tmp_path, "rotors = [[1]]\n").cases[0].inputs()
    assert (plain["cg_x_m"], plain["cg_y_m"], plain["inertia_scale"]) == (0.0, 0.0, 1.0)
    assert plain["sensor_faults"] == ""


def test_a_sampled_design_draws_the_cg_and_picks_fault_sets(tmp_path):
    text = (
        'rotors = "singles"\ncg_offset_m = {x = {lo = -0.1, hi = 0.1}, y = {lo = -0.05, hi = 0.05}}\n'
        "inertia_scale = {lo = 0.8, hi = 1.25}\n"
        "sensor_faults = [{}, {SIM_BARO_DISABLE = 1}]\n"
        '[design]\nkind = "lhs"\nn = 32\n'
    )
    s = _spec(tmp_path, text)
    assert len(s.cases) == 32
    assert all(-0.1 <= c.cg_x_m <= 0.1 and -0.05 <= c.cg_y_m <= 0.05 for c in s.cases)
    assert all(0.8 <= c.inertia_scale <= 1.25 for c in s.cases)
    assert {c.sensor_faults for c in s.cases} == {(), (("SIM_BARO_DISABLE", 1.0),)}
    assert len({c.cg_x_m for c in s.cases}) == 32


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("cg_offset_m = 0.1\n", "vary.cg_offset_m: 0.1: expected a table"),
        ("cg_offset_m = {z = 0.1}\n", "vary.cg_offset_m.z: unknown key"),
        ("cg_offset_m = {x = [0.0, 0.9]}\n", "vary.cg_offset_m.x: 0.9"),
        ("cg_offset_m = {y = {lo = 0.0, hi = 0.1}}\n", "vary.cg_offset_m.y: a range"),
        ("inertia_scale = 0.0\n", "vary.inertia_scale: 0.0"),
        ("sensor_faults = [{SIM_GPS9 = 1}]\n", "vary.sensor_faults.SIM_GPS9: unknown"),
        ("sensor_faults = [{SIM_GPS1_ENABLE = 0.5}]\n", "vary.sensor_faults.SIM_GPS1_ENABLE: 0.5"),
        ("sensor_faults = [{SIM_MAG1_FAIL = 3}]\n", "vary.sensor_faults.SIM_MAG1_FAIL: 3"),
        ('sensor_faults = ["gps"]\n', "vary.sensor_faults: 'gps'"),
        ("sensor_faults = []\n", "vary.sensor_faults: an empty list"),
    ],
)
def test_a_mistake_in_the_new_inputs_is_one_error_naming_the_key(tmp_path, text, key):
    with pytest.raises(SitlError, match=key.replace("[", r"\[").replace("{", r"\{")) as err:
        _spec(tmp_path, text)
    assert str(err.value).count("vary.") == 1  # one error, one key
