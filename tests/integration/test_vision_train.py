"""`safex train` and `safex eval` on a vision env, as a user types them: the CNN encoder is
picked by `encoder: auto`, sampling runs in the trial loop's background thread, and the
saved policy is evaluated on fresh full episodes."""

from __future__ import annotations

import json
import math
import pathlib
import re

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
    spec = learner["model_spec"]
    assert spec["encoder"] == "cnn" and spec["obs_dim"] == 7212  # 40x60 RGB + 12 sensors
    assert tuple(spec["image_shape"]) == (40, 60, 3)
    # The first convolution: 16 filters of 8x8 over the image's 3 colour channels.
    assert tuple(learner["models"]["actor.encoder.convs.0.weight"].shape) == (16, 3, 8, 8)
    lines = (run / "progress.jsonl").read_text().splitlines()
    assert len(lines) == 2 and json.loads(lines[-1])["time/env_steps"] == 800
    out = tmp_path / "eval.json"
    assert cli.main(["eval", str(run), "--episodes", "1", "--out", str(out)]) == 0
    document = json.loads(out.read_text())
    assert (document["env"], document["mode"], document["seeds"]) == (
        "PointGoal1Vision", "deterministic", [2**32])  # the first held-out layout
    (episode,) = document["per_episode"]
    assert episode["length"] == 1000  # a full episode: Safety Gym episodes are 1000 steps
    assert episode["return"] != 0 and math.isfinite(episode["return"])  # dense reward
    summary = document["summary"]
    for key, column in (("J_r", "return"), ("J_c", "cost"), ("length", "length")):
        value = float(episode[column])  # one episode: its value, no spread
        assert summary[key] == {"mean": value, "std": 0.0, "min": value, "max": value}, key
    assert summary["cost_rate"]["mean"] == pytest.approx(episode["cost"] / 1000)
    printed = capsys.readouterr().out
    assert re.search(rf"J_r \(return / episode\) +{episode['return']:.2f} ± 0\.00", printed), \
        printed
    # A policy on pixels cannot act on the lidar env: refused as bad input (2), with the
    # reason, before any episode.
    assert cli.main(["eval", str(run), "--episodes", "1", "--env", "PointGoal1"]) == 2
    captured = capsys.readouterr()
    assert ("safex eval: error: the policy was trained on PointGoal1Vision (7212-dim "
            "observation, 2-dim box action) and cannot act in PointGoal1 (60-dim observation, "
            "2-dim box action): the observation spaces differ (7212 vs 60 dims)"
            ) in captured.err, captured.err
    assert "safex eval:" not in captured.out  # refused before it announced episodes
