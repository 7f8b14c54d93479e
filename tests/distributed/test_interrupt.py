"""Ctrl-C and SIGTERM sent to a real `safex submit` process: a clean stop, then an exact
resume. The reference for "exact" is the in-process trial loop, which has the numerics of
the Ray trial (tests/distributed/test_sweep_ray.py checks that on its own)."""

from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest

from safex.config.trial import TrialSpec
from safex.eval.tracking import MlflowTracker
from safex.orchestration.interrupt import STOP_KEY
from safex.orchestration.trial import TrialRunner

pytestmark = pytest.mark.slow

EPOCHS = 20
EVERY = 3  # periodic checkpoints, where a stop at once resumes from
SWEEP = """\
name: {name}
algorithms:
  ppo_lagrangian: {{hidden_sizes: [16, 16]}}
  trpo: {{hidden_sizes: [16, 16]}}
envs: [PointGoal0]
seeds: [3]
budget: {{total_steps: {steps}, steps_per_epoch: 1000}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_concurrent_trials: 2, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
checkpoint_every: {every}
evaluation: {{episodes: 1}}
"""
TRIALS = ("ppo_lagrangian-PointGoal0-s3", "trpo-PointGoal0-s3")


def _submit(tmp_path: pathlib.Path, path: pathlib.Path, *extra: str) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    return subprocess.Popen(
        [sys.executable, "-m", "safex", "submit", str(path), "--storage", "runs", *extra],
        cwd=tmp_path, env=env, start_new_session=True, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)


def _reports(tmp_path: pathlib.Path, name: str) -> dict[str, int]:
    """Epoch reports Tune has received per trial (its result.json lines)."""
    out = {}
    for result in (tmp_path / "runs" / name).glob("*/tune/*/result.json"):
        out[result.parent.name] = sum(1 for line in result.read_text().splitlines()
                                      if '"epoch"' in line)
    return out


def _stop_reports(tmp_path: pathlib.Path, name: str) -> dict[str, int]:
    """Per trial id: the reports Tune received saying the trial is at its safe point (the
    epoch it checkpointed when it saw the stop flag)."""
    out = {}
    for result in (tmp_path / "runs" / name).glob("*/tune/*/result.json"):
        tid = json.loads((result.parent / "params.json").read_text())["plan"]["trial_id"]
        out[tid] = sum(1 for line in result.read_text().splitlines()
                       if line.strip() and json.loads(line).get(STOP_KEY))
    return out


def _interrupt(tmp_path: pathlib.Path, name: str, driver: subprocess.Popen,
               *signals: signal.Signals, after: dict[str, int] | None = None
               ) -> tuple[int, str, str]:
    """Once both trials reported an epoch beyond `after`, send the signals; wait for exit."""
    after = after or {}
    try:
        deadline = time.monotonic() + 240
        while not (len(seen := _reports(tmp_path, name)) == 2
                   and all(n > after.get(t, 0) for t, n in seen.items())):
            assert driver.poll() is None, driver.communicate()[1][-3000:]
            assert time.monotonic() < deadline, "no epoch reported within 240 s"
            time.sleep(0.2)
        for sig in signals:
            driver.send_signal(sig)
            time.sleep(0.3)
        out, err = driver.communicate(timeout=180)
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait()
    return driver.returncode, out, err


def _runs(tmp_path: pathlib.Path, name: str) -> tuple[MlflowTracker, dict[str, object]]:
    tracker = MlflowTracker(f"sqlite:///{tmp_path / 'mlflow.db'}", name)
    runs = tracker.client.search_runs([tracker.experiment_id])
    return tracker, {r.info.run_name: r for r in runs}


def _series(tracker: MlflowTracker, run: object) -> dict[str, list[tuple[int, float]]]:
    keys = [k for k in run.data.metrics if not k.startswith(("perf/", "eval/"))]  # type: ignore[attr-defined]
    return {k: tracker.metric_series(run.info.run_id, k) for k in keys}  # type: ignore[attr-defined]


def _reference(algo: str) -> list[dict[str, float]]:
    spec = TrialSpec(algo=algo, env="PointGoal0", seed=3, total_steps=EPOCHS * 1000,
                     steps_per_epoch=1000, num_workers=1, envs_per_worker=2,
                     config={"hidden_sizes": (16, 16)})
    runner = TrialRunner(spec)
    while not runner.done:
        runner.run_epoch()
    runner.shutdown()
    return runner.history


def _logged(tracker: MlflowTracker, runs: dict[str, object]) -> dict[str, list[int]]:
    return {tid: [s for s, _ in tracker.metric_series(runs[tid].info.run_id,  # type: ignore[attr-defined]
                                                      "time/env_steps")] for tid in TRIALS}


def _summary(out: str) -> tuple[int, int, int]:
    match = re.search(r"interrupted: (\d+) finished, (\d+) stopped, (\d+) pending — resume "
                      r"with `safex submit (\S+) --storage runs --resume`", out)
    assert match, out[-2000:]
    return int(match[1]), int(match[2]), int(match[3])


