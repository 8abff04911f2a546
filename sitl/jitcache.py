"""The compiled kernels' first run: both compiled at once, on two cores.

The plant kernel (`sitl.physics.step`) and the autopilot kernel (`sitl.autopilot.kernel`) compile
when they are first imported, about 8 s of CPU each, and are cached on disk by numba
(`cache=True`), so that later runs load them in about a second. Compiled one after the other, a
first run would take the sum. `load_kernels()` takes the maximum instead: when the autopilot
kernel's cache is cold, a child interpreter compiles it (and writes numba's cache) while this
process compiles the plant kernel; then this process imports the autopilot kernel from the cache
the child wrote. The child compiles the recorder's MAVLink functions (`sitl.log.codec_numba`,
~2 s) too when their cache is cold. With a warm cache nothing is started. The vehicle's fused
steady-flight loop (`sitl.vehicle.fused_kernel`), which links both kernels' functions, can only
compile after them (~1.5 s): on a cold cache a second child compiles it in the background
(loading the two kernels from the cache just written) while this process starts flying on the
step-by-step path, which gives the same state bit for bit; `fused_loop()` hands the loop over
once that child is done. So the first run waits for the slower of the two kernels, not for the
sum.

"Cold" means: numba's cache directory for the module (the one numba itself would use:
NUMBA_CACHE_DIR, else `__pycache__` beside the source, else the user-wide cache) holds no index
file (`<module>.<function>-<line>.py<ver>.nbi`) written by this numba for the source as it is
now (numba's index records a stamp of the source; this check compares it as numba does). A wrong
verdict costs only time: a needless child on a warm cache, or a compilation in this process on a
cold one. If the child fails (no numba, a cache that cannot be written) this process compiles
the kernel itself, as it would have without this module.

numba keys a function's cache on its own source file only, so a compiled function that calls
functions of other files (the plant's step calls its rotors, motors, rigid body...) would load
stale code after an edit of one of those. `share_source_stamp(group)` makes every file of a
group stamp its functions' caches with one hash of all of the group's sources: an edit of any
of them recompiles them all (sitl/physics/__init__.py declares the plant's group,
sitl/autopilot/__init__.py the autopilot kernel's: kernel.py with rotations.py and the plant's
layout.py).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

PLANT_KERNEL = "sitl.physics.step"
AUTOPILOT_KERNEL = "sitl.autopilot.kernel"
LOG_KERNEL = "sitl.log.codec_numba"  # the recorder's MAVLink batches (compiled with the autopilot)
FUSED_KERNEL = "sitl.vehicle.fused_kernel"  # steady flight: links both kernels (~1.5 s, after them)
_CHILD_ENV = "DODECA_JIT_CHILD"  # set in the child: it compiles, it starts nothing
_loaded = False
_fused_child: subprocess.Popen[bytes] | None = None  # compiling the fused loop, on a cold cache
_groups: dict[str, tuple[str, ...]] = {}  # source file -> every file of its group


@functools.lru_cache(maxsize=64)
def _group_hash(files: tuple[str, ...], stamps: tuple[tuple[float, int], ...]) -> bytes:
    """sha256 of the group's sources (numba's own stamp is the sha256 of one file); keyed on
    the files' mtimes and sizes, so an edit while the process runs is seen."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.encode())
        h.update(Path(f).read_bytes())
    return h.digest()


def _stamp_of(py_file: str) -> bytes | None:
    files = _groups.get(os.path.realpath(py_file))
    if files is None:
        return None
    stamps = tuple((os.stat(f).st_mtime, os.stat(f).st_size) for f in files)
    return _group_hash(files, stamps)


def share_source_stamp(files: list[Path], also: tuple[Path, ...] = ()) -> None:
    """Stamp numba's caches of the functions defined in `files` with one hash of `files` and
    `also` (module docstring). Call it before those files define their compiled functions (a
    function's cache picks its locator when it is decorated)."""
    from numba.core import caching

    group = tuple(sorted({os.path.realpath(p) for p in [*files, *also]}))
    for f in files:
        _groups[os.path.realpath(f)] = group
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    classes = getattr(impl, "_locator_classes", None)
    if classes is None or any(getattr(c, "_dodeca_group", False) for c in classes):
        return
    grouped = []
    for base in list(classes):
        if not issubclass(base, caching._SourceFileBackedLocatorMixin):
            continue

        class _Grouped(base):  # type: ignore[misc, valid-type]
            _dodeca_group = True

            def get_source_stamp(self) -> Any:
                stamp = _stamp_of(self._py_file)
                return super().get_source_stamp() if stamp is None else stamp

            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                if os.path.realpath(py_file) not in _groups:
                    return None  # not ours: numba's own locators follow
                return super().from_function(py_func, py_file)

        _Grouped.__name__ = _Grouped.__qualname__ = f"Grouped{base.__name__}"
        grouped.append(_Grouped)
    classes[:0] = grouped  # numba's list, read when each cached function is decorated


