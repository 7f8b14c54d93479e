"""The package layering of safex, checked on the import statements of the source.

Layers, lowest first (LAYERS below; the CLI module is L7 and ``__main__`` sits above the CLI
it runs). A module may import its own package, any package of a lower layer and the
top-level ``safex`` module (``from safex import __version__``), never a package of its own
layer or above. Imports inside functions count: a lazy import is still a dependency, it
only moves the cost. The order keeps the numerics (core) and the envs free of the training
stack, the algorithms free of the actors that run them, and everything below orchestration
free of Ray and MLflow, so each layer can be tested and reused without the ones above it.
"""

from __future__ import annotations

import ast
import pathlib
import textwrap

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "platform" / "safex"

LAYERS: dict[str, int] = {
    "core": 0,
    "envs": 1, "models": 1,
    "algorithms": 2,
    "workers": 3, "learners": 3,
    "eval": 4,
    "config": 5, "dashboard": 5,
    "orchestration": 6,
    "cli": 7,
    "__main__": 8,  # `python -m safex`: the entry point above the CLI it runs
}
TOP = "safex"  # the top-level module itself: `safex/__init__.py` (only __version__ lives there)


def package_of(module: str) -> str:
    """The layer key of a module path relative to SRC: ``eval/service.py`` -> ``eval``,
    ``cli.py`` -> ``cli``, ``__init__.py`` -> ``safex``."""
    parts = pathlib.PurePosixPath(module).with_suffix("").parts
    if parts == ("__init__",):
        return TOP
    return parts[0]


def _absolute(module: str, node: ast.ImportFrom) -> str | None:
    """The absolute module a (possibly relative) ``from ... import`` names."""
    if node.level == 0:
        return node.module
    here = ["safex", *pathlib.PurePosixPath(module).with_suffix("").parts]
    base = here[:-node.level]  # a module's own package is one level up from it
    if len(base) < 1:
        return None
    return ".".join([*base, *([node.module] if node.module else [])])


def imported_modules(module: str, source: str) -> set[str]:
    """Every absolute module name ``source`` imports anywhere (function bodies included).

    ``from safex import eval`` names the subpackage ``safex.eval``, so it counts as an import
    of that package rather than of the top-level module.
    """
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, node)
            if target is None:
                continue
            if target == TOP:
                names.update(f"{TOP}.{a.name}" if a.name in LAYERS else TOP for a in node.names)
            else:
                names.add(target)
    return names


def _uses(imports: set[str], package: str) -> bool:
    return any(name == package or name.startswith(package + ".") for name in imports)


def violations(module: str, source: str) -> list[str]:
    """Every dependency rule ``module`` (a path relative to SRC) breaks, one message each."""
    imports = imported_modules(module, source)
    own = package_of(module)
    out: list[str] = []
    used = sorted({name.split(".")[1] for name in imports if name.startswith(f"{TOP}.")})
    if own == TOP:
        out += [f"{module} imports safex.{pkg}: safex/__init__.py must import nothing of "
                "safex (importing the package stays cheap)" for pkg in used]
    elif own not in LAYERS:
        out.append(f"{module}: package {own!r} has no layer; add it to LAYERS in "
                   "tests/test_architecture.py")
    else:
        mine = LAYERS[own]
        for pkg in used:
            if pkg == own:
                continue
            if pkg not in LAYERS:
                out.append(f"{module} imports safex.{pkg}, a package with no layer")
            elif LAYERS[pkg] >= mine:
                where = "the same layer" if LAYERS[pkg] == mine else "a higher layer"
                out.append(f"{module} ({own}, L{mine}) imports safex.{pkg} ({pkg}, "
                           f"L{LAYERS[pkg]}): {where}; only lower layers may be imported")
    if own == "workers" and "algorithms" in used:
        out.append(f"{module} imports safex.algorithms: rollout workers stay algorithm-agnostic")
    if _uses(imports, "ray") and not (own == "orchestration" or module.endswith("/actor.py")):
        out.append(f"{module} imports ray: only orchestration and the */actor.py shims do")
    if _uses(imports, "mlflow") and module != "eval/tracking.py":
        out.append(f"{module} imports mlflow: only eval/tracking.py does")
    return out


def _modules() -> list[str]:
    return [str(p.relative_to(SRC)) for p in sorted(SRC.rglob("*.py"))]


@pytest.mark.parametrize("module", _modules())
def test_dependency_rules(module: str) -> None:
    found = violations(module, (SRC / module).read_text())
    assert not found, "\n".join(found)


def test_every_top_level_package_has_a_layer() -> None:
    names = {p.name if p.is_dir() else p.stem for p in SRC.iterdir()
             if (p.is_dir() and (p / "__init__.py").exists()) or p.suffix == ".py"}
    assert names - {"__init__"} <= set(LAYERS), sorted(names - {"__init__"} - set(LAYERS))


# --- the checker itself -------------------------------------------------------------------

def _check(module: str, code: str) -> list[str]:
    return violations(module, textwrap.dedent(code))


def test_checker_catches_upward_and_sideways_imports() -> None:
    upward = _check("eval/service.py", """
        def later():
            from safex.orchestration.trial import METRIC_NAMES  # inside a function: counts
    """)
    assert upward == ["eval/service.py (eval, L4) imports safex.orchestration "
                      "(orchestration, L6): a higher layer; only lower layers may be imported"]
    sideways = _check("envs/engine.py", "import safex.models.actor_critic\n")
    assert sideways == ["envs/engine.py (envs, L1) imports safex.models (models, L1): the "
                        "same layer; only lower layers may be imported"]
    assert "config/sweep.py (config, L5) imports safex.dashboard" in _check(
        "config/sweep.py", "from safex import dashboard\n")[0]
    # Relative imports resolve against the module's own package.
    assert "imports safex.eval (eval, L4)" in _check("core/gae.py", "from ..eval import x\n")[0]
    assert _check("eval/service.py", "from . import metrics\n") == []


def test_checker_allows_lower_layers_own_package_and_version() -> None:
    assert _check("orchestration/sweep.py", """
        import ray
        from safex import __version__
        from safex.config.sweep import load_sweep
        from safex.orchestration.callbacks import MlflowCallback
        from safex.eval import metrics
    """) == []
    assert _check("cli.py", "from safex.orchestration.sweep import run_sweep\n") == []


def test_checker_keeps_init_empty_and_ray_mlflow_confined() -> None:
    assert _check("__init__.py", "from safex.core import gae\n") == [
        "__init__.py imports safex.core: safex/__init__.py must import nothing of safex "
        "(importing the package stays cheap)"]
    assert _check("eval/leaderboard.py", "import ray\n") == [
        "eval/leaderboard.py imports ray: only orchestration and the */actor.py shims do"]
    assert _check("eval/actor.py", "import ray\n") == []
    assert _check("dashboard/report.py", "from mlflow import MlflowClient\n") == [
        "dashboard/report.py imports mlflow: only eval/tracking.py does"]
    assert _check("workers/rollout.py", "from safex.algorithms import registry\n") == [
        "workers/rollout.py imports safex.algorithms: rollout workers stay algorithm-agnostic"]
    assert "package 'plugins' has no layer" in _check("plugins/x.py", "")[0]