def test_sigterm_twice_then_ctrl_c_then_resume_equals_an_uninterrupted_run(
        tmp_path: pathlib.Path) -> None:
    """SIGTERM twice (the second stops at once, from the periodic checkpoints), resume,
    Ctrl-C (each trial checkpoints the epoch it is in), resume to the end: every epoch is
    logged once and the metrics are those of the uninterrupted in-process loop."""
    path = tmp_path / "stop.yaml"
    path.write_text(SWEEP.format(name="stop", steps=EPOCHS * 1000, every=EVERY,
                                 db=tmp_path / "mlflow.db"))

    code, out, err = _interrupt(tmp_path, "stop", _submit(tmp_path, path), signal.SIGTERM,
                                signal.SIGTERM)
    assert code == 143, out[-2000:] + err[-3000:]
    finished, stopped, pending = _summary(out)
    assert finished + stopped == 2 and stopped >= 1 and pending == 0, out[-1500:]
    # The second signal's notice, after the first one's (which Tune's loop may not have
    # printed before the second signal came).
    first = err.find("SIGTERM: stopping each running trial at the end of its current epoch")
    now = err.find("[safex] stopping now; trials resume from their last checkpoints")
    assert now >= 0 and first < now, err[-3000:]
    tracker, runs = _runs(tmp_path, "stop")
    assert runs[f"stop-{_submission(tmp_path, 'stop')}"].info.status == "KILLED"
    logged, stops = _logged(tracker, runs), _stop_reports(tmp_path, "stop")
    for tid, steps in logged.items():
        if runs[tid].info.status == "KILLED":
            # At its last checkpoint: a periodic one, or its own stop checkpoint if it got
            # there before the second signal.
            assert runs[tid].data.tags["safex.stopped_by"] == "SIGTERM"
            assert steps == list(range(len(steps))) and len(steps) < EPOCHS, steps
    # The second signal ended the run at once: a trial that had not reached the end of its
    # epoch was stopped there, without the stop checkpoint the first signal asks for (had
    # the run waited for every trial's, each would have reported one), at its last periodic
    # checkpoint. The signals came right after a trial reported an epoch, so that trial at
    # least was a whole epoch away from its next safe point.
    cut = [tid for tid in TRIALS if runs[tid].info.status == "KILLED" and not stops[tid]]
    assert cut, (stops, logged)
    assert all(len(logged[tid]) % EVERY == 0 for tid in cut), (stops, logged)

    before = _reports(tmp_path, "stop")
    code, out, err = _interrupt(tmp_path, "stop", _submit(tmp_path, path, "--resume"),
                                signal.SIGINT, after=before)
    assert code == 130, out[-2000:] + err[-3000:]
    finished, stopped, pending = _summary(out)
    assert stopped >= 1, out[-1500:]
    tracker, runs = _runs(tmp_path, "stop")
    for tid, steps in _logged(tracker, runs).items():
        run = runs[tid]
        if run.info.status == "KILLED":
            # Stopped at the end of the epoch it was in, which was checkpointed and logged.
            assert run.data.tags["safex.stopped_by"] == "SIGINT (Ctrl-C)"
            assert steps == list(range(len(steps))) and len(steps) < EPOCHS, steps
            assert run.data.tags["safex.stopped_after_epoch"] == str(steps[-1])
            assert any(line.split()[:3] == [tid, "KILLED", str(len(steps))]
                       for line in out.splitlines()), out[-2000:]
    last = [line for line in err.splitlines() if line.startswith("[safex] trials:")][-1]
    assert f"{finished} done, {stopped} running" in last, last  # stopped is not done

    mismatch = _submit(tmp_path, path, "--resume", "--only", "seed=3")
    _, err = mismatch.communicate(timeout=120)
    assert mismatch.returncode == 2 and "was made with no overrides" in err, err[-2000:]
    done = _submit(tmp_path, path, "--resume")
    out, err = done.communicate(timeout=400)
    assert done.returncode == 0, out[-2000:] + err[-3000:]
    assert "2 trials finished, 0 failed" in out
    tracker, runs = _runs(tmp_path, "stop")
    assert sorted(r.info.status for r in runs.values()) == ["FINISHED"] * 3
    for tid, algo in zip(TRIALS, ("ppo_lagrangian", "trpo"), strict=True):
        got = _series(tracker, runs[tid])
        want = _reference(algo)
        assert [s for s, _ in got["time/env_steps"]] == list(range(EPOCHS))
        for key, series in got.items():  # MLflow skips NaN (no finished episode yet)
            expected = {k: h[key] for k, h in enumerate(want) if h[key] == h[key]}
            assert dict(series) == pytest.approx(expected, rel=1e-9), key


def _submission(tmp_path: pathlib.Path, name: str) -> str:
    (meta,) = (tmp_path / "runs" / name).glob("*/submission.json")
    return json.loads(meta.read_text())["submission_id"]
