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
import sys
import tempfile
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import ray
import yaml
from ray import tune

from safex import __version__
from safex.config.overrides import SweepOverrides
from safex.config.sweep import SweepSpec, TrialPlan, load_sweep
from safex.eval.actor import EvaluationServiceActor, evaluator_name
from safex.eval.tracking import MlflowTracker, flatten, redact_uri
from safex.orchestration.callbacks import (
    DriverCallbacks,
    MlflowCallback,
    driver_callbacks,
)
from safex.orchestration.interrupt import SIGNAL_NAMES, SweepInterrupt
from safex.orchestration.live import progress_callback
from safex.orchestration.placement import Node, check_fit, cluster_nodes
from safex.orchestration.ray_trial import trial_trainable
from safex.orchestration.transfer import prepare_sweep_sources

DEFAULT_STORAGE = "safex_runs"
TUNE_DIR = "tune"
CHECKPOINTS_KEPT = 6  # per trial; see _tuner for why more than 2
EXPERIMENT_STATE_PERIOD_S = 2
SUBMISSION_FILE = "submission.json"
CODE_DIR = str(pathlib.Path(__file__).resolve().parents[1])  # the safex package this runs


@dataclass(frozen=True)
class SweepResult:
    """What a finished (or interrupted) submission produced."""

    submission_id: str
    directory: pathlib.Path
    parent_run_id: str
    experiment_id: str
    finished: list[str]
    failed: dict[str, str]
    stopped: list[str] = field(default_factory=list)
    """Trials an interrupt stopped after they started (resume continues them)."""
    pending: list[str] = field(default_factory=list)
    """Trials that had not started when the sweep was interrupted."""
    signal: int | None = None
    """The signal that interrupted the sweep (None: it ran to the end)."""
    leaderboard: Any = None
    """The submission's ranked table (a DataFrame, as logged on its parent run), or None."""
    report_note: str | None = None
    """Why there is no leaderboard, when there is none."""

    @property
    def interrupted(self) -> bool:
        return self.signal is not None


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
    # No public API does this. The environment variable reaches the processes Ray starts,
    # but this process read it when it first imported ray (before we could set it), and
    # `ray.init` turns a requested 127.0.0.1 (`_node_ip_address`) back into the routable
    # address unless the constant is off. A test in tests/unit/test_sweep_driver.py fails
    # when Ray renames or stops honouring it.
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


def stored_overrides(storage: str | os.PathLike[str], name: str,
                     resume: str | bool) -> tuple[pathlib.Path, dict[str, Any]]:
    """The submission directory to resume and its submission.json."""
    storage_root = pathlib.Path(storage).resolve()
    directory = (storage_root / name / resume if isinstance(resume, str)
                 else latest_submission(storage_root, name))
    if directory is None or not (directory / SUBMISSION_FILE).exists():
        raise FileNotFoundError(f"no submission of sweep {name!r} to resume under "
                                f"{storage_root / name}")
    return directory, json.loads((directory / SUBMISSION_FILE).read_text())


def resume_spec(spec: SweepSpec, meta: dict[str, Any]) -> SweepSpec:
    """The spec a resume runs: the file with the submission's own overrides (``--fit``'s
    included), which the command line may repeat but not change."""
    stored = SweepOverrides.from_dict(meta.get("overrides"))
    given = spec.overrides.user_part()
    if given and given != stored.user_part():
        raise ValueError(
            f"submission {meta['submission_id']} was made with "
            f"{stored.user_part().describe() or 'no overrides'}, not {given.describe()}; "
            "resume takes them from the submission: leave them off (or start a new one)")
    return spec.reapply(stored) if stored != spec.overrides else spec


