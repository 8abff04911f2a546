"""The README's first screen gives the two commands, and .ci/run runs exactly its test command."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _commands():
    lines = [ln.strip() for ln in (ROOT / "README.md").read_text().splitlines()[:30]]
    return [ln for ln in lines if ln.startswith("python3 -m pip install")]


def test_readme_first_screen_has_run_and_test_commands():
    cmds = _commands()
    assert any(c.endswith("&& dodeca-sitl") for c in cmds), cmds
    assert any(c.endswith("&& python3 -m pytest") for c in cmds), cmds


def test_ci_runs_the_readme_test_command():
    test_cmd = next(c for c in _commands() if c.endswith("python3 -m pytest"))
    ci_lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_cmd in ci_lines
