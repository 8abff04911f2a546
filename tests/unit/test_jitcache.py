"""The first run on a machine: both compiled kernels, compiled at once, then cached."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

_CHILD = """
import json
from sitl.jitcache import AUTOPILOT_KERNEL, PLANT_KERNEL, cache_is_cold, load_kernels
before = [cache_is_cold(AUTOPILOT_KERNEL), cache_is_cold(PLANT_KERNEL)]
load_kernels()
import sitl.autopilot.kernel, sitl.physics.step
after = [cache_is_cold(AUTOPILOT_KERNEL), cache_is_cold(PLANT_KERNEL)]
print(json.dumps({"before": before, "after": after}))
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
    first = _run(tmp_path)
    assert first == {"before": [True, True], "after": [False, False]}
    # the autopilot kernel's cache was written (by the child the first run started)
    assert list(tmp_path.rglob("kernel.step-*.nbi")), sorted(
        p.name for p in tmp_path.rglob("*.nbi")
    )
    second = _run(tmp_path)
    assert second == {"before": [False, False], "after": [False, False]}
