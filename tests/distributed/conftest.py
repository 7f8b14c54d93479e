"""One embedded Ray for the in-process distributed tests, started the way `safex submit` does."""

from __future__ import annotations

import os
import pathlib
import textwrap
from collections.abc import Iterator

import pytest
import ray

from safex.orchestration.sweep import init_local_ray

# What `init_local_ray` changes in this process for its single-machine mode, put back when
# the embedded Ray stops, so later tests see the environment they would see alone.
_RAY_ENVIRONMENT = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_worker_niceness")
_saved: dict[str, object] = {}


def _start_ray() -> None:
    from ray._private import ray_constants

    if not _saved:
        _saved.update({key: os.environ.get(key) for key in _RAY_ENVIRONMENT})
        _saved["ENABLE_RAY_CLUSTER"] = ray_constants.ENABLE_RAY_CLUSTER
    init_local_ray(num_cpus=2)


def _stop_ray() -> None:
    if not _saved:
        return
    from ray._private import ray_constants

    ray.shutdown()
    ray_constants.ENABLE_RAY_CLUSTER = _saved.pop("ENABLE_RAY_CLUSTER")
    for key in _RAY_ENVIRONMENT:
        value = _saved.pop(key)
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = str(value)


def _uses_ray(item: pytest.Item | None) -> bool:
    return item is not None and "ray_session" in getattr(item, "fixturenames", ())


@pytest.fixture(scope="session")
def ray_session() -> Iterator[None]:
    """One embedded Ray for the tests that ask for it (directly or through a module
    fixture): kept from one such test to the next, stopped (its environment changes undone)
    before any other test, and started again for the next one that asks."""
    _start_ray()
    yield
    _stop_ray()


def pytest_runtest_setup(item: pytest.Item) -> None:
    if _uses_ray(item) and not ray.is_initialized():
        _start_ray()


def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None) -> None:
    if _uses_ray(item) and not _uses_ray(nextitem):
        _stop_ray()


@pytest.fixture
def sweep_file(tmp_path: pathlib.Path):
    """`sweep_file(name, body=TINY_SWEEP)` writes a sweep tracking into tmp_path/mlflow.db."""
    return lambda name, body=TINY_SWEEP: write_sweep(tmp_path, name, body)


@pytest.fixture
def tiny_sweep() -> str:
    return TINY_SWEEP


def write_sweep(directory: pathlib.Path, name: str, body: str) -> pathlib.Path:
    """A tiny sweep file tracking into `directory/mlflow.db`."""
    path = directory / f"{name}.yaml"
    path.write_text(textwrap.dedent(body).format(name=name, db=directory / "mlflow.db"))
    return path


TINY_SWEEP = """\
name: {name}
algorithms:
  ppo_lagrangian: {{hidden_sizes: [16, 16], cost_limit: 5}}
  ppo: {{hidden_sizes: [16, 16]}}
envs: [PointGoal1]
seeds: [0]
budget: {{total_steps: 3000, steps_per_epoch: 1000}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_concurrent_trials: 2, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{cost_limit: 5, episodes: 10}}   # one limit for the whole slate
checkpoint_every: 1
"""
