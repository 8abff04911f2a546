"""The first run on a machine: both compiled kernels, compiled at once, then cached."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# A child in a copy of the tree (the editable install's finder set aside, so that the copy is
# imported; PYTHONPATH points the compiling children at the copy too): which kernels' caches are
# cold before and after `load_kernels`, whether the fused loop was compiled in the background,
# and which of the kernels' entry points (autopilot step, plant tick, fused loop) this process
# compiled or loaded.
_CHILD = """
import json, sys
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path.insert(0, {root!r})
from sitl import jitcache
from sitl.jitcache import AUTOPILOT_KERNEL, FUSED_KERNEL, PLANT_KERNEL, cache_is_cold
jitcache.stamp_fused_loop()
kernels = (AUTOPILOT_KERNEL, PLANT_KERNEL, FUSED_KERNEL)
before = [cache_is_cold(m) for m in kernels]
assert "sitl.autopilot.kernel" not in sys.modules  # judging the caches compiled nothing
jitcache.load_kernels()
import sitl.autopilot.kernel, sitl.physics.step
assert sitl.autopilot.kernel.__file__.startswith({root!r}), sitl.autopilot.kernel.__file__
from sitl.vehicle import fused
background = FUSED_KERNEL not in sys.modules and jitcache._fused_child is not None
module = jitcache.fused_loop(wait=True)
entry = (sitl.autopilot.kernel.step, sitl.physics.step.tick, module._run)
compiled_here = [sum(f.stats.cache_misses.values()) for f in entry]
loaded = [sum(f.stats.cache_hits.values()) for f in entry]
after = [cache_is_cold(m) for m in kernels]
print(json.dumps({{"before": before, "after": after, "background": background,
                  "compiled_here": compiled_here, "loaded": loaded, "ready": fused.ready()}}))
"""

# The same copy after an edit, judged without compiling anything: importing the packages declares
# the stamp groups (sitl/physics/__init__.py, sitl/autopilot/__init__.py), `cache_is_cold` compares
# the group's stamp with the one numba's index recorded (numba's own test on load), and the plant
# step's group stamp.
_STAMP_CHILD = """
import json, sys
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path.insert(0, {root!r})
from sitl import jitcache
import sitl.physics, sitl.autopilot
jitcache.stamp_fused_loop()
kernels = (jitcache.AUTOPILOT_KERNEL, jitcache.PLANT_KERNEL, jitcache.FUSED_KERNEL)
assert "sitl.autopilot.kernel" not in sys.modules
plant = jitcache._stamp_of(str(jitcache._source(jitcache.PLANT_KERNEL)))
print(json.dumps([[jitcache.cache_is_cold(m) for m in kernels], plant.hex()]))
"""


def _child(code: str, root: Path, cache: Path) -> object:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(root))
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run(
        [sys.executable, "-c", code.format(root=str(root))],
        env=env,
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_one_first_run_fills_the_cache_and_an_edit_of_a_shared_file_empties_it(tmp_path):
    """The first run on an empty cache compiles the two kernels at once and the fused loop in the
    background (children write the cache, this process loads it); the second run loads all three.
    numba keys a function's cache on its own file; the autopilot kernel calls sitl/rotations.py
    and bakes in sitl/physics/layout.py's indices, so its cache is stamped with those files too
    (sitl/autopilot/__init__.py): an edit of either must make it cold, and an edit of
    rotations.py the plant's as well."""
    import shutil

    root = tmp_path / "src"
    shutil.copytree(ROOT / "sitl", root / "sitl", ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    first = _child(_CHILD, root, cache)
    assert first == {
        "before": [True, True, True],
        "after": [False, False, False],
        "background": True,
        "compiled_here": [0, 1, 0],  # the plant here while a child compiles the autopilot
        "loaded": [1, 0, 1],
        "ready": True,
    }
    # the autopilot kernel's cache was written (by the child the first run started)
    assert list(cache.rglob("kernel.step-*.nbi")), sorted(p.name for p in cache.rglob("*.nbi"))
    second = _child(_CHILD, root, cache)
    assert second == {
        "before": [False, False, False],
        "after": [False, False, False],
        "background": False,
        "compiled_here": [0, 0, 0],
        "loaded": [1, 1, 1],
        "ready": True,
    }
    warm, plant = _child(_STAMP_CHILD, root, cache)
    assert warm == [False, False, False]
    with open(root / "sitl" / "physics" / "layout.py", "a") as fh:
        fh.write("\n# an edit\n")
    cold, plant_after_layout = _child(_STAMP_CHILD, root, cache)
    assert cold[0] is True  # the autopilot kernel's own file is unchanged
    with open(root / "sitl" / "rotations.py", "a") as fh:
        fh.write("\n# an edit\n")
    cold, plant_after_rotations = _child(_STAMP_CHILD, root, cache)
    assert cold[:2] == [True, True]
    assert plant_after_rotations != plant_after_layout  # the plant's group takes in rotations.py
