"""MLflow writer: the only module of safex that imports mlflow.

One process writes (the sweep driver), with explicit run ids through `MlflowClient`, so
trials on other nodes never need access to the store. Layout: one experiment per sweep,
one parent run per submission, one child run per trial (tag `mlflow.parentRunId`).
Credentials embedded in a tracking URI are never written to params, tags or logs:
`redact_uri` is applied to every URI that leaves this module.
"""

from __future__ import annotations

import math
import pathlib
import re
import time
from collections.abc import Iterable, Mapping
from typing import Any

import mlflow
from mlflow.entities import Metric, Param, RunTag
from mlflow.tracking import MlflowClient

from safex.core.uris import redact_uri
from safex.eval import metrics

PARAM_VALUE_LIMIT = 6000
SOURCE_RUN_TAG = "safex.source_run_id"  # an imported run: the run id it had in its record
BATCH_LIMIT = 100
__all__ = ["MlflowTracker", "flatten", "redact_uri", "resolve_tracking_uri"]


def resolve_tracking_uri(uri: str | None) -> str:
    """`uri`, or MLflow's own default (an SQLite file in the working directory)."""
    return uri if uri else mlflow.get_tracking_uri()


class StoreError(OSError):
    """An MLflow store that cannot be opened (not a database, locked, unreachable)."""


def open_client(uri: str | None) -> MlflowClient:
    """A client of the store at `uri` (None: MLflow's default), or a StoreError naming the
    store. MLflow opens (and migrates) a SQL store when the client is made, and a file that
    is not a database surfaces as SQLAlchemy's own error type, which no caller expects."""
    resolved = resolve_tracking_uri(uri)
    try:
        return MlflowClient(tracking_uri=resolved)
    except Exception as exc:
        raise StoreError(f"cannot open the MLflow store {redact_uri(resolved)}: "
                         f"{type(exc).__name__}: {str(exc).splitlines()[0][:300]}") from exc


def artifact_root(uri: str) -> str | None:
    """Where a new experiment of a local SQLite store keeps its artifacts: beside the store
    (`DIR/NAME.db` -> `DIR/NAME-artifacts/`), never MLflow's `./mlruns` of whatever
    directory the process runs in, which two stores would share (their experiment 1
    colliding) and which litters the caller's working directory. None for other stores
    (a tracking server decides for itself)."""
    prefix = "sqlite:///"
    if not uri.startswith(prefix):
        return None
    db = pathlib.Path(uri[len(prefix):].split("?", 1)[0]).resolve()
    return (db.parent / f"{db.stem}-artifacts").as_uri()


def experiment_id(client: MlflowClient, uri: str, experiment: str) -> str:
    """The named experiment's id, created (artifacts beside the store) if it is new."""
    found = client.get_experiment_by_name(experiment)
    if found is not None:
        return str(found.experiment_id)
    root = artifact_root(uri)
    location = f"{root}/{re.sub(r'[^A-Za-z0-9_.-]+', '_', experiment)}" if root else None
    return str(client.create_experiment(experiment, artifact_location=location))


def flatten(prefix: str, value: Any) -> dict[str, str]:
    """Nested mappings as dotted keys, values as strings (MLflow params)."""
    out: dict[str, str] = {}
    if isinstance(value, Mapping):
        for k, v in value.items():
            out.update(flatten(f"{prefix}.{k}" if prefix else str(k), v))
    else:
        out[prefix] = str(value)[:PARAM_VALUE_LIMIT]
    return out


def _chunks(items: list[Any], size: int = BATCH_LIMIT) -> Iterable[list[Any]]:
    for i in range(0, len(items), size):
        yield items[i:i + size]