def run_sweep(sweep: SweepSpec | str | os.PathLike[str], *, resume: str | bool = False,
              storage: str | os.PathLike[str] = DEFAULT_STORAGE, num_cpus: int | None = None,
              dashboard: bool = False, progress: bool = True, fit: bool = False,
              allow_pending: bool = False,
              on_plan: Callable[[SweepSpec, list[str], list[Node]], None] | None = None,
              write: Callable[[str], None] | None = None,
              live: bool | None = None) -> SweepResult:
    """Validate, check the fit, then run (or resume) a sweep in the foreground.

    `sweep` is a spec (as `load_sweep` made it, with any overrides) or a file. Before any
    trial starts the layout is checked against the cluster (`check_fit`: refuse, `fit`,
    or `allow_pending`), and `on_plan(spec, notes, nodes)` sees what will run where.
    `resume=True` continues the newest submission of this sweep, a string the one with that id;
    finished trials are skipped, unfinished ones continue from their last checkpoints,
    errored ones are retried from theirs. SIGINT / SIGTERM stop it cleanly (`interrupt`);
    the result then says so and lists the stopped and pending trials. Progress is a live
    table on a terminal and plain lines elsewhere (`live=None` picks by stderr).
    """
    spec = sweep if isinstance(sweep, SweepSpec) else load_sweep(sweep)
    write = write or (lambda line: print(line, file=sys.stderr, flush=True))
    storage_root = pathlib.Path(storage).resolve()
    meta: dict[str, Any] = {}
    if resume:
        directory, meta = stored_overrides(storage_root, spec.name, resume)
        spec = resume_spec(spec, meta).without(meta.get("skipped", ()))
    # Fit or refuse before anything is written or started.
    init_local_ray(num_cpus, dashboard)
    nodes = cluster_nodes()
    spec, notes = check_fit(spec, nodes, fit=fit, allow_pending=allow_pending)
    if on_plan is not None:
        on_plan(spec, notes, nodes)
    plans, init_states = prepare_sweep_sources(spec.expand(), spec.tracking.uri)
    tracker = MlflowTracker(spec.tracking.uri, spec.experiment)

    if resume:
        submission_id, parent_run_id = meta["submission_id"], meta["parent_run_id"]
        if spec.overrides != SweepOverrides.from_dict(meta.get("overrides")):
            raise ValueError(f"this cluster needs another layout than submission "
                             f"{submission_id} was made with ({spec.overrides.describe()}); "
                             "a resumed trial must keep its workers: resume it where it fits")
        tracker.reopen(parent_run_id)
    else:
        submission_id = dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:6]
        directory = storage_root / spec.name / submission_id
        directory.mkdir(parents=True, exist_ok=False)
        tags = {"safex.submission_id": submission_id, "safex.role": "sweep",
                "safex.sweep": spec.name, "safex.version": __version__,
                "git_commit": git_commit(), "safex.code": CODE_DIR}
        if spec.overrides:
            tags["safex.overrides"] = spec.overrides.describe()
        if spec.skipped:
            tags["safex.skipped_finished"] = str(len(spec.skipped))
        parent_run_id = tracker.start_run(f"{spec.name}-{submission_id}", tags=tags,
                                          params=flatten("", public_resolved(spec)))
        tracker.log_text(parent_run_id, yaml.safe_dump(public_resolved(spec), sort_keys=False),
                         "resolved_sweep.yaml")
        (directory / SUBMISSION_FILE).write_text(json.dumps({
            "submission_id": submission_id, "parent_run_id": parent_run_id,
            "sweep_file": spec.source_path, "name": spec.name,
            "experiment_id": tracker.experiment_id, "tracking_uri": tracker.display_uri,
            "overrides": spec.overrides.as_dict(),
            # --skip-finished: trials left out because the store held them finished; a
            # resume leaves out the same ones (Tune's grid must match its saved state).
            "skipped": list(spec.skipped),
        }, indent=2) + "\n")

    # Frequent checkpoints are our exactly-once logging design, not a misconfiguration.
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"  # ours (SweepInterrupt) handles it
    interrupt = SweepInterrupt(submission_id, write)
    mlflow_cb, callbacks = _live_callbacks(spec, plans, tracker, parent_run_id,
                                           submission_id, progress, write, live)
    with driver_callbacks(submission_id, [interrupt, *callbacks]) as forwarder, \
            interrupt.handling_signals():
        try:
            results = _tuner(spec, plans, directory, forwarder, submission_id,
                             restore=bool(resume), init_states=init_states).fit()
        finally:
            ray.kill(interrupt.flag)

    errors = {}
    for result in results:
        if result.error is not None and result.config:
            errors[result.config["plan"]["trial_id"]] = (
                str(result.error).strip().splitlines()[-1][:500])
    groups = interrupt.outcome()
    failed = {tid: errors.get(tid, "failed") for tid in groups["failed"]}
    # A signal that came as the last trials finished interrupted nothing.
    interrupted = interrupt.interrupted and bool(groups["stopped"] or groups["pending"])
    if interrupted:
        name = SIGNAL_NAMES.get(interrupt.signum, str(interrupt.signum))  # type: ignore[call-overload]
        mlflow_cb.mark_stopped(groups["stopped"], name)
        tracker.set_tags(parent_run_id, {
            "safex.interrupted_by": name, "safex.trials_finished": str(len(groups["finished"])),
            "safex.trials_stopped": str(len(groups["stopped"])),
            "safex.trials_pending": str(len(groups["pending"]))})
        tracker.finish(parent_run_id, "KILLED")
        board, note = None, "the submission was interrupted"
    else:
        tracker.set_tags(parent_run_id, {"safex.trials_finished": str(len(groups["finished"])),
                                         "safex.trials_failed": str(len(failed))})
        board, note = report_submission(tracker, parent_run_id)
        tracker.finish(parent_run_id, "FINISHED")
    return SweepResult(submission_id, directory, parent_run_id, tracker.experiment_id,
                       groups["finished"], failed, groups["stopped"], groups["pending"],
                       interrupt.signum if interrupted else None, board, note)


