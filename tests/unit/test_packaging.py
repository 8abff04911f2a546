"""What `pip install .` ships: every package of the tree and the parameter files (a package left
out of pyproject.toml works in an editable install and breaks a real one)."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_every_package_and_parameter_file_is_in_pyproject() -> None:
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setup["packages"])
    for top in ("sitl", "mavlink_bridge"):
        for init in (ROOT / top).rglob("__init__.py"):
            name = ".".join(init.parent.relative_to(ROOT).parts)
            assert name in listed, f"{name} is not in pyproject.toml's packages"
    data = setup["package-data"]["sitl._params"]
    for f in (ROOT / "params").rglob("*"):
        if f.is_file():
            rel = f.relative_to(ROOT / "params").as_posix()
            assert any(fnmatch.fnmatch(rel, pat) for pat in data), f"params/{rel} is not packaged"
