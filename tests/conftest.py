"""The suite's tiers, their order and time limits, and the check that a run leaves the
checkout as it found it.

A test's tier is its folder (the two checks at the top of `tests/` are `unit`), so a new
test file is tiered by where it lives, never by a marker someone has to remember:

    unit         numerics, configs, reports: no Ray, no training loop beyond a few steps
    envs         the env suite, rendering, the bridge's refusals
    integration  the trial loop, `safex train` / `eval`, in process
    distributed  Ray: `safex submit`, clusters, jobs
    learning     learning curves (CPU-bound for minutes)

`make test-fast` runs `-m "unit or envs"`; `make test` runs everything, fast tiers first
(a stable sort, so each file keeps its order and its module fixtures), in two pytest-xdist
processes that take whole files (`--dist loadfile`: a module fixture stays in one process;
the checkout check below runs once, in the controller). Each tier has its
own per-test timeout (pytest-timeout's signal method: a hang fails that one test with a
traceback and the run goes on).
"""

from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

TESTS = pathlib.Path(__file__).resolve().parent
REPO = TESTS.parent
TIERS = ("unit", "envs", "integration", "distributed", "learning")
FAST_TIERS = ("unit", "envs")
# Seconds per test; a loaded 2-core CI machine runs the slowest test of each tier in under a
# fifth of this (unit 6 s, envs 20 s, integration 70 s, distributed 300 s, learning 200 s).
TIMEOUT_S = {"unit": 180, "envs": 300, "integration": 600, "distributed": 1200,
             "learning": 1200}
# Created by any run and ignored by git: not a change to the checkout.
RUN_DEBRIS = ("__pycache__", ".pytest_cache", ".ruff_cache", "MUJOCO_LOG.TXT")


def tier_of(path: pathlib.Path) -> str:
    """The tier of a test file: its first folder under tests/ (`unit` at the top)."""
    parts = path.resolve().relative_to(TESTS).parts
    if len(parts) == 1:
        return "unit"
    if parts[0] not in TIERS:
        raise pytest.UsageError(f"{path}: tests live in one of tests/{{{','.join(TIERS)}}}/")
    return parts[0]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        tier = tier_of(item.path)
        item.add_marker(getattr(pytest.mark, tier))
        if item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(TIMEOUT_S[tier]))
    items.sort(key=lambda item: TIERS.index(tier_of(item.path)))


@pytest.fixture(autouse=True)
def _fast_tiers_start_no_ray(request: pytest.FixtureRequest):
    """A unit or envs test that starts Ray belongs in `distributed`: say so."""
    yield
    if tier_of(request.node.path) in FAST_TIERS and "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            ray.shutdown()
            pytest.fail(f"{request.node.nodeid} started Ray: move it to tests/distributed/")


def _checkout_state() -> set[str] | None:
    """Every path git reports as changed, untracked or ignored, less run debris; None
    outside a git checkout (an installed copy of the tests)."""
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--ignored", "--untracked-files=all"],
                             cwd=REPO, capture_output=True, text=True, timeout=60, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    paths = set()
    for line in out.stdout.splitlines():
        path = line[3:]
        if not any(part in RUN_DEBRIS for part in pathlib.PurePosixPath(path).parts):
            paths.add(line)
    return paths


def pytest_sessionstart(session: pytest.Session) -> None:
    session.config.stash[_BEFORE] = _checkout_state()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    before = session.config.stash.get(_BEFORE, None)
    if before is None or hasattr(session.config, "workerinput"):
        return
    after = _checkout_state() or set()
    changed = sorted(after ^ before)
    if changed:
        shown = "\n  ".join(changed[:30]) + ("\n  ..." if len(changed) > 30 else "")
        print(f"\nthe test run changed the checkout ({len(changed)} paths; tests write "
              f"into tmp_path only):\n  {shown}", file=sys.stderr)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_BEFORE = pytest.StashKey[set[str] | None]()
