"""A sweep run in two parts with the MLflow store deleted in between: part 1 is exported
as a results record, the record is imported into a fresh store, and part 2 runs only the
trials the record lacks (`safex export`, `safex import`, `safex submit --skip-finished`),
all through the CLI in this process on the session's embedded Ray."""

from __future__ import annotations

import pathlib
import shutil
import textwrap

import pandas as pd
import pytest

from safex import cli
from safex.eval.leaderboard import leaderboard
from safex.eval.record import load_record
from safex.eval.tracking import experiment_runs

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("ray_session")]

SWEEP = """\
name: parts
algorithms:
  ppo: {{hidden_sizes: [16, 16]}}
  ppo_lagrangian: {{hidden_sizes: [16, 16], cost_limit: 5}}
envs: [PointGoal1]
seeds: [0]
budget: {{total_steps: 2000, steps_per_epoch: 1000}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_concurrent_trials: 2, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{cost_limit: 5, episodes: 2, video: false}}
checkpoint_every: 1
"""


def _submit(path: pathlib.Path, storage: pathlib.Path, *extra: str) -> None:
    assert cli.main(["submit", str(path), "--storage", str(storage), *extra]) == 0


def test_two_parts_with_the_store_deleted_in_between(tmp_path: pathlib.Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    store = tmp_path / "store"
    store.mkdir()
    db = store / "mlflow.db"
    uri = f"sqlite:///{db}"
    sweep = tmp_path / "parts.yaml"
    sweep.write_text(textwrap.dedent(SWEEP).format(db=db))
    record = tmp_path / "record"

    # Part 1: one trial, exported; then the machine's store is gone.
    _submit(sweep, tmp_path / "runs1", "--only", "algorithm=ppo")
    assert cli.main(["export", "--experiment", "parts", "--out", str(record),
                     "--tracking-uri", uri]) == 0
    part1_runs, part1_history, meta = load_record(record)
    assert list(part1_runs["trial_id"]) == ["ppo-PointGoal1-s0"]
    assert meta["trials"] == 1 and meta["command"].startswith("safex export")
    assert set(part1_history["step"]) == {0, 1}  # both epochs of every kept key
    shutil.rmtree(store)
    # Part 2 on a fresh store (a new path: MLflow caches this process's engine per URI,
    # which a new machine would not have): the record goes in, only the other trial runs.
    uri = f"sqlite:///{tmp_path / 'fresh' / 'mlflow.db'}"
    (tmp_path / "fresh").mkdir()
    on_fresh = ("--set", f"tracking.uri={uri}")
    assert cli.main(["import", str(record), "--tracking-uri", uri]) == 0
    capsys.readouterr()
    _submit(sweep, tmp_path / "runs2", "--skip-finished", *on_fresh)
    out = capsys.readouterr().out
    assert "1 trials are finished in experiment 'parts' and are left out: " \
           "ppo-PointGoal1-s0" in out
    board = out.split("leaderboard (normalized against unconstrained PPO", 1)[1]
    assert "ppo_lagrangian  custom" in board  # the submission's own table, as run_sweep made it
    runs, _ = experiment_runs(uri, "parts")
    trained = runs[runs["source_run_id"].isna()]
    assert list(trained["trial_id"]) == ["ppo_lagrangian-PointGoal1-s0"]
    assert set(runs["status"]) == {"FINISHED"} and len(runs) == 2

    # Importing again adds nothing; a third submit has nothing left to run.
    assert cli.main(["import", str(record), "--tracking-uri", uri]) == 0
    assert "imported 0 trials" in capsys.readouterr().out
    _submit(sweep, tmp_path / "runs3", "--skip-finished", *on_fresh)
    assert "nothing to run" in capsys.readouterr().out

    # The record grows by part 2 and keeps part 1's run under its first run id.
    assert cli.main(["export", "--experiment", "parts", "--out", str(record),
                     "--tracking-uri", uri]) == 0
    both, history, meta = load_record(record)
    assert sorted(both["trial_id"]) == ["ppo-PointGoal1-s0", "ppo_lagrangian-PointGoal1-s0"]
    first_id = part1_runs["run_id"].iloc[0]
    assert both.loc[both["trial_id"] == "ppo-PointGoal1-s0", "run_id"].item() == first_id
    pd.testing.assert_frame_equal(
        history[history["run_id"] == first_id].reset_index(drop=True),
        part1_history.reset_index(drop=True))

    # The record's leaderboard is the store's, number for number.
    from_store = leaderboard(uri, "parts")
    out_csv = tmp_path / "board.csv"
    assert cli.main(["leaderboard", "--record", str(record), "--out", str(out_csv)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out_csv), from_store.reset_index(drop=True),
                                  check_dtype=False)
    trials = pd.read_csv(record / "trials.csv")
    assert sorted(trials["algorithm"]) == ["ppo", "ppo_lagrangian"]
    assert (trials["wall_s"] > 0).all() and trials["J_c"].notna().all()

    # A finished trial whose settings changed is not skipped: it is planned again.
    capsys.readouterr()
    assert cli.main(["submit", str(sweep), "--skip-finished", "--dry-run", *on_fresh,
                     "--set", "algorithms.ppo.pi_lr=0.001"]) == 0
    out = capsys.readouterr().out
    assert "left out: ppo_lagrangian-PointGoal1-s0" in out
    assert "ppo-PointGoal1-s0 is finished with other settings (differs in algo.pi_lr)" in out
    plan = out.split("it runs again", 1)[1]
    assert "ppo-PointGoal1-s0" in plan and "ppo_lagrangian-PointGoal1-s0" not in plan


def test_skip_finished_refuses_a_resume(tmp_path: pathlib.Path,
                                        capsys: pytest.CaptureFixture) -> None:
    sweep = tmp_path / "parts.yaml"
    sweep.write_text(textwrap.dedent(SWEEP).format(db=tmp_path / "mlflow.db"))
    assert cli.main(["submit", str(sweep), "--resume", "--skip-finished"]) == 2
    assert "a --resume continues its own submission" in capsys.readouterr().err
