"""`init_from:` in a sweep on the real embedded Ray and MLflow store: trials start from an
earlier trial named by an EXPERIMENT/TRIAL_ID template, and the run records the source."""

from __future__ import annotations

import pathlib
import shutil

import pytest
import torch

from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint
from safex.eval.tracking import MlflowTracker, run_artifact
from safex.orchestration.local import train_local
from safex.orchestration.sweep import run_sweep

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("ray_session")]

BODY = """\
name: {name}
algorithms:
  pid_lagrangian: {{hidden_sizes: [8], pi_minibatches: 1, vf_minibatches: 1,
                   cost_limit: 0, lambda_init: 0}}
envs: [ENVS]
seeds: [0]
budget: {{total_steps: 200, steps_per_epoch: 200}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{episodes: 1, video: false}}
checkpoint_every: 1
"""


def _source_in_mlflow(tmp_path: pathlib.Path, uri: str) -> str:
    """A real PointGoal1 trial (two epochs in this process), filed in the store as a sweep
    files a finished trial: experiment xfer-src, tag safex.trial_id, checkpoint/trial.pt."""
    run_dir = tmp_path / "source"
    spec = TrialSpec(algo="pid_lagrangian", env="PointGoal1", seed=0, total_steps=400,
                     steps_per_epoch=200, envs_per_worker=2,
                     config={"hidden_sizes": [8], "pi_minibatches": 1, "vf_minibatches": 1,
                             "cost_limit": 0, "lambda_init": 0.5})
    train_local(spec, run_dir, log=lambda _: None)
    (tmp_path / "upload").mkdir()
    trial_pt = shutil.copy(run_dir / "checkpoint.pt", tmp_path / "upload" / "trial.pt")
    tracker = MlflowTracker(uri, "xfer-src")
    run_id = tracker.start_run("pid_lagrangian-PointGoal1-s0",
                               {"safex.trial_id": "pid_lagrangian-PointGoal1-s0"}, {})
    tracker.log_artifact(run_id, trial_pt, "checkpoint")
    tracker.finish(run_id)
    return run_id


def test_a_sweep_trial_starts_from_an_earlier_sweeps_trial_and_logs_the_source(
        tmp_path: pathlib.Path, sweep_file) -> None:
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    source_id = _source_in_mlflow(tmp_path, uri)
    body = BODY.replace("ENVS", "PointGoal2") + (
        'init_from: {{run: "xfer-src/{{algo}}-{{robot}}{{task}}1-s{{seed}}", '
        "parts: [policy, multiplier]}}\n")
    target = run_sweep(sweep_file("xfer-dst", body), storage=tmp_path / "runs",
                       progress=False)
    assert target.finished == ["pid_lagrangian-PointGoal2-s0"], target.failed
    tracker = MlflowTracker(uri, "xfer-dst")
    (run,) = tracker.client.search_runs(
        [tracker.experiment_id], "tags.`safex.trial_id` = 'pid_lagrangian-PointGoal2-s0'")
    assert run.data.params["init_from"] == source_id
    assert "multiplier" in run.data.params["init_parts"]
    assert run.info.status == "FINISHED"

    # The transferred trial's PID integral continued the source's (lambda_init 0.5 there,
    # 0 here): one update on from where the source ended.
    def final(run_id: str) -> dict:
        path = run_artifact(uri, run_id, "checkpoint/trial.pt", tmp_path / run_id)
        assert path is not None
        return load_checkpoint(path)

    src, state = final(source_id)["learner"], final(run.info.run_id)
    dst = state["learner"]
    src_integral = src["algorithm"]["penalty"]["multiplier"]["integral"]
    cost = state["history"][0]["lagrange/mean_ep_cost"]
    assert src_integral >= 0.5
    assert dst["algorithm"]["penalty"]["multiplier"]["integral"] == pytest.approx(
        max(0.0, src_integral + 0.01 * cost))
    assert dst["obs_stats"]["count"] > src["obs_stats"]["count"]  # carried, then grew
    assert not torch.equal(dst["models"]["reward_critic.net.0.weight"],
                           src["models"]["reward_critic.net.0.weight"])


def test_a_missing_source_stops_the_sweep_before_any_trial(tmp_path: pathlib.Path,
                                                          sweep_file) -> None:
    body = BODY.replace("ENVS", "PointGoal2") + 'init_from: "{db}.missing/run"\n'
    with pytest.raises(ValueError, match=r"trial pid_lagrangian-PointGoal2-s0: init_from"):
        run_sweep(sweep_file("xfer-missing", body), storage=tmp_path / "runs",
                  progress=False)
    assert not (tmp_path / "runs" / "xfer-missing").exists()
