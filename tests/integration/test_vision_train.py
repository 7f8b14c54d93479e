"""`safex train` and `safex eval` on a vision env, as a user types them: the CNN encoder is
picked by `encoder: auto`, sampling runs in the trial loop's background thread, and the
saved policy is evaluated on fresh full episodes."""

from __future__ import annotations

import json
import pathlib

import pytest

from safex import cli
from safex.core.checkpoint import load_checkpoint


@pytest.mark.slow
def test_train_an_epoch_and_evaluate_on_pointgoal1vision(tmp_path: pathlib.Path,
                                                         capsys) -> None:
    run = tmp_path / "run"
    assert cli.main(["train", "--algo", "ppo", "--env", "PointGoal1Vision", "--seed", "0",
                     "--steps", "800", "--steps-per-epoch", "400", "--num-envs", "2",
                     "--set", "hidden_sizes=[16]", "--set", "pi_minibatches=2",
                     "--set", "vf_minibatches=2", "--out", str(run)]) == 0
    assert "Epoch    2/2" in capsys.readouterr().out
    learner = load_checkpoint(run / "checkpoint.pt")["learner"]
    assert learner["model_spec"]["encoder"] == "cnn"
    assert tuple(learner["model_spec"]["image_shape"]) == (40, 60, 3)
    assert "actor.encoder.convs.0.weight" in learner["models"]
    lines = (run / "progress.jsonl").read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[-1])["time/env_steps"] == 800
    out = tmp_path / "eval.json"
    assert cli.main(["eval", str(run), "--episodes", "1", "--out", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert "J_r" in json.dumps(summary)
    # A policy on pixels cannot act on the lidar env: refused with the reason.
    assert cli.main(["eval", str(run), "--episodes", "1", "--env", "PointGoal1"]) != 0
    assert "observation" in capsys.readouterr().err
