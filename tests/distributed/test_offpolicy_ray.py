"""Off-policy trials on Ray actors: the sequential reference matches in-process bit for
bit, and with two workers sampling beside the learner the lag stays one window."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safex.config.trial import TrialSpec
from safex.orchestration.ray_trial import RayTrialRunner
from safex.orchestration.trial import TrialRunner

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("ray_session")]

TINY = {"hidden_sizes": (16, 16), "warmup_steps": 200, "batch_size": 32,
        "update_to_data": 0.25, "cost_limit": 5.0, "cost_horizon": 65}


def _spec(workers: int, **config: object) -> TrialSpec:
    return TrialSpec("td3_lagrangian", "PointCircle", seed=5, total_steps=800,
                     steps_per_epoch=200, num_workers=workers, envs_per_worker=2,
                     config={**TINY, **config})


def _run(runner: TrialRunner | RayTrialRunner) -> tuple[list[dict[str, float]], dict]:
    try:
        while not runner.done:
            runner.run_epoch()
        return runner.history, runner.state_dict()["learner"]
    finally:
        runner.shutdown()


def _comparable(history: list[dict[str, float]]) -> list[dict[str, float]]:
    return [{k: (repr(v) if v != v else v) for k, v in h.items() if not k.startswith("perf/")}
            for h in history]


def test_ray_lag_zero_matches_in_process_bit_for_bit() -> None:
    spec = _spec(1, max_policy_lag=0)
    local_history, local = _run(TrialRunner(spec))
    ray_history, remote = _run(RayTrialRunner(spec, learner_cpus=0.5, worker_cpus=0.5))
    assert _comparable(ray_history) == _comparable(local_history)
    for key, value in local["models"].items():
        assert torch.equal(torch.as_tensor(remote["models"][key]), value), key
    assert np.array_equal(np.asarray(remote["replay"]["obs"]),
                          np.asarray(local["replay"]["obs"]))


def test_two_workers_sample_while_the_learner_trains() -> None:
    history, state = _run(RayTrialRunner(_spec(2), learner_cpus=0.5, worker_cpus=0.5))
    assert [h["offpolicy/policy_lag"] for h in history] == [0.0, 1.0, 1.0, 1.0]
    assert state["replay"]["size"] == 800  # both workers' windows, 200 steps each epoch
    assert all(h["offpolicy/updates"] == 50.0 for h in history)
