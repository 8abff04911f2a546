"""The first run on a machine: both compiled kernels, compiled at once, then cached."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_CHILD = """
import json, sys
from sitl import jitcache
from sitl.jitcache import AUTOPILOT_KERNEL, FUSED_KERNEL, PLANT_KERNEL, cache_is_cold
jitcache.stamp_fused_loop()
kernels = (AUTOPILOT_KERNEL, PLANT_KERNEL, FUSED_KERNEL)
before = [cache_is_cold(m) for m in kernels]
jitcache.load_kernels()
import sitl.autopilot.kernel, sitl.physics.step
from sitl.vehicle import fused
background = FUSED_KERNEL not in sys.modules and jitcache._fused_child is not None
module = jitcache.fused_loop(wait=True)
run = module._run
compiled_here = sum(run.stats.cache_misses.values())
after = [cache_is_cold(m) for m in kernels]
print(json.dumps({"before": before, "after": after, "background": background,
                  "compiled_here": compiled_here, "ready": fused.ready()}))
"""


def _run(cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", _CHILD],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_an_empty_cache_is_cold_and_one_first_run_fills_it_for_both_kernels(tmp_path):
    """The first run compiles the two kernels at once and the fused loop in the background (a
    child writes its cache, this process loads it); the second run loads all three."""
    first = _run(tmp_path)
    assert first == {
        "before": [True, True, True],
        "after": [False, False, False],
        "background": True,
        "compiled_here": 0,
        "ready": True,
    }
    # the autopilot kernel's cache was written (by the child the first run started)
    assert list(tmp_path.rglob("kernel.step-*.nbi")), sorted(
        p.name for p in tmp_path.rglob("*.nbi")
    )
    second = _run(tmp_path)
    assert second == {
        "before": [False, False, False],
        "after": [False, False, False],
        "background": False,
        "compiled_here": 0,
        "ready": True,
    }


# In a copy of the tree (the editable install's finder set aside, so that the copy is imported):
# is the autopilot kernel's cache cold, did importing it load or compile `step`, and the plant
# step's group stamp (sitl/physics/__init__.py's group, which takes in rotations.py too).
_STAMP_CHILD = """
import json, sys
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path.insert(0, {root!r})
from sitl import jitcache
import sitl.physics
cold = jitcache.cache_is_cold(jitcache.AUTOPILOT_KERNEL)
from sitl.autopilot import kernel
assert kernel.__file__.startswith({root!r}), kernel.__file__
stats = kernel.step.stats
plant = jitcache._stamp_of(str(jitcache._source(jitcache.PLANT_KERNEL)))
print(json.dumps([cold, sum(stats.cache_hits.values()), sum(stats.cache_misses.values()),
                  plant.hex()]))
"""


def _run_copy(root: Path, cache: Path) -> list:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run(
        [sys.executable, "-c", _STAMP_CHILD.format(root=str(root))],
        env=env,
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_an_edit_of_rotations_or_the_plant_layout_recompiles_the_autopilot_kernel(tmp_path):
    """numba keys a function's cache on its own file; the autopilot kernel calls
    sitl/rotations.py and bakes in sitl/physics/layout.py's indices, so its cache is stamped
    with the three files (sitl/autopilot/__init__.py): an edit of either must recompile it."""
    import shutil

    root = tmp_path / "src"
    shutil.copytree(ROOT / "sitl", root / "sitl", ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    first = _run_copy(root, cache)
    assert first[:3] == [True, 0, 1]  # cold: compiled
    again = _run_copy(root, cache)
    assert again[:3] == [False, 1, 0]  # warm: loaded
    for edited in ("rotations.py", "physics/layout.py"):
        with open(root / "sitl" / edited, "a") as fh:
            fh.write("\n# an edit\n")
        after = _run_copy(root, cache)
        assert after[:3] == [True, 0, 1], edited  # the kernel's own file is unchanged
        if edited == "rotations.py":  # the plant's step shares rotations.py's stamp too
            assert after[3] != again[3]
    assert _run_copy(root, cache)[:3] == [False, 1, 0]
