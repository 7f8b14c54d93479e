"""`safex eval RUN` on a real `safex train` run directory, a checkpoint in a real MLflow
SQLite store, their refusals, `--out` files, `--log` and `--video`.

The printed and written numbers must be those of `evaluate_policy` (one implementation),
recomputed here from the same checkpoint.
"""

from __future__ import annotations

import csv
import json
import pathlib
import re
from typing import Any

import numpy as np
import pytest
import torch

from safex.cli import main
from safex.core.checkpoint import load_checkpoint
from safex.eval.episodes import EVAL_SEED_BASE, evaluate_policy


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    out = tmp_path_factory.mktemp("train") / "run"
    code = main(["train", "--algo", "ppo_lagrangian", "--env", "PointGoal1", "--steps", "1000",
                 "--steps-per-epoch", "500", "--num-envs", "2", "--out", str(out),
                 "--set", "hidden_sizes=[16]", "--set", "cost_limit=10"])
    assert code == 0
    return out


def _eval(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["eval", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_eval_of_a_train_run_dir_prints_and_writes_the_service_numbers(
        run_dir: pathlib.Path, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "metrics.json"
    code, text, _ = _eval(capsys, str(run_dir), "--episodes", "2", "--out", str(out))
    assert code == 0, text
    doc = json.loads(out.read_text())
    state = load_checkpoint(run_dir / "checkpoint.pt")
    episodes = evaluate_policy("PointGoal1", state["learner"], 2)
    assert [r["return"] for r in doc["per_episode"]] == [e.ret for e in episodes]
    assert [r["cost_hazards"] for r in doc["per_episode"]] == [
        e.kind_costs["hazards"] for e in episodes]
    assert doc["seeds"] == [EVAL_SEED_BASE, EVAL_SEED_BASE + 1]
    assert doc["cost_limit"] == 10.0 and doc["mode"] == "deterministic"
    j_r = doc["summary"]["J_r"]
    assert j_r["mean"] == pytest.approx(np.mean([e.ret for e in episodes]))
    assert j_r["std"] == pytest.approx(np.std([e.ret for e in episodes]))
    for label in ("J_r (return / episode)", "J_c (cost / episode)", "cost rate",
                  "goals / episode", "cost_hazards / episode", "cost limit d = 10"):
        assert label in text
    assert f"{j_r['mean']:.2f} ± {j_r['std']:.2f}" in text


def test_csv_stochastic_seed_and_transfer(run_dir: pathlib.Path, tmp_path: pathlib.Path,
                                          capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "rows.csv"
    code, text, err = _eval(capsys, str(run_dir / "checkpoint.pt"), "--episodes", "2",
                            "--stochastic", "--seed", "7", "--env", "PointGoal2",
                            "--cost-limit", "0", "--out", str(out))
    assert code == 0, err
    rows = list(csv.DictReader(out.open()))
    state = load_checkpoint(run_dir / "checkpoint.pt")
    episodes = evaluate_policy("PointGoal2", state["learner"], 2, [7, 8], deterministic=False)
    assert [int(r["seed"]) for r in rows] == [7, 8]
    assert [float(r["cost"]) for r in rows] == [e.cost for e in episodes]
    assert [int(r["goals"]) for r in rows] == [e.goals for e in episodes]
    assert "on PointGoal2" in text and "stochastic" in text and "cost limit d = 0" in text


def _run_dir_without_checkpoint(d: pathlib.Path) -> pathlib.Path:
    (d / "spec.json").write_text("{}")  # what safex train writes before its first epoch
    return d


def _foreign_checkpoint(d: pathlib.Path) -> pathlib.Path:
    torch.save({"weights": torch.zeros(2)}, d / "model.pt")
    return d / "model.pt"


def _junk_file(d: pathlib.Path) -> pathlib.Path:
    (d / "junk.pt").write_bytes(b"not a torch file")
    return d / "junk.pt"


@pytest.mark.parametrize(("make", "needle"), [
    (_run_dir_without_checkpoint, "safex train run directory without a checkpoint yet"),
    (_foreign_checkpoint, r"not a safex checkpoint \(keys spec, learner are missing\)"),
    (_junk_file, "not a loadable safex checkpoint"),
    (lambda d: d / "nowhere" / "at-all", "neither an existing run directory"),
])
def test_refusals(make: Any, needle: str, tmp_path: pathlib.Path,
                  capsys: pytest.CaptureFixture) -> None:
    code, _, err = _eval(capsys, str(make(tmp_path)))
    assert code == 2
    assert re.search(needle, err), err


def test_refuses_envs_the_policy_cannot_act_in_and_bad_options(
        run_dir: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    code, _, err = _eval(capsys, str(run_dir), "--env", "CarGoal1")
    assert code == 2 and "observation spaces differ (60 vs 72 dims)" in err
    code, _, err = _eval(capsys, str(run_dir), "--env", "CartPole-v1")
    assert code == 2 and "action spaces differ" in err
    code, _, err = _eval(capsys, str(run_dir), "--out", "m.txt")
    assert code == 2 and ".json, .csv" in err
    code, _, err = _eval(capsys, str(run_dir), "--log")
    assert code == 2 and "EXPERIMENT/TRIAL_ID" in err


@pytest.mark.slow
def test_mlflow_trial_video_and_log(run_dir: pathlib.Path, tmp_path: pathlib.Path,
                                    capsys: pytest.CaptureFixture) -> None:
    import imageio.v2 as imageio
    from mlflow.tracking import MlflowClient

    from safex.eval.tracking import MlflowTracker

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = MlflowTracker(uri, "cli-sweep")
    run_id = tracker.start_run("ppo-t0", {"safex.trial_id": "t0"}, {})
    empty = tracker.start_run("ppo-t1", {"safex.trial_id": "t1"}, {})
    (tmp_path / "ckpt").mkdir()
    trial = tmp_path / "ckpt" / "trial.pt"
    trial.write_bytes((run_dir / "checkpoint.pt").read_bytes())
    tracker.log_artifact(run_id, trial, "checkpoint")

    code, _, err = _eval(capsys, "cli-sweep/t1", "--tracking-uri", uri)
    assert code == 2 and "has no checkpoint yet" in err
    code, _, err = _eval(capsys, "cli-sweep/t9", "--tracking-uri", uri)
    assert code == 2 and "its trials: t0, t1" in err
    code, _, err = _eval(capsys, "0" * 32, "--tracking-uri", uri)
    assert code == 2 and "no MLflow run" in err

    video = tmp_path / "eval.mp4"
    code, text, err = _eval(capsys, "cli-sweep/t0", "--tracking-uri", uri, "--episodes", "2",
                            "--log", "--video", str(video), "--video-episodes", "0,1",
                            "--video-frames", "15", "--video-width", "64",
                            "--video-height", "48")
    assert code == 0, err
    with imageio.get_reader(video, format="FFMPEG") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == 30 and frames[0].shape == (48, 64, 3)
    run = MlflowClient(uri).get_run(run_id)
    metrics = run.data.metrics
    state = load_checkpoint(run_dir / "checkpoint.pt")
    episodes = evaluate_policy("PointGoal1", state["learner"], 2)
    assert metrics["eval_cli/J_r"] == pytest.approx(np.mean([e.ret for e in episodes]))
    assert metrics["eval_cli/J_c_std"] == pytest.approx(np.std([e.cost for e in episodes]))
    assert metrics["eval_cli/episodes"] == 2 and metrics["eval_cli/cost_limit"] == 10
    assert run.data.tags["eval_cli.mode"] == "deterministic"
    files = {f.path for f in MlflowClient(uri).list_artifacts(run_id, "eval_cli")}
    assert files == {"eval_cli/metrics.json", "eval_cli/eval.mp4"}
    assert f"logged {sum(k.startswith('eval_cli/') for k in metrics)} eval_cli/*" in text
    # The run id form reaches the same run; nothing was logged to the other one.
    code, _, err = _eval(capsys, run_id, "--tracking-uri", uri, "--episodes", "1")
    assert code == 0, err
    assert not MlflowClient(uri).get_run(empty).data.metrics


def test_same_size_but_different_sensors_is_refused() -> None:
    """PointButton0 and PointPush0 both observe 44 numbers, but 16 of them are button lidar
    in one and box lidar in the other: a policy cannot transfer between them."""
    from safex.core.types import EnvShape
    from safex.eval.eval_cli import check_spaces
    from safex.learners.learner import Learner

    state = Learner("ppo", EnvShape(44, "box", 2), seed=0,
                    config={"hidden_sizes": (8,)}).state_dict()
    check_spaces(state, "PointButton0", "PointButton0")
    with pytest.raises(ValueError, match=r"different layouts \(sensors box_lidar, "
                                         r"buttons_lidar differ\)"):
        check_spaces(state, "PointButton0", "PointPush0")
