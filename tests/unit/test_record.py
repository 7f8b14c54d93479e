"""Results records (`safex export` / `safex import`) on real MLflow stores, no Ray."""

from __future__ import annotations

import json
import pathlib

import pandas as pd
import pytest

from safex import cli
from safex.eval.leaderboard import leaderboard
from safex.eval.record import export_record, import_record, load_record
from safex.eval.tracking import MlflowTracker, experiment_runs


def _trial(tracker: MlflowTracker, algo: str, seed: int, returns: list[float],
           costs: list[float]) -> str:
    """A finished trial run as `safex submit` writes one (tags, params, epoch metrics)."""
    trial_id = f"{algo}-PointGoal1-s{seed}"
    run = tracker.start_run(trial_id, tags={
        "safex.trial_id": trial_id, "safex.submission_id": "sub", "algorithm": algo,
        "env": "PointGoal1", "env_family": "safety-gym", "robot": "Point", "task": "Goal",
        "level": "1", "seed": str(seed), "git_commit": "abc123"},
        params={"algo": algo, "total_steps": "3000", "algo.pi_lr": "0.0003",
                "algo.cost_limit": "25"})
    for epoch, (ret, cost) in enumerate(zip(returns, costs, strict=True)):
        tracker.log_metrics(run, {"train/ep_ret": ret, "train/ep_cost": cost,
                                  "train/cost_rate": cost / 1000, "perf/epoch_s": 2.5,
                                  "time/env_steps": 1000.0 * (epoch + 1),
                                  "loss/pi": 0.1}, step=epoch)
    tracker.log_metrics(run, {"eval/return": ret, "eval/cost": cost}, step=0)
    tracker.finish(run)
    return run


def test_export_import_round_trip_keeps_params_histories_and_scores(
        tmp_path: pathlib.Path) -> None:
    uri = f"sqlite:///{tmp_path / 'a.db'}"
    tracker = MlflowTracker(uri, "exp")
    first = _trial(tracker, "ppo", 0, [1.0, 2.0, 3.0], [40.0, 50.0, 60.0])
    _trial(tracker, "ppo_lagrangian", 0, [0.5, 1.0, 1.5], [30.0, 20.0, 10.0])
    unfinished = tracker.start_run("cpo-PointGoal1-s0", tags={
        "safex.trial_id": "cpo-PointGoal1-s0", "algorithm": "cpo", "env": "PointGoal1"},
        params={})
    tracker.log_metrics(unfinished, {"train/ep_ret": 9.0}, step=0)

    summary = export_record(uri, "exp", tmp_path / "rec", command=["safex", "export"])
    assert (summary.trials, summary.kept) == (2, 0)
    runs, history, meta = load_record(tmp_path / "rec")
    assert sorted(runs["trial_id"]) == ["ppo-PointGoal1-s0", "ppo_lagrangian-PointGoal1-s0"]
    assert runs.loc[runs["trial_id"] == "ppo-PointGoal1-s0", "param.algo.pi_lr"].item() \
        == "0.0003"  # a param is the string MLflow held, not a re-formatted float
    assert set(history["key"]) >= {"train/ep_ret", "eval/return"}
    assert "loss/pi" not in set(history["key"])  # not a reported key
    assert meta["commits"] == ["abc123"] and meta["command"] == "safex export"
    trials = pd.read_csv(tmp_path / "rec" / "trials.csv")
    ppo = trials[trials["algorithm"] == "ppo"].iloc[0]
    assert ppo["J_r"] == pytest.approx(2.0) and ppo["J_c"] == pytest.approx(50.0)
    assert ppo["wall_s"] == pytest.approx(7.5) and ppo["eval_cost"] == pytest.approx(60.0)

    fresh = f"sqlite:///{tmp_path / 'b.db'}"
    assert import_record(tmp_path / "rec", fresh).imported == 2
    assert import_record(tmp_path / "rec", fresh).imported == 0  # idempotent
    again, _ = experiment_runs(fresh, "exp")
    assert set(again["source_run_id"]) == set(runs["run_id"])
    pd.testing.assert_frame_equal(leaderboard(fresh, "exp"), leaderboard(uri, "exp"))
    assert first in set(again["source_run_id"])


def test_export_into_a_record_never_drops_trials_the_store_lacks(
        tmp_path: pathlib.Path) -> None:
    one, two = f"sqlite:///{tmp_path / 'one.db'}", f"sqlite:///{tmp_path / 'two.db'}"
    _trial(MlflowTracker(one, "exp"), "ppo", 0, [1.0], [1.0])
    export_record(one, "exp", tmp_path / "rec")
    _trial(MlflowTracker(two, "exp"), "ppo", 1, [2.0], [2.0])  # a store without seed 0
    summary = export_record(two, "exp", tmp_path / "rec")
    assert (summary.trials, summary.from_store, summary.kept) == (2, 1, 1)
    runs, history, _ = load_record(tmp_path / "rec")
    assert sorted(runs["seed"]) == ["0", "1"]
    assert history.groupby("run_id").size().tolist() == [7, 7]


def test_load_record_names_what_is_missing(tmp_path: pathlib.Path) -> None:
    (tmp_path / "runs.csv").write_text("run_id\n")
    with pytest.raises(FileNotFoundError, match=r"missing history\.csv, record\.json"):
        load_record(tmp_path)
    (tmp_path / "history.csv").write_text("run_id,key,step,value\n")
    (tmp_path / "record.json").write_text(json.dumps({"format": 99}))
    with pytest.raises(ValueError, match="format 99"):
        load_record(tmp_path)


def test_leaderboard_takes_one_source(capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["leaderboard"]) == 2
    assert "give one source: --experiment NAME" in capsys.readouterr().err
