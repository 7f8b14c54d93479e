"""`safex submit`: a validated sweep, run as Ray Tune trials, recorded in MLflow.

Tune schedules the grid (one trial per expanded TrialPlan, a placement group each,
`max_concurrent_trials`, retries via `FailureConfig`, checkpoints, `Tuner.restore` for
resume). This module only prepares that and the driver-side callbacks; it has no
scheduler of its own.

Submissions live under `<storage>/<sweep name>/<submission id>/`: Tune's experiment
directory plus `submission.json` (the MLflow parent run, the sweep file, its resolved form).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import pathlib
import subprocess
import tempfile
import uuid
from dataclasses import dataclass
from typing import Any

import ray
import yaml
from ray import tune

from safex import __version__
from safex.config.sweep import SweepSpec, TrialPlan, load_sweep
from safex.eval.actor import EvaluationServiceActor
from safex.eval.tracking import MlflowTracker, flatten, redact_uri
from safex.orchestration.callbacks import MlflowCallback, ProgressCallback
from safex.orchestration.ray_trial import trial_trainable

DEFAULT_STORAGE = "safex_runs"
TUNE_DIR = "tune"
SUBMISSION_FILE = "submission.json"


@dataclass(frozen=True)
class SweepResult:
    """What a finished (or interrupted) submission produced."""

    submission_id: str
    directory: pathlib.Path
    parent_run_id: str
    experiment_id: str
    finished: list[str]
    failed: dict[str, str]


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, cwd=pathlib.Path(__file__).parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def init_local_ray(num_cpus: int | None = None, dashboard: bool = False) -> None:
    """An embedded Ray bound to loopback; its unauthenticated dashboard only on request.

    Ray's job, dashboard and GCS endpoints have no authentication. On Linux, Ray replaces a
    requested 127.0.0.1 by the machine's routable address unless its single-machine mode
    (the one it uses on macOS and Windows) is on, so we switch that mode on, for this
    process and for the Ray processes it starts.
    """
    if ray.is_initialized():
        return
    from ray._private import ray_constants

    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    # Ray renices its workers by default; on a laptop our workers *are* the workload.
    # Measured (benchmarks/end_to_end.py, 2 cores): Ray overhead 23% -> -2.5%.
    os.environ.setdefault("RAY_worker_niceness", "0")
    # address="local": always a fresh embedded instance, never a `ray start` cluster nearby.
    ray.init(address="local", num_cpus=num_cpus or os.cpu_count(),
             include_dashboard=dashboard, dashboard_host="127.0.0.1",
             configure_logging=False, log_to_driver=False)


def connect_cluster(address: str) -> None:
    """Drive the sweep from this process on an existing cluster (`auto` or HOST:PORT)."""
    ray.init(address=address, configure_logging=False, log_to_driver=False)


def public_resolved(spec: SweepSpec) -> dict[str, Any]:
    """The resolved sweep with the tracking URI's credentials redacted (for params, logs)."""
    resolved = spec.resolved()
    tracking = dict(resolved.get("tracking") or {})
    if tracking.get("uri"):
        tracking["uri"] = redact_uri(str(tracking["uri"]))
    resolved["tracking"] = tracking
    return resolved


def latest_submission(storage: pathlib.Path, name: str) -> pathlib.Path | None:
    root = storage / name
    found = sorted(p.parent for p in root.glob(f"*/{SUBMISSION_FILE}"))
    return found[-1] if found else None


def _plan_to_config(plan: TrialPlan) -> dict[str, Any]:
    return {"trial_id": plan.trial_id, "trial": plan.spec.as_dict()}


def _resolved_yaml(plan: TrialPlan) -> str:
    return yaml.safe_dump({"trial_id": plan.trial_id, **plan.spec.as_dict()}, sort_keys=False)


def run_sweep(path: str | os.PathLike[str], *, resume: str | bool = False,
              storage: str | os.PathLike[str] = DEFAULT_STORAGE, num_cpus: int | None = None,
              dashboard: bool = False, progress: bool = True) -> SweepResult:
    """Validate, then run (or resume) a sweep in the foreground; returns its outcome.

    `resume=True` continues the newest submission of this sweep, a string the submission
    with that id. Finished trials are skipped, unfinished ones continue from their last
    checkpoints, errored ones are retried from theirs.
    """
    spec = load_sweep(path)  # everything validates before anything starts
    plans = spec.expand()
    storage_root = pathlib.Path(storage).resolve()
    tracker = MlflowTracker(spec.tracking.uri, spec.experiment)

    if resume:
        directory = (storage_root / spec.name / resume if isinstance(resume, str)
                     else latest_submission(storage_root, spec.name))
        if directory is None or not (directory / SUBMISSION_FILE).exists():
            raise FileNotFoundError(f"no submission of sweep {spec.name!r} to resume under "
                                    f"{storage_root / spec.name}")
        meta = json.loads((directory / SUBMISSION_FILE).read_text())
        submission_id, parent_run_id = meta["submission_id"], meta["parent_run_id"]
        tracker.reopen(parent_run_id)
    else:
        submission_id = dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:6]
        directory = storage_root / spec.name / submission_id
        directory.mkdir(parents=True, exist_ok=False)
        parent_run_id = tracker.start_run(
            f"{spec.name}-{submission_id}",
            tags={"safex.submission_id": submission_id, "safex.role": "sweep",
                  "safex.sweep": spec.name, "safex.version": __version__,
                  "git_commit": git_commit()},
            params=flatten("", public_resolved(spec)))
        tracker.log_text(parent_run_id, yaml.safe_dump(public_resolved(spec), sort_keys=False),
                         "resolved_sweep.yaml")
        (directory / SUBMISSION_FILE).write_text(json.dumps({
            "submission_id": submission_id, "parent_run_id": parent_run_id,
            "sweep_file": str(pathlib.Path(path).resolve()), "name": spec.name,
            "experiment_id": tracker.experiment_id, "tracking_uri": tracker.display_uri,
        }, indent=2) + "\n")

    # Frequent checkpoints are our exactly-once logging design, not a misconfiguration.
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    init_local_ray(num_cpus, dashboard)
    tuner = _tuner(spec, plans, directory, tracker, parent_run_id, submission_id, progress,
                   restore=bool(resume))
    results = tuner.fit()

    finished, failed = [], {}
    for result in results:
        tid = result.config["plan"]["trial_id"] if result.config else "?"
        if result.error is not None:
            failed[tid] = str(result.error).strip().splitlines()[-1][:500]
        else:
            finished.append(tid)
    tracker.set_tags(parent_run_id, {"safex.trials_finished": str(len(finished)),
                                     "safex.trials_failed": str(len(failed))})
    report_submission(tracker, parent_run_id)
    tracker.finish(parent_run_id, "FINISHED")
    return SweepResult(submission_id, directory, parent_run_id, tracker.experiment_id,
                       finished, failed)


