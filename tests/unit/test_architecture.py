"""The architecture's rules, checked on the source tree (issue 14): no import cycles, sizes a
person can hold.

- No import cycle between modules of `sitl` and `mavlink_bridge`, of any length. Every import
  statement counts, wherever it is (module level, inside a function, under TYPE_CHECKING): a
  module that imports another only for its type hints still depends on it. `lint-imports`
  checks the layers between packages; this test checks every pair of modules.
- No module over 800 lines; no class over 40 methods, counting the methods it inherits from the
  project's own classes (mixins) and the module functions it binds as methods
  (`name = module.function` in its body); `Vehicle` (sitl/vehicle/facade.py) at most 400 lines.

The import graph is read with `ast`, as grimp (import-linter's engine) reads it: `from a.b import
c` is an import of module `a.b.c` if there is one, else of `a.b`.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("sitl", "mavlink_bridge")
MAX_MODULE_LINES = 800
MAX_CLASS_METHODS = 40
FACADE = "sitl/vehicle/facade.py"
MAX_FACADE_LINES = 400


@dataclass
class _Module:
    name: str
    path: Path
    tree: ast.Module
    imports: set[str] = field(default_factory=set)  # project modules it imports
    # a local name -> what it is bound to by an import: (module, None) or (module, attribute)
    bindings: dict[str, tuple[str, str | None]] = field(default_factory=dict)
    functions: set[str] = field(default_factory=set)  # module-level defs
    classes: dict[str, ast.ClassDef] = field(default_factory=dict)  # module-level classes


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def _project() -> dict[str, _Module]:
    paths = sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
    mods = {}
    for p in paths:
        tree = ast.parse(p.read_text(encoding="utf-8"), filename=str(p))
        mods[_module_name(p)] = _Module(_module_name(p), p, tree)
    for m in mods.values():
        _read(m, mods)
    return mods


def _absolute(m: _Module, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = m.name.split(".")
    if m.path.name != "__init__.py":
        base.pop()  # a module's package
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _read(m: _Module, mods: dict[str, _Module]) -> None:
    """Imports (all of them, for the graph) and module-level bindings, functions, classes."""

    def project(name: str) -> str | None:
        # the project module a dotted name falls in (its longest known prefix), if any
        while name:
            if name in mods:
                return name
            name = name.rpartition(".")[0]
        return None

    for node in ast.walk(m.tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if (target := project(a.name)) is not None:
                    m.imports.add(target)
        elif isinstance(node, ast.ImportFrom):
            source = _absolute(m, node)
            if project(source) is None:
                continue
            for a in node.names:
                full = f"{source}.{a.name}"
                if full in mods:
                    m.imports.add(full)
                else:
                    m.imports.add(project(source) or source)
    m.imports.discard(m.name)  # a package's __init__ importing its own names is no cycle

    def top_level(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname:
                        m.bindings[a.asname] = (a.name, None)
            elif isinstance(node, ast.ImportFrom):
                source = _absolute(m, node)
                for a in node.names:
                    local = a.asname or a.name
                    full = f"{source}.{a.name}"
                    m.bindings[local] = (full, None) if full in mods else (source, a.name)
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                m.functions.add(node.name)
            elif isinstance(node, ast.ClassDef):
                m.classes[node.name] = node
            elif isinstance(node, ast.If):
                top_level(node.body)
                top_level(node.orelse)
            elif isinstance(node, ast.Try):
                top_level(node.body)
                for h in node.handlers:
                    top_level(h.body)

    top_level(m.tree.body)


# --- import cycles -------------------------------------------------------------------------


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        comp.append(top)
                        if top == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def _loop_through(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """One closed path through the component's first module (a -> b -> ... -> a)."""
    members = set(comp)
    start = comp[0]
    prev: dict[str, str] = {}
    queue = [start]
    for node in queue:  # breadth first: the shortest loop back to start
        for child in sorted(graph[node] & members):
            if child == start:
                path = [node]
                while path[-1] != start:
                    path.append(prev[path[-1]])
                return [start, *reversed(path[:-1]), start]
            if child not in prev:
                prev[child] = node
                queue.append(child)
    return comp