def stamp_fused_loop() -> None:
    """Declare the stamp group of the fused loop (`FUSED_KERNEL`): it compiles the plant's and
    the autopilot's functions into its own library, so its cache is stamped with their sources
    and sitl/rotations.py. Here, not in its module, so that `cache_is_cold` can judge its cache
    before anything imports it (which would compile it)."""
    sitl = Path(__file__).resolve().parent
    share_source_stamp(
        [sitl / "vehicle" / "fused_kernel.py"],
        also=(
            *sorted((sitl / "physics").glob("*.py")),
            *sorted((sitl / "physics" / "sensors").glob("*.py")),
            *sorted((sitl / "autopilot").glob("*.py")),
            sitl / "rotations.py",
        ),
    )


def _source(module: str) -> Path | None:
    spec = importlib.util.find_spec(module)
    return Path(spec.origin) if spec is not None and spec.origin else None


def cache_is_cold(module: str) -> bool:
    """True when numba's cache holds no index for `module` as its source is now."""
    src = _source(module)
    if src is None:
        return False
    try:
        from numba.core import caching
    except ImportError:
        return False
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    directory = found = None
    for locator in getattr(impl, "_locator_classes", ()):
        try:
            found = locator.from_function(cache_is_cold, str(src))
        except Exception:  # noqa: BLE001 - a locator that does not apply here
            found = None
        if found is not None:
            directory = Path(found.get_cache_path())
            break
    if directory is None or found is None or not directory.is_dir():
        return True
    try:
        stamp = found.get_source_stamp()  # what numba's index records of the source
    except (OSError, AttributeError):
        return True
    version = getattr(caching, "numba", None)
    version = getattr(version, "__version__", None)
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}"
    for index in directory.glob(f"{src.stem}.*.{tag}.nbi"):
        try:
            with open(index, "rb") as fh:
                if pickle.load(fh) != version:
                    continue
                if pickle.loads(fh.read())[0] == stamp:
                    return False
        except Exception:  # noqa: BLE001 - an unreadable or foreign index: not ours to trust
            continue
    return True


# the child: each module imported, then its warm_up() called if it has one (a module whose
# functions compile at their first call, not at import)
_CHILD_CODE = """import importlib
for name in {modules}:
    getattr(importlib.import_module(name), "warm_up", lambda: None)()
"""


def _compile_in_child(*modules: str) -> subprocess.Popen[bytes] | None:
    """Start a child interpreter that imports (so compiles and caches) `modules`, in order."""
    module = modules[0]
    src = _source(module)
    if src is None:
        return None
    root = src.parents[len(module.split(".")) - 1]  # the directory that holds the `sitl` package
    env = dict(os.environ)
    env[_CHILD_ENV] = "1"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH", "")) if p)
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _CHILD_CODE.format(modules=list(modules))],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None


def load_kernels(plant: bool = True, autopilot: bool = True) -> None:
    """Import the compiled kernels asked for, compiling the two in parallel on a cold cache.
    Raises ImportError as the imports would (numba missing)."""
    global _loaded, _fused_child
    if _loaded or not (plant and autopilot) or os.environ.get(_CHILD_ENV):
        if plant:
            importlib.import_module(PLANT_KERNEL)
        if autopilot:
            importlib.import_module(AUTOPILOT_KERNEL)
        return
    child = None
    # the recorder's kernel too (its first run would compile it later, alone, ~2 s)
    cold = [m for m in (AUTOPILOT_KERNEL, LOG_KERNEL) if m not in sys.modules and cache_is_cold(m)]
    if cold:
        child = _compile_in_child(*cold)
    try:
        importlib.import_module(PLANT_KERNEL)
    finally:
        if child is not None:
            try:
                child.wait(timeout=600)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
    importlib.import_module(AUTOPILOT_KERNEL)
    if FUSED_KERNEL not in sys.modules and _fused_child is None:
        stamp_fused_loop()
        if cache_is_cold(FUSED_KERNEL):  # it links both: compiled once they are in the cache
            _fused_child = _compile_in_child(PLANT_KERNEL, AUTOPILOT_KERNEL, FUSED_KERNEL)
        if _fused_child is None:
            importlib.import_module(FUSED_KERNEL)
    _loaded = True


def fused_loop(wait: bool) -> Any:
    """The fused steady-flight loop's module (`FUSED_KERNEL`), or None while the background
    child still compiles it and `wait` is False. Imported here when no child runs (it then
    compiles in this process if its cache is cold, as when the child failed)."""
    global _fused_child
    module = sys.modules.get(FUSED_KERNEL)
    if module is not None:
        return module
    child = _fused_child
    if child is not None:
        if not wait and child.poll() is None:
            return None
        child.wait()
        _fused_child = None
    return importlib.import_module(FUSED_KERNEL)


def entry_point(dispatcher: Any) -> Any:
    """The compiled function behind a numba dispatcher with one signature: calling it skips the
    dispatcher's type resolution (about 0.3 us a call). The dispatcher if numba hides it."""
    overloads = getattr(dispatcher, "overloads", {})
    if len(overloads) == 1:
        entry = getattr(next(iter(overloads.values())), "entry_point", None)
        if callable(entry):
            return entry
    return dispatcher