def report_submission(tracker: MlflowTracker, parent_run_id: str) -> Any:
    """Per-run scores, slate tables and the leaderboard CSV onto the parent run.

    Returns the leaderboard (a DataFrame) or None when nothing could be scored; a report
    failure (e.g. an env the reference does not cover) is recorded, never raised.
    """
    from safex.dashboard.report import build_dashboard
    from safex.envs.slates import SLATES
    from safex.eval.leaderboard import covered_slate, run_table, slate_table
    from safex.eval.tracking import experiment_runs

    try:
        runs, history = experiment_runs(tracker.uri, tracker.experiment)
        runs = runs[runs["parent_run_id"] == parent_run_id]
        table = run_table(runs, history, reference=None)
        if table.empty:
            return None
        tracker.log_text(parent_run_id, table.to_csv(index=False), "report/runs.csv")
        envs = set(table["env"])
        main = covered_slate(envs) or "custom"
        board = slate_table(table, main)
        tracker.log_text(parent_run_id, board.to_csv(index=False), "leaderboard.csv")
        for slate, members in SLATES.items():
            if set(members) <= envs and slate != main:
                tracker.log_text(parent_run_id, slate_table(table, slate).to_csv(index=False),
                                 f"report/slate_{slate}.csv")
        with tempfile.TemporaryDirectory() as directory:
            html = build_dashboard(tracker.uri, tracker.experiment,
                                   pathlib.Path(directory) / "dashboard.html")
            tracker.log_artifact(parent_run_id, html, "report")
        return board
    except (ValueError, LookupError) as exc:
        tracker.set_tags(parent_run_id, {"safex.report_error": str(exc)[:5000]})
        return None


def _tuner(spec: SweepSpec, plans: list[TrialPlan], directory: pathlib.Path,
           tracker: MlflowTracker, parent_run_id: str, submission_id: str, progress: bool,
           restore: bool) -> tune.Tuner:
    resources = plans[0].resources
    # Bundle 0 (the learner's) also hosts the Tune function driving the trial.
    trainable = tune.with_resources(trial_trainable,
                                    tune.PlacementGroupFactory(resources.bundles()))
    evaluator = EvaluationServiceActor.remote(episodes=spec.evaluation.episodes,
                                              cost_limit=spec.evaluation.cost_limit)
    callbacks: list[tune.Callback] = [MlflowCallback(
        tracker, parent_run_id, submission_id, git_commit(),
        {p.trial_id: _resolved_yaml(p) for p in plans}, evaluator=evaluator)]
    if progress:
        callbacks.append(ProgressCallback(sum(p.spec.total_steps for p in plans)))
    run_config = tune.RunConfig(
        name=TUNE_DIR, storage_path=str(directory), callbacks=callbacks, verbose=0,
        failure_config=tune.FailureConfig(max_failures=spec.resources.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=2))
    tune_dir = directory / TUNE_DIR
    if restore and tune.Tuner.can_restore(str(tune_dir)):
        tuner = tune.Tuner.restore(str(tune_dir), trainable, resume_unfinished=True,
                                   resume_errored=True, param_space=_param_space(spec, plans))
        # The pickled callbacks hold no credentials and no live client: install fresh ones.
        tuner._local_tuner.get_run_config().callbacks = callbacks
        return tuner
    return tune.Tuner(
        trainable,
        param_space=_param_space(spec, plans),
        tune_config=tune.TuneConfig(
            max_concurrent_trials=spec.resources.max_concurrent_trials,
            trial_name_creator=lambda t: t.config["plan"]["trial_id"],
            trial_dirname_creator=lambda t: t.config["plan"]["trial_id"]),
        run_config=run_config,
    )


def _param_space(spec: SweepSpec, plans: list[TrialPlan]) -> dict[str, Any]:
    resources = plans[0].resources
    return {
        "plan": tune.grid_search([_plan_to_config(p) for p in plans]),
        "learner_cpus": resources.learner_cpus,
        "worker_cpus": resources.worker_cpus,
        "checkpoint_every": spec.checkpoint_every,
    }