def test_the_import_graph_is_read() -> None:
    # guards the cycle test: a reader that found no imports would find no cycles
    mods = _project()
    assert "mavlink_bridge.handlers" in mods["mavlink_bridge.bridge"].imports
    assert "sitl.physics.plant" in mods["sitl"].imports
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _loop_through({"a": {"b"}, "b": {"c"}, "c": {"a"}}, ["a", "b", "c"]) == [
        "a",
        "b",
        "c",
        "a",
    ]


def test_no_import_cycles() -> None:
    mods = _project()
    graph = {name: m.imports & mods.keys() for name, m in mods.items()}
    cycles = _cycles(graph)
    report = [
        f"{len(c)} modules in a cycle: {', '.join(c)}; e.g. {' -> '.join(_loop_through(graph, c))}"
        for c in cycles
    ]
    assert not report, "\n".join(report)


# --- sizes ---------------------------------------------------------------------------------


def _resolve(m: _Module, expr: ast.expr) -> tuple[str, str] | None:
    """(module, name) that a Name or a module.attribute in `m` refers to, within the project."""
    mods = _project()
    if isinstance(expr, ast.Name):
        if expr.id in m.functions or expr.id in m.classes:
            return (m.name, expr.id)
        bound = m.bindings.get(expr.id)
        if bound is not None and bound[1] is not None and bound[0] in mods:
            return (bound[0], bound[1])
    elif isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Name):
        bound = m.bindings.get(expr.value.id)
        if bound is not None and bound[1] is None and bound[0] in mods:
            return (bound[0], expr.attr)
    return None


def _defined(module: str, name: str) -> tuple[_Module, str] | None:
    """Follow re-exports to the module that defines `name`."""
    mods = _project()
    seen = set()
    while (module, name) not in seen:
        seen.add((module, name))
        m = mods.get(module)
        if m is None:
            return None
        if name in m.functions or name in m.classes:
            return (m, name)
        bound = m.bindings.get(name)
        if bound is None or bound[1] is None:
            return None
        module, name = bound
    return None


def _methods(m: _Module, cls: ast.ClassDef, seen: frozenset[str] = frozenset()) -> set[str]:
    """The method names of a class: its defs, the project functions its body binds, and those of
    its project base classes (mixins), recursively."""
    names = set()
    for node in cls.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
            ref = _resolve(m, node.value)
            found = _defined(*ref) if ref is not None else None
            if found is not None and found[1] in found[0].functions:
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names.update(t.id for t in targets if isinstance(t, ast.Name))
    key = f"{m.name}.{cls.name}"
    for base in cls.bases:
        ref = _resolve(m, base)
        found = _defined(*ref) if ref is not None else None
        if found is None or found[1] not in found[0].classes:
            continue  # object, Protocol, Enum, ...: not ours
        bm, bname = found
        if f"{bm.name}.{bname}" not in seen | {key}:
            names |= _methods(bm, bm.classes[bname], seen | {key})
    return names


def test_methods_are_counted() -> None:
    # guards the size test: Vehicle's methods include the functions it binds from its modules
    facade = _project()["sitl.vehicle.facade"]
    vehicle = _methods(facade, facade.classes["Vehicle"])
    assert {"telemetry", "handle", "advance"} <= vehicle, sorted(vehicle)


def test_no_module_over_800_lines() -> None:
    long = []
    for m in _project().values():
        n = len(m.path.read_text(encoding="utf-8").splitlines())
        if n > MAX_MODULE_LINES:
            long.append(f"{m.path.relative_to(ROOT)}: {n} lines")
    assert not long, f"modules over {MAX_MODULE_LINES} lines: " + "; ".join(sorted(long))


def test_no_class_over_40_methods() -> None:
    big = []
    for m in _project().values():
        for node in ast.walk(m.tree):
            if isinstance(node, ast.ClassDef):
                n = len(_methods(m, node))
                if n > MAX_CLASS_METHODS:
                    big.append(f"{m.name}.{node.name}: {n} methods")
    assert not big, f"classes over {MAX_CLASS_METHODS} methods: " + "; ".join(sorted(big))


def test_vehicle_is_a_facade_of_at_most_400_lines() -> None:
    n = len((ROOT / FACADE).read_text(encoding="utf-8").splitlines())
    assert n <= MAX_FACADE_LINES, f"{FACADE}: {n} lines (at most {MAX_FACADE_LINES})"
