"""The shipped on- vs off-policy sweep through `safex submit` and one leaderboard."""

from __future__ import annotations

import pathlib

import pytest

from safex import cli
from safex.eval.leaderboard import leaderboard
from safex.eval.tracking import MlflowTracker

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("ray_session")]

SWEEP = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "on_vs_off_policy.yaml"
OFF = ("sac_lagrangian", "td3_lagrangian", "ddpg_lagrangian")


def test_mixed_sweep_runs_and_ranks_both_families(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # the file tracks into ./mlflow.db
    small = ["budget.total_steps=2000", "budget.steps_per_epoch=1000",
             "budget.off_policy_steps_per_epoch=500", "envs=[PointGoal1]", "seeds=[0]",
             "evaluation.episodes=1", "checkpoint_every=2",
             "resources.max_concurrent_trials=2", "resources.learner_cpus=0.5",
             "algorithms.ppo_lagrangian.hidden_sizes=[16, 16]"]
    for algo in OFF:
        small += [f"algorithms.{algo}.hidden_sizes=[16, 16]",
                  f"algorithms.{algo}.warmup_steps=500", f"algorithms.{algo}.batch_size=64",
                  f"algorithms.{algo}.update_to_data=0.1"]
    argv = ["submit", str(SWEEP), "--storage", str(tmp_path / "runs")]
    for item in small:
        argv += ["--set", item]
    assert cli.main(argv) == 0
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = MlflowTracker(uri, "on-vs-off-policy")
    runs = {r.data.tags["algorithm"]: r for r in tracker.client.search_runs(
        [tracker.experiment_id], "tags.`mlflow.parentRunId` != ''")}
    assert set(runs) == {"ppo_lagrangian", *OFF}
    for algo in OFF:  # four 500-step windows, 50 gradient steps after each (warm-up: the first)
        metrics = runs[algo].data.metrics
        assert metrics["time/env_steps"] == 2000 and metrics["offpolicy/updates"] == 50
        assert metrics["offpolicy/total_updates"] == 200
        assert "eval/return" in metrics
    assert runs["ppo_lagrangian"].data.metrics["time/env_steps"] == 2000
    board = leaderboard(uri, "on-vs-off-policy")
    assert set(board["algorithm"]) == {"ppo_lagrangian", *OFF}
