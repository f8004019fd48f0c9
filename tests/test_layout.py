"""The package's shape: one import name, one-way arrows between its layers, torch-free core.

Layers, lowest first: the simulator core (everything in ``ctr_oct_env`` but the folders below),
``ctr_oct_env.baselines`` (from ``baselines/``), ``ctr_oct_env.agents`` (from ``agents/``), and
the applications ``ctr_oct_env.cli`` and ``ctr_oct_env.bench``. A module imports only from its
own layer or below, so the physics never depends on the servo, the agents or the command line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = ("core", "baselines", "agents", "apps")
APPS = ("cli", "bench")


def _layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "ctr_oct_env" or len(parts) == 1:
        return "core"
    if parts[1] in APPS:
        return "apps"
    return parts[1] if parts[1] in LAYERS else "core"


def _modules() -> list[tuple[str, Path]]:
    out = []
    for prefix, folder in (
        ("ctr_oct_env", ROOT / "ctr_oct_env"),
        ("ctr_oct_env.baselines", ROOT / "baselines"),
        ("ctr_oct_env.agents", ROOT / "agents"),
    ):
        for file in sorted(folder.rglob("*.py")):
            rel = file.relative_to(folder).with_suffix("")
            name = ".".join([prefix, *rel.parts]).removesuffix(".__init__")
            out.append((name, file))
    return out


def _imports(file: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(file.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


@pytest.mark.parametrize(("module", "file"), _modules(), ids=lambda v: str(v))
def test_imports_point_down_the_layers(module: str, file: Path) -> None:
    own = LAYERS.index(_layer(module))
    for name in _imports(file):
        top = name.split(".")[0]
        assert top not in ("agents", "baselines"), f"{module}: import ctr_oct_env.{name}"
        if top == "ctr_oct_env":
            assert LAYERS.index(_layer(name)) <= own, f"{module} ({_layer(module)}) imports {name}"


def test_a_step_of_any_id_runs_through_one_stack() -> None:
    """One simulator, task and env base serve the plane and the volume: a step of a 3-D id
    enters none of the alias modules of the earlier 3-D twins, and the plane and the volume
    step enter the same simulator, task and env base files."""
    from ctr_oct_env.bench.layout import step_files

    plane, volume = set(step_files("CTROCT-Coords-v1")), set(step_files("CTROCT3D-Coords-v1"))
    assert not volume & {"simulator3d.py", "tasks3d.py", "envs/base3d.py"}
    shared = {"simulator.py", "tasks.py", "envs/base.py", "joints.py"}
    assert shared <= plane and shared <= volume
