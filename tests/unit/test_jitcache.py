"""The first run on a machine: both compiled kernels, compiled at once, then cached; and what
`dodeca-sitl run` shows on a terminal meanwhile (issue 18: the first-run message, the log's path,
the live status line), from the same cold run (one real compile serves both)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# A child in a copy of the tree (the editable install's finder set aside, so that the copy is
# imported; PYTHONPATH points the compiling children at the copy too): which kernels' caches are
# cold before and after, whether the fused loop was compiled in the background, and which of the
# kernels' entry points (autopilot step, plant tick, fused loop) this process compiled or loaded.
# With `cli` it gets there by running `dodeca-sitl run` (the command line's `main`: the vehicle's
# `load_kernels`), which on the pseudo terminal the test gives it also shows what a person sees.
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
cli = {cli!r}
if cli:
    from sitl.app.cli import main
    assert main(cli) == 0
    background = FUSED_KERNEL not in sys.modules or "sitl.vehicle.fused_kernel" in sys.modules
else:
    jitcache.load_kernels()
    background = FUSED_KERNEL not in sys.modules and jitcache._fused_child is not None
import sitl.autopilot.kernel, sitl.physics.step
assert sitl.autopilot.kernel.__file__.startswith({root!r}), sitl.autopilot.kernel.__file__
from sitl.vehicle import fused
module = jitcache.fused_loop(wait=True)
entry = (sitl.autopilot.kernel.step, sitl.physics.step.tick, module._run)
compiled_here = [sum(f.stats.cache_misses.values()) for f in entry]
loaded = [sum(f.stats.cache_hits.values()) for f in entry]
after = [cache_is_cold(m) for m in kernels]
print("JSON " + json.dumps({{"before": before, "after": after, "background": background,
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


def _env(root: Path, cache: Path) -> dict[str, str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(root))
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def _child(code: str, root: Path, cache: Path, cli: list[str] | None = None) -> object:
    out = subprocess.run(
        [sys.executable, "-c", code.format(root=str(root), cli=cli)],
        env=_env(root, cache),
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1].removeprefix("JSON "))


def _on_a_terminal(root: Path, cache: Path, log: Path) -> tuple[str, dict]:
    """`dodeca-sitl run` for 3 s of sim time at --speed 2 under a pseudo terminal, in the copy:
    its output, and the child's JSON line."""
    import pexpect

    cli = ["run", "--duration", "3", "--speed", "2", "--log", str(log), "--listen",
           "127.0.0.1:0", "--out", "udp:127.0.0.1:9"]  # fmt: skip
    child = pexpect.spawn(
        sys.executable,
        ["-c", _CHILD.format(root=str(root), cli=cli)],
        env=_env(root, cache),
        cwd=str(root),
        encoding="utf-8",
        timeout=600,
        dimensions=(40, 250),
    )
    child.expect(pexpect.EOF)
    child.close()
    out = str(child.before)
    assert child.exitstatus == 0, out[-3000:]
    line = next(x for x in reversed(out.splitlines()) if x.startswith("JSON "))
    return out, json.loads(line.removeprefix("JSON "))


def _check_terminal_output(out: str, log: Path, cold: bool) -> None:
    """What a person sees (issue 18, item 3): on a cold cache that the kernels compile and how
    long that took; the log's path at the start and the end; the live status line."""
    if cold:
        assert "dodeca-sitl: first run here: compiling the kernels" in out
        took = re.search(r"dodeca-sitl: kernels compiled in (\d+\.\d) s", out)
        assert took and float(took.group(1)) > 1.0, out[:2000]
    else:
        assert "compiling" not in out and "kernels compiled" not in out
    assert f"dodeca-sitl: logging to {log}" in out and f"dodeca-sitl: log {log}" in out
    assert out.index("logging to") < out.index("listening on") < out.index(f"log {log}\r")
    lines = [part for part in out.split("\r\x1b[2K")[1:] if "| peers" in part]
    assert len(lines) >= 3, out[-2000:]  # rewritten in place (carriage return, erase line)
    last = lines[-1].splitlines()[0]
    assert re.match(
        r"STABILIZE disarmed \| alt +-?\d+\.\d m \| +\d+\.\d m/s \| batt +\d+ % \| +\d+\.\dx \| "
        r"peers \d+ \| log ",
        last,
    ), last
    rtf = re.search(r"\| +(\d+\.\d)x \|", last)
    assert rtf and 1.0 <= float(rtf.group(1)) <= 3.0  # --speed 2, measured over the run


def test_one_first_run_fills_the_cache_and_an_edit_of_a_shared_file_empties_it(tmp_path):
    """The first run on an empty cache compiles the two kernels at once and the fused loop in the
    background (children write the cache, this process loads it); the second run loads all three.
    numba keys a function's cache on its own file; the autopilot kernel calls sitl/rotations.py
    and bakes in sitl/physics/layout.py's indices, so its cache is stamped with those files too
    (sitl/autopilot/__init__.py): an edit of either must make it cold, and an edit of
    rotations.py the plant's as well."""
    import shutil

    root = tmp_path / "src"
    for tree in ("sitl", "mavlink_bridge", "params"):
        shutil.copytree(ROOT / tree, root / tree, ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    out, first = _on_a_terminal(root, cache, tmp_path / "first.mcap")
    assert first == {
        "before": [True, True, True],
        "after": [False, False, False],
        "background": True,
        "compiled_here": [0, 1, 0],  # the plant here while a child compiles the autopilot
        "loaded": [1, 0, 1],
        "ready": True,
    }
    _check_terminal_output(out, tmp_path / "first.mcap", cold=True)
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
    out, _ = _on_a_terminal(root, cache, tmp_path / "again.mcap")
    _check_terminal_output(out, tmp_path / "again.mcap", cold=False)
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