def report_submission(tracker: MlflowTracker, parent_run_id: str) -> tuple[Any, str | None]:
    """Per-run scores, slate tables and the leaderboard CSV onto the parent run.

    Returns (leaderboard, None), or (None, why) when nothing could be ranked: no finished
    run, or only envs without characteristic scores (e.g. CartPole-v1), whose runs still get
    `report/runs.csv` and the dashboard. A report failure (e.g. a suite env the reference
    does not cover) is recorded as a tag and returned as the reason, never raised.
    """
    from safex.dashboard.report import build_dashboard
    from safex.envs.slates import SLATES
    from safex.eval.leaderboard import covered_slate, run_table, scorable_envs, slate_table
    from safex.eval.tracking import experiment_runs

    try:
        runs, history = experiment_runs(tracker.uri, tracker.experiment)
        runs = runs[runs["parent_run_id"] == parent_run_id]
        table = run_table(runs, history, reference=None)
        if table.empty:
            return None, "no trial of this submission finished"
        tracker.log_text(parent_run_id, table.to_csv(index=False), "report/runs.csv")
        envs = set(scorable_envs(table))
        board, note = None, None
        if envs:
            main = covered_slate(envs) or "custom"
            board = slate_table(table, main)
            tracker.log_text(parent_run_id, board.to_csv(index=False), "leaderboard.csv")
            for slate, members in SLATES.items():
                if set(members) <= envs and slate != main:
                    tracker.log_text(parent_run_id,
                                     slate_table(table, slate).to_csv(index=False),
                                     f"report/slate_{slate}.csv")
        else:
            note = ("no env of this submission has characteristic scores in the reference")
            tracker.set_tags(parent_run_id, {"safex.report_note": f"no leaderboard: {note}"})
        with tempfile.TemporaryDirectory() as directory:
            build_dashboard(tracker.uri, tracker.experiment,  # page + figures onto the run
                            pathlib.Path(directory) / "dashboard.html", log_run_id=parent_run_id)
        return board, note
    except (ValueError, LookupError) as exc:
        tracker.set_tags(parent_run_id, {"safex.report_error": str(exc)[:5000]})
        return None, str(exc)


