"""The dependency rules of DESIGN.md §2, checked on the import statements of the source."""

from __future__ import annotations

import ast
import pathlib

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "platform" / "safex"


def _imports(path: pathlib.Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _modules() -> list[tuple[str, set[str]]]:
    return [(str(p.relative_to(SRC)), _imports(p)) for p in sorted(SRC.rglob("*.py"))]


def _uses(imports: set[str], package: str) -> bool:
    return any(name == package or name.startswith(package + ".") for name in imports)


@pytest.mark.parametrize(("module", "imports"), _modules(), ids=[m for m, _ in _modules()])
def test_dependency_rules(module: str, imports: set[str]) -> None:
    safex = {n.split(".")[1] for n in imports if n.startswith("safex.") and n.count(".") >= 1}
    if module.startswith("core/"):
        assert not safex, f"core must not import safex.{safex}"
    if module.startswith("envs/"):
        assert safex <= {"core", "envs"}, f"envs may import only core, got {safex}"
    if module.startswith("workers/"):
        assert "algorithms" not in safex, "workers never import algorithms"
    if _uses(imports, "ray"):
        assert module.startswith("orchestration/") or module.endswith("/actor.py"), (
            "only orchestration and the */actor.py shims import ray")
    if _uses(imports, "mlflow"):
        assert module == "eval/tracking.py", "only eval/tracking.py imports mlflow"
