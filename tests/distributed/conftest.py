"""One embedded Ray for the in-process distributed tests, started the way `safex submit` does."""

from __future__ import annotations

import pathlib
import textwrap
from collections.abc import Iterator

import pytest
import ray

from safex.orchestration.sweep import init_local_ray


@pytest.fixture(scope="session")
def ray_session() -> Iterator[None]:
    init_local_ray(num_cpus=2)
    yield
    ray.shutdown()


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
