"""The shape of the code a newcomer reads: small modules, short functions, imports at the top, no import circle.

A module in studio/, cad/ or objects/ is at most MAX_MODULE_LINES lines, a function at most
MAX_FUNCTION_LINES, and a function body imports nothing, except to defer a heavy dependency
(DEFERRED: the simulator, the browser server and what stands on them, dask, matplotlib) so that
`studio --help` and `studio plan` start without pybullet, MuJoCo or viser. ALLOWLIST holds the files
being split right now; remove an entry once its file passes.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("studio", "cad", "objects")
MAX_MODULE_LINES = 520
MAX_FUNCTION_LINES = 90

#: Files other work is splitting at the moment: module length, function length and imports are not checked.
ALLOWLIST: frozenset[str] = frozenset()

#: What a function may import: modules that load pybullet, MuJoCo, viser, dask, optuna or matplotlib.
DEFERRED = ("studio.sim", "studio.sim.mujoco_", "studio.server", "studio.session", "studio.detection",
            "studio.sensing_plot", "distributed", "matplotlib", "studio.optimise.search")


def _modules() -> list[tuple[str, ast.Module, int]]:
    out = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            out.append((path.relative_to(ROOT).as_posix(), ast.parse(text, filename=str(path)), len(text.splitlines())))
    return out


def _functions(tree: ast.Module) -> list[ast.FunctionDef | ast.AsyncFunctionDef]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]


def _imported(node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    return [node.module or ""] if node.level == 0 else ["." * node.level + (node.module or "")]


def test_the_walk_sees_the_packages():
    seen = {name for name, _, _ in _modules()}
    assert {"studio/session/__init__.py", "studio/batch/schema.py", "cad/part.py", "objects/library.py"} <= seen


def test_no_module_is_too_long():
    long = [f"{name}: {lines} lines" for name, _, lines in _modules()
            if lines > MAX_MODULE_LINES and name not in ALLOWLIST]
    assert not long, f"split these modules (at most {MAX_MODULE_LINES} lines): {long}"


def test_no_function_is_too_long():
    long = [f"{name}:{f.lineno} {f.name}: {f.end_lineno - f.lineno + 1} lines"
            for name, tree, _ in _modules() if name not in ALLOWLIST
            for f in _functions(tree) if f.end_lineno is not None and f.end_lineno - f.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"split these functions (at most {MAX_FUNCTION_LINES} lines): {long}"


def _defers(module: str, imported: str) -> bool:
    """Importing `imported` inside a function of `module` keeps a heavy dependency out of the module's import."""
    found = [d for d in DEFERRED if imported == d or imported.startswith(d if d.endswith("_") else d + ".")]
    heavy = max(found, key=len, default=None)  # the MuJoCo modules are deferred inside the simulator too
    return heavy is not None and not module.startswith(heavy.replace(".", "/"))


def test_functions_import_only_to_defer_a_heavy_dependency():
    inside = []
    for name, tree, _ in _modules():
        if name in ALLOWLIST:
            continue
        for f in _functions(tree):
            for node in ast.walk(f):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    inside += [f"{name}:{node.lineno} in {f.name}: {m}" for m in _imported(node)
                               if not _defers(name, m)]
    assert not inside, f"import these at the top of the module: {inside}"


def _module_name(path: str) -> str:
    parts = path.removesuffix(".py").split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Module -> the studio/cad/objects modules it imports at module level (a parent package is not an edge)."""
    modules = {_module_name(name): tree for name, tree, _ in _modules()}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, tree in modules.items():
        for node in tree.body:
            if isinstance(node, ast.Import):
                graph[module] |= {a.name for a in node.names if a.name in modules}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                subs = {f"{node.module}.{a.name}" for a in node.names} & set(modules)
                graph[module] |= subs
                if node.module in modules and len(subs) < len(node.names):  # names from the module itself
                    graph[module].add(node.module)
        graph[module].discard(module)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str]:
    """One import circle as a path, or []."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str]:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return []

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return []


def test_the_cycle_finder_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) == []


def test_no_import_circle_among_the_modules():
    circle = _cycle(_import_graph())
    assert not circle, f"import circle: {' -> '.join(circle)}"


def test_a_deferred_import_is_one_of_a_heavy_dependency_from_outside_it():
    assert _defers("studio/commands/simulate.py", "studio.sim.trial")
    assert _defers("studio/batch/evaluate.py", "studio.sim")
    assert not _defers("studio/sim/grasp_start.py", "studio.sim.trial")  # already inside the simulator
    assert _defers("studio/sim/planner_check.py", "studio.sim.mujoco_planned")  # MuJoCo only when asked for
    assert not _defers("studio/sim/mujoco_trial.py", "studio.sim.mujoco_scene")
    assert not _defers("studio/commands/plan.py", "objects.library")
    assert not _defers("studio/commands/plan.py", "studio.simulator_notes")  # a prefix of a name is not the package
