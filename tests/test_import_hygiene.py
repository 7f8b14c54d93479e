"""The source root `platform/` must never shadow the stdlib `platform` module."""

from __future__ import annotations

import importlib.util
import pathlib
import shutil
import subprocess
import sys
import sysconfig

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_stdlib_platform_is_not_shadowed() -> None:
    origin = pathlib.Path(importlib.util.find_spec("platform").origin).resolve()
    assert origin.parent == pathlib.Path(sysconfig.get_paths()["stdlib"]).resolve()
    assert not (REPO / "platform" / "__init__.py").exists()


def test_platform_from_repo_root_is_stdlib() -> None:
    # `python -c` puts the cwd first on sys.path: the worst case for shadowing.
    out = subprocess.run(
        [sys.executable, "-c", "import platform, safex; print(platform.system(), safex.__file__)"],
        cwd=REPO, capture_output=True, text=True, check=True,
    ).stdout
    assert out.startswith("Linux ")
    assert "platform/safex/__init__.py" in out


def test_importing_safex_envs_does_not_import_torch_ray_mlflow() -> None:
    code = ("import sys, safex.envs, safex.cli; "
            "print(sorted(m for m in ('torch', 'ray', 'mlflow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_ruff_is_clean() -> None:
    ruff = shutil.which("ruff", path=str(pathlib.Path(sys.executable).parent)) or "ruff"
    result = subprocess.run([ruff, "check", "platform", "tests", "benchmarks"], cwd=REPO,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