class MlflowTracker:
    """Creates and fills the experiment / parent / child runs of one sweep."""

    def __init__(self, uri: str | None, experiment: str) -> None:
        self.uri = resolve_tracking_uri(uri)
        self.client = open_client(self.uri)
        self.experiment_id = experiment_id(self.client, self.uri, experiment)
        self.experiment = experiment

    def __getstate__(self) -> dict[str, Any]:
        # Tune pickles its callbacks into the experiment directory: keep secrets out of it.
        return {"uri": redact_uri(self.uri), "experiment": self.experiment,
                "experiment_id": self.experiment_id}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # An unpickled tracker is inert; the driver installs a live one on resume.
        self.uri, self.experiment = state["uri"], state["experiment"]
        self.experiment_id = state["experiment_id"]
        self.client = None  # type: ignore[assignment]

    @property
    def display_uri(self) -> str:
        return redact_uri(self.uri)

    # ------------------------------------------------------------------ runs
    def find_run(self, tags: Mapping[str, str]) -> str | None:
        """Id of the newest run of this experiment carrying all `tags`, if any."""
        clauses = " and ".join(f"tags.`{k}` = '{v}'" for k, v in tags.items())
        runs = self.client.search_runs([self.experiment_id], filter_string=clauses,
                                       max_results=1, order_by=["attributes.start_time DESC"])
        return runs[0].info.run_id if runs else None

    def start_run(self, name: str, tags: Mapping[str, str], params: Mapping[str, str],
                  parent_run_id: str | None = None) -> str:
        all_tags = dict(tags)
        if parent_run_id is not None:
            all_tags["mlflow.parentRunId"] = parent_run_id
        run = self.client.create_run(self.experiment_id, run_name=name, tags=all_tags)
        run_id = run.info.run_id
        for chunk in _chunks([Param(k, v) for k, v in params.items()]):
            self.client.log_batch(run_id, params=chunk)
        return run_id

    def reopen(self, run_id: str) -> None:
        self.client.update_run(run_id, status="RUNNING")

    def set_tags(self, run_id: str, tags: Mapping[str, str]) -> None:
        for chunk in _chunks([RunTag(k, str(v)) for k, v in tags.items()]):
            self.client.log_batch(run_id, tags=chunk)

    def log_metrics(self, run_id: str, metrics: Mapping[str, float], step: int) -> None:
        """Finite metrics at `step` (NaN, e.g. no finished episode, is skipped)."""
        now = int(time.time() * 1000)
        items = [Metric(k, float(v), now, int(step)) for k, v in metrics.items()
                 if isinstance(v, int | float) and math.isfinite(float(v))]
        for chunk in _chunks(items, 1000):
            self.client.log_batch(run_id, metrics=chunk)

    def log_history(self, run_id: str, rows: Iterable[tuple[str, int, float]]) -> None:
        """A whole metric history at once: (key, step, value) rows, non-finite skipped."""
        now = int(time.time() * 1000)
        items = [Metric(str(k), float(v), now, int(step)) for k, step, v in rows
                 if math.isfinite(float(v))]
        for chunk in _chunks(items, 1000):
            self.client.log_batch(run_id, metrics=chunk)

    def logged_steps(self, run_id: str, key: str) -> list[int]:
        return sorted(m.step for m in self.client.get_metric_history(run_id, key))

    def log_artifact(self, run_id: str, path: str | pathlib.Path,
                     artifact_path: str | None = None) -> None:
        self.client.log_artifact(run_id, str(path), artifact_path)

    def log_text(self, run_id: str, text: str, artifact_file: str) -> None:
        self.client.log_text(run_id, text, artifact_file)

    def log_video(self, run_id: str, mp4: bytes, filmstrip: bytes | None = None,
                  name: str = "final") -> None:
        """A policy video as `video/NAME.mp4`, its keyframes as `video/NAME_filmstrip.png`
        (the dashboard's filmstrip; the MLflow UI shows both)."""
        import tempfile

        files = {f"{name}.mp4": mp4}
        if filmstrip:
            files[f"{name}_filmstrip.png"] = filmstrip
        with tempfile.TemporaryDirectory() as directory:
            for file, data in files.items():
                path = pathlib.Path(directory) / file
                path.write_bytes(data)
                self.client.log_artifact(run_id, str(path), "video")

    def finish(self, run_id: str, status: str = "FINISHED") -> None:
        self.client.set_terminated(run_id, status=status)

    # ------------------------------------------------------------------ reading back
    def child_runs(self, parent_run_id: str) -> list[Any]:
        return self.client.search_runs(
            [self.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{parent_run_id}'",
            max_results=10_000, order_by=["attributes.start_time ASC"])

    def metric_series(self, run_id: str, key: str) -> list[tuple[int, float]]:
        """(step, value) pairs of one metric, sorted by step."""
        return sorted((m.step, m.value) for m in self.client.get_metric_history(run_id, key))

    def trial_summaries(self, parent_run_id: str,
                        last_epochs: int = metrics.LAST_EPOCHS) -> list[dict[str, Any]]:
        """Per child run: final return and cost (mean of the last epochs) and cost rate.

        The same J_r / J_c / rho_c rules as the leaderboard (`safex.eval.metrics`), so the
        summary `safex submit` prints matches the ranked table.
        """
        rows = []
        for run in self.child_runs(parent_run_id):
            def series(key: str, run_id: str = run.info.run_id) -> list[float]:
                return [v for _, v in self.metric_series(run_id, key)]

            rate = series("train/cost_rate")
            rows.append({
                "trial": run.info.run_name, "status": run.info.status,
                "algorithm": run.data.tags.get("algorithm", "?"),
                "env": run.data.tags.get("env", "?"), "seed": run.data.tags.get("seed", "?"),
                "ep_ret": metrics.tail_mean(series("train/ep_ret"), last_epochs),
                "ep_cost": metrics.tail_mean(series("train/ep_cost"), last_epochs),
                "cost_rate": metrics.final_cost_rate(rate),
                "epochs": len(rate),
            })
        return rows


# ---------------------------------------------------------------------- read-only views
def _experiment(client: MlflowClient, experiment: str, uri: str | None) -> Any:
    """The named experiment, or a LookupError listing the ones the store has."""
    found = client.get_experiment_by_name(experiment)
    if found is None:
        names = sorted(e.name for e in client.search_experiments())
        raise LookupError(f"no MLflow experiment {experiment!r} at "
                          f"{redact_uri(resolve_tracking_uri(uri))}; experiments there: "
                          f"{', '.join(names) or 'none'}")
    return found


def experiment_runs(uri: str | None, experiment: str) -> tuple[Any, Any]:
    """Tidy tables of one experiment's trial runs, for reports (leaderboard, dashboard).

    Returns `(runs, history)` as pandas DataFrames:
    - runs: one row per trial (child) run: run_id, parent_run_id, submission_id, trial_id,
      status, algorithm, env, env_family, robot, task, level (those three None outside the
      Safety Gym suite), seed, error, every `params.*` as
      `param.<name>`, every final metric as `metric.<key>`, and `eval.*` metrics.
    - history: one row per (run_id, key, step) with the value, for every logged metric.
    Raises LookupError when the experiment does not exist.
    """
    import pandas as pd

    client = open_client(uri)
    found = _experiment(client, experiment, uri)
    runs = client.search_runs([found.experiment_id], filter_string="tags.`safex.trial_id` != ''",
                              max_results=50_000)
    rows, history = [], []
    for run in runs:
        tags = run.data.tags
        row: dict[str, Any] = {
            "run_id": run.info.run_id, "parent_run_id": tags.get("mlflow.parentRunId"),
            "submission_id": tags.get("safex.submission_id"),
            "trial_id": tags.get("safex.trial_id"), "status": run.info.status,
            "algorithm": tags.get("algorithm"), "env": tags.get("env"),
            "env_family": tags.get("env_family"),
            "robot": tags.get("robot"), "task": tags.get("task"),
            "level": int(tags["level"]) if tags.get("level") else None,
            "seed": int(tags["seed"]) if tags.get("seed") else None,
            "error": tags.get("safex.error"),
            "git_commit": tags.get("git_commit"),
            "source_run_id": tags.get(SOURCE_RUN_TAG),
            "start_time": run.info.start_time, "end_time": run.info.end_time,
        }
        row.update({f"param.{k}": v for k, v in run.data.params.items()})
        row.update({f"metric.{k}": v for k, v in run.data.metrics.items()})
        rows.append(row)
        for key in run.data.metrics:
            for m in client.get_metric_history(run.info.run_id, key):
                history.append({"run_id": run.info.run_id, "key": key, "step": m.step,
                                "value": m.value})
    return pd.DataFrame(rows), pd.DataFrame(history, columns=["run_id", "key", "step", "value"])


def finished_trial_params(uri: str | None, experiment: str) -> dict[str, dict[str, str]]:
    """trial id -> params of the newest FINISHED trial run of `experiment` (imported runs
    included); empty when the experiment does not exist yet."""
    client = open_client(uri)
    found = client.get_experiment_by_name(experiment)
    if found is None:
        return {}
    runs = client.search_runs(
        [found.experiment_id],
        filter_string="tags.`safex.trial_id` != '' and attributes.status = 'FINISHED'",
        max_results=50_000, order_by=["attributes.start_time ASC"])
    return {run.data.tags["safex.trial_id"]: dict(run.data.params) for run in runs}


# ---------------------------------------------------------------------- videos and eval_cli
def trial_run_id(uri: str | None, experiment: str, trial_id: str) -> str:
    """The newest run of `experiment` for sweep trial `trial_id`, or a LookupError that
    lists the experiment's trials."""
    client = open_client(uri)
    found = _experiment(client, experiment, uri)
    runs = client.search_runs([found.experiment_id],
                              filter_string=f"tags.`safex.trial_id` = '{trial_id}'",
                              max_results=1, order_by=["attributes.start_time DESC"])
    if runs:
        return str(runs[0].info.run_id)
    trials = sorted({r.data.tags.get("safex.trial_id", "") for r in client.search_runs(
        [found.experiment_id], filter_string="tags.`safex.trial_id` != ''",
        max_results=1000)})
    raise LookupError(f"experiment {experiment!r} has no trial {trial_id!r}; its trials: "
                      f"{', '.join(trials) or 'none'}")


def run_artifact(uri: str | None, run_id: str, artifact: str,
                 dest: str | pathlib.Path) -> pathlib.Path | None:
    """Download one artifact of a run into `dest`; None when the run has no such file.
    A run id unknown to the store is a LookupError."""
    client = open_client(uri)
    try:
        client.get_run(run_id)
    except mlflow.exceptions.MlflowException:
        raise LookupError(f"no MLflow run {run_id!r} at "
                          f"{redact_uri(resolve_tracking_uri(uri))}") from None
    folder, _, name = artifact.rpartition("/")
    if name not in {pathlib.PurePosixPath(f.path).name
                    for f in client.list_artifacts(run_id, folder or None)}:
        return None
    return pathlib.Path(client.download_artifacts(run_id, artifact, str(dest)))


def log_run_results(uri: str | None, run_id: str, metrics: Mapping[str, float],
                    tags: Mapping[str, str], files: Iterable[str | pathlib.Path],
                    artifact_path: str) -> None:
    """Attach one command's results to an existing run: metrics at step 0, tags, files."""
    client = open_client(uri)
    now = int(time.time() * 1000)
    items = [Metric(k, float(v), now, 0) for k, v in metrics.items() if math.isfinite(float(v))]
    for chunk in _chunks(items, 1000):
        client.log_batch(run_id, metrics=chunk)
    for chunk in _chunks([RunTag(k, str(v)) for k, v in tags.items()]):
        client.log_batch(run_id, tags=chunk)
    for path in files:
        client.log_artifact(run_id, str(path), artifact_path)


def run_video(uri: str | None, run_id: str, name: str = "final") -> dict[str, Any] | None:
    """A run's `video/NAME.mp4`: its `runs:/` URI, its place in the artifact store
    (`artifact_uri`: a local path or URL) and its filmstrip PNG bytes (None if absent);
    None when the run has no such video."""
    import tempfile

    client = open_client(uri)
    files = {pathlib.PurePosixPath(f.path).name for f in client.list_artifacts(run_id, "video")}
    if f"{name}.mp4" not in files:
        return None
    strip = None
    if f"{name}_filmstrip.png" in files:
        with tempfile.TemporaryDirectory() as directory:
            strip = pathlib.Path(client.download_artifacts(
                run_id, f"video/{name}_filmstrip.png", directory)).read_bytes()
    root = client.get_run(run_id).info.artifact_uri.rstrip("/")
    return {"uri": f"runs:/{run_id}/video/{name}.mp4",
            "artifact_uri": redact_uri(f"{root}/video/{name}.mp4"), "filmstrip": strip}


# ---------------------------------------------------------------------- dashboard
def find_tagged_run(uri: str | None, experiment: str, tags: Mapping[str, str]) -> str | None:
    """Id of the newest run of `experiment` carrying all `tags`; None when the experiment
    or such a run does not exist (read-only: never creates the experiment)."""
    client = open_client(uri)
    found = client.get_experiment_by_name(experiment)
    if found is None:
        return None
    clauses = " and ".join(f"tags.`{k}` = '{v}'" for k, v in tags.items())
    runs = client.search_runs([found.experiment_id], filter_string=clauses, max_results=1,
                              order_by=["attributes.start_time DESC"])
    return str(runs[0].info.run_id) if runs else None


def log_figures(uri: str | None, run_id: str, figures: Mapping[str, Any]) -> None:
    """Matplotlib figures onto a run (artifact file -> figure; the suffix picks the
    format), so the MLflow UI shows the dashboard's charts."""
    client = open_client(uri)
    for artifact_file, figure in figures.items():
        client.log_figure(run_id, figure, artifact_file)


def run_metric_values(uri: str | None, run_id: str, key: str) -> list[float] | None:
    """One metric of any run of the store, by step; None when the run does not exist."""
    client = open_client(uri)
    try:
        client.get_run(run_id)
    except mlflow.exceptions.MlflowException:
        return None
    return [m.value for m in sorted(client.get_metric_history(run_id, key),
                                    key=lambda m: m.step)]
