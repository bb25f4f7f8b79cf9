"""The import graph holds the direction of docs/architecture.md and keeps each heavy dependency in one place."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("studio", "cad", "objects")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _modules():
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            yield path.relative_to(ROOT).as_posix(), _imports(path)


def _uses(names: set[str], top: str) -> bool:
    return any(n == top or n.startswith(top + ".") for n in names)


HEAVY = {
    "viser": ("studio/server/",),
    "pybullet": ("studio/sim/",),
    "pybullet_data": ("studio/sim/",),
    "pybullet_utils": ("studio/sim/",),
    "mujoco": ("studio/sim/mujoco_",),
    "manifold3d": ("cad/",),
    "dask": ("studio/engine.py",),
    "distributed": ("studio/engine.py",),
    "optuna": ("studio/optimise/search.py",),
}

PURE = ("cad/", "objects/", "studio/mechanism.py", "studio/mechanisms/", "studio/finger.py", "studio/grasp/",
        "studio/design.py", "studio/design_fields.py", "studio/design_provenance.py", "studio/planar.py",
        "studio/sensors.py", "studio/sensing.py", "studio/firmware.py")
FORBIDDEN_FOR_PURE = ("studio.sim", "studio.server", "studio.cli", "studio.commands", "studio.session")


def test_the_walk_sees_the_foundation_modules():
    seen = {m for m, _ in _modules()}
    assert {"studio/design.py", "studio/mechanism.py", "studio/cli.py"} <= seen


def test_each_heavy_dependency_is_imported_in_its_one_place():
    offenders = []
    for module, names in _modules():
        for dep, places in HEAVY.items():
            if _uses(names, dep) and not module.startswith(places):
                offenders.append(f"{module} imports {dep}")
    assert not offenders, offenders


def test_pure_stages_never_import_sim_server_cli_or_session():
    offenders = []
    for module, names in _modules():
        if module.startswith(PURE):
            offenders += [f"{module} imports {n}" for n in names if n.startswith(FORBIDDEN_FOR_PURE)]
    assert not offenders, offenders


def test_cad_and_objects_do_not_depend_on_each_other_or_on_the_planner():
    offenders = []
    for module, names in _modules():
        if module.startswith("cad/") and (_uses(names, "objects") or _uses(names, "studio.grasp")):
            offenders.append(module)
        if module.startswith("objects/") and (_uses(names, "cad") or _uses(names, "studio.grasp")):
            offenders.append(module)
    assert not offenders, offenders


def test_server_goes_through_the_session_not_the_stages():
    offenders = []
    for module, names in _modules():
        if module.startswith("studio/server/"):
            offenders += [f"{module} imports {n}" for n in names if n.startswith(("studio.sim", "studio.grasp"))]
    assert not offenders, offenders
