"""experiments/README.md lists every sweep file, and benchmarks/RESULTS.md (the thesis
results they target) names only files that exist: a new sweep file without its line, a
results file renamed or a row anchor dropped fails here, not in a reader's browser."""

from __future__ import annotations

import pathlib
import re

import yaml

REPO = pathlib.Path(__file__).resolve().parents[2]
EXPERIMENTS = REPO / "experiments"
INDEX = EXPERIMENTS / "README.md"
RESULTS = REPO / "benchmarks" / "RESULTS.md"

ROW = re.compile(r"^\| `([^`]+\.yaml)` \|(.*)$", re.M)
RESULTS_PATH = re.compile(r"benchmarks/results/[^\s`)\]|,;]+")
LINK = re.compile(r"\]\(([^)\s]+)\)")
ANCHOR = re.compile(r'<a id="([^"]+)"></a>')


def _yaml_files() -> list[str]:
    return sorted(str(p.relative_to(EXPERIMENTS)) for p in EXPERIMENTS.rglob("*.yaml"))


def _index_rows() -> dict[str, str]:
    """File (relative to experiments/) -> the rest of its table row."""
    return dict(ROW.findall(INDEX.read_text(encoding="utf-8")))


def _extended() -> set[pathlib.Path]:
    """Every file some YAML under experiments/ names in its ``extends:``."""
    used = set()
    for path in EXPERIMENTS.rglob("*.yaml"):
        bases = (yaml.safe_load(path.read_text()) or {}).get("extends") or []
        for base in [bases] if isinstance(bases, str) else bases:
            used.add((path.parent / base).resolve())
    return used


def test_every_yaml_under_experiments_has_a_row_in_its_readme() -> None:
    files = _yaml_files()
    assert len(files) >= 25, "the glob found too few files: is EXPERIMENTS right?"
    rows = _index_rows()
    missing = [f for f in files if f not in rows]
    assert not missing, f"experiments/README.md has no row for {missing}"
    stale = [f for f in rows if f not in files]
    assert not stale, f"experiments/README.md lists files that do not exist: {stale}"


def test_a_file_without_a_name_is_an_include_that_another_file_extends() -> None:
    """Includes (no ``name``: not a sweep on their own) are listed as such, and something
    extends each; every sweep (a ``name``) links its status row in RESULTS.md."""
    rows, used = _index_rows(), _extended()
    for rel in _yaml_files():
        path = EXPERIMENTS / rel
        if "name" in (yaml.safe_load(path.read_text()) or {}):
            assert "RESULTS.md#" in rows[rel], f"{rel}: no status link to benchmarks/RESULTS.md"
        else:
            assert path.resolve() in used, f"{rel} has no name and nothing extends it"
            assert "include, not a sweep" in rows[rel], f"{rel}: say it is an include"


def test_status_links_land_on_rows_of_results_md() -> None:
    anchors = set(ANCHOR.findall(RESULTS.read_text(encoding="utf-8")))
    assert len(anchors) >= 25
    linked = set(re.findall(r"RESULTS\.md#([\w-]+)", INDEX.read_text(encoding="utf-8")))
    assert linked, "experiments/README.md links no row of RESULTS.md"
    assert not linked - anchors, f"RESULTS.md has no row with id {sorted(linked - anchors)}"


def test_every_results_path_and_link_of_results_md_exists() -> None:
    text = RESULTS.read_text(encoding="utf-8")
    paths = set(RESULTS_PATH.findall(text))
    assert len(paths) >= 10, "the pattern found too few results paths"
    missing = sorted(p for p in paths if not (REPO / p).exists())
    assert not missing, f"RESULTS.md names results files that do not exist: {missing}"
    targets = [t.split("#")[0] for t in LINK.findall(text) if "://" not in t]
    broken = sorted(t for t in targets if t and not (RESULTS.parent / t).exists())
    assert not broken, f"RESULTS.md links to paths that do not exist: {broken}"


def test_every_sweep_file_results_md_names_exists() -> None:
    named = set(re.findall(r"`([\w/]+\.yaml)`", RESULTS.read_text(encoding="utf-8")))
    assert named
    missing = sorted(f for f in named if not (EXPERIMENTS / f).exists())
    assert not missing, f"RESULTS.md names sweep files that do not exist: {missing}"