def _live_callbacks(spec: SweepSpec, plans: list[TrialPlan], tracker: MlflowTracker,
                    parent_run_id: str, submission_id: str, progress: bool,
                    write: Callable[[str], None],
                    live: bool | None) -> tuple[MlflowCallback, list[tune.Callback]]:
    """This driver's callbacks: the MLflow writer (with a fresh evaluator) and the progress
    line. A resumed driver builds new ones; the Tuner only ever holds `DriverCallbacks`."""
    # Named after the submission, so trials can send it periodic videos (video_every).
    evaluator = EvaluationServiceActor.options(
        name=evaluator_name(submission_id), get_if_exists=True).remote(
        episodes=spec.evaluation.episodes, cost_limit=spec.evaluation.cost_limit,
        video=spec.evaluation.video_settings())
    mlflow_cb = MlflowCallback(tracker, parent_run_id, submission_id, git_commit(),
                               {p.trial_id: _resolved_yaml(p) for p in plans},
                               evaluator=evaluator)
    callbacks: list[tune.Callback] = [mlflow_cb]
    if progress:
        callbacks.append(progress_callback(
            sum(p.spec.total_steps for p in plans), {p.trial_id: p.spec.epochs for p in plans},
            spec.evaluation.cost_limit, live=live, write=write))
    return mlflow_cb, callbacks


def _tuner(spec: SweepSpec, plans: list[TrialPlan], directory: pathlib.Path,
           forwarder: DriverCallbacks, submission_id: str, restore: bool,
           init_states: dict[str, Any] | None = None) -> tune.Tuner:
    resources = plans[0].resources
    # The init_from parts go through the object store once (`with_parameters`), not
    # through every trial's config; a resumed driver binds them again.
    function = (tune.with_parameters(trial_trainable, init_states=init_states)
                if init_states else trial_trainable)
    # Bundle 0 (the learner's) also hosts the Tune function driving the trial.
    trainable = tune.with_resources(function,
                                    tune.PlacementGroupFactory(resources.bundles()))
    # Tune deletes a trial's oldest checkpoint when a new one exceeds num_to_keep, but
    # forces an experiment-state save only every num_to_keep checkpoints: a driver killed
    # in between leaves a state that points at a deleted checkpoint and the trial cannot
    # resume. Keeping more checkpoints than the (at most 2 s) stale state can skip closes
    # that window; the user's own TUNE_GLOBAL_CHECKPOINT_S is respected.
    os.environ.setdefault("TUNE_GLOBAL_CHECKPOINT_S", str(EXPERIMENT_STATE_PERIOD_S))
    tune_dir = directory / TUNE_DIR
    if restore and tune.Tuner.can_restore(str(tune_dir)):
        # The restored run config brings back the pickled forwarder, whose key (the
        # submission id) is the one this driver registered its live callbacks under.
        return tune.Tuner.restore(str(tune_dir), trainable, resume_unfinished=True,
                                  resume_errored=True,
                                  param_space=_param_space(spec, plans, submission_id))
    run_config = tune.RunConfig(
        name=TUNE_DIR, storage_path=str(directory), callbacks=[forwarder], verbose=0,
        failure_config=tune.FailureConfig(max_failures=spec.resources.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=CHECKPOINTS_KEPT))
    return tune.Tuner(
        trainable,
        param_space=_param_space(spec, plans, submission_id),
        tune_config=tune.TuneConfig(
            max_concurrent_trials=spec.resources.max_concurrent_trials,
            trial_name_creator=lambda t: t.config["plan"]["trial_id"],
            trial_dirname_creator=lambda t: t.config["plan"]["trial_id"]),
        run_config=run_config,
    )


def _param_space(spec: SweepSpec, plans: list[TrialPlan],
                 submission_id: str) -> dict[str, Any]:
    resources = plans[0].resources
    return {
        "submission_id": submission_id,  # names the stop flag the trials read
        "plan": tune.grid_search([_plan_to_config(p) for p in plans]),
        "learner_cpus": resources.learner_cpus,
        "worker_cpus": resources.worker_cpus,
        "learner_device": resources.learner_device,
        "checkpoint_every": spec.checkpoint_every,
        "video_every": spec.evaluation.video_every if spec.evaluation.video else 0,
    }
