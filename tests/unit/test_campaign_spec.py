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
