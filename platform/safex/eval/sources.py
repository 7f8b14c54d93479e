"""Where a saved policy comes from: the RUN argument of `safex eval`.

RUN may be a `safex train` run directory (`checkpoint.pt`), a checkpoint file (ours or a
sweep trial's `trial.pt`), an MLflow run id (its `checkpoint/trial.pt` artifact, which a
sweep logs when the trial finishes) or `EXPERIMENT/TRIAL_ID`. Every refusal says what was
looked for and where.
"""

from __future__ import annotations

import pathlib
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from safex.core.checkpoint import load_checkpoint

__all__ = ["PolicySource", "check_checkpoint", "resolve_policy"]

RUN_DIR_CHECKPOINTS = ("checkpoint.pt", "trial.pt")  # safex train; a Tune checkpoint folder
MLFLOW_CHECKPOINT = "checkpoint/trial.pt"
_RUN_ID = re.compile(r"^[0-9a-f]{32}$")
_LEARNER_KEYS = ("model_spec", "models", "config", "obs_stats")


@dataclass(frozen=True)
class PolicySource:
    """A loaded checkpoint and where it came from (the MLflow run, when there is one)."""

    label: str
    checkpoint: pathlib.Path
    state: dict[str, Any]
    run_id: str | None = None

    @property
    def learner(self) -> dict[str, Any]:
        return self.state["learner"]

    @property
    def trained_env(self) -> str:
        return str(self.state["spec"]["env"])

    @property
    def algorithm(self) -> str:
        return str(self.state["spec"]["algo"])


def check_checkpoint(path: pathlib.Path, state: Any) -> dict[str, Any]:
    """`state` if it is a safex trial checkpoint, else a ValueError naming what is missing."""
    problem = None
    if not isinstance(state, Mapping):
        problem = f"it holds a {type(state).__name__}, not a mapping"
    else:
        missing = [k for k in ("spec", "learner") if k not in state]
        learner = state.get("learner")
        if missing:
            problem = f"keys {', '.join(missing)} are missing"
        elif not isinstance(learner, Mapping) or any(k not in learner for k in _LEARNER_KEYS):
            problem = f"its learner state lacks {', '.join(_LEARNER_KEYS)}"
        elif not isinstance(state["spec"], Mapping) or "env" not in state["spec"]:
            problem = "its trial spec names no env"
    if problem:
        raise ValueError(f"{path}: not a safex checkpoint ({problem}); expected a file written "
                         "by `safex train` (RUN_DIR/checkpoint.pt) or a sweep trial (trial.pt)")
    return dict(state)


def _from_file(path: pathlib.Path, label: str, run_id: str | None = None) -> PolicySource:
    return PolicySource(label, path, check_checkpoint(path, load_checkpoint(path)), run_id)


def _from_directory(path: pathlib.Path) -> PolicySource:
    for name in RUN_DIR_CHECKPOINTS:
        if (path / name).is_file():
            return _from_file(path / name, str(path))
    what = ("a safex train run directory" if (path / "spec.json").is_file()
            else "a directory")
    raise FileNotFoundError(f"{path} is {what} without a checkpoint yet: none of "
                            f"{', '.join(RUN_DIR_CHECKPOINTS)} in it (safex train writes "
                            "checkpoint.pt every --checkpoint-every epochs and at the end)")


def _from_mlflow(run_id: str, label: str, tracking_uri: str | None,
                 workdir: pathlib.Path) -> PolicySource:
    from safex.eval.tracking import run_artifact

    path = run_artifact(tracking_uri, run_id, MLFLOW_CHECKPOINT, workdir)
    if path is None:
        raise FileNotFoundError(f"MLflow run {run_id} ({label}) has no checkpoint yet: no "
                                f"{MLFLOW_CHECKPOINT} artifact (a sweep logs it when the "
                                "trial finishes)")
    return _from_file(path, label, run_id)


def resolve_policy(run: str, tracking_uri: str | None = None,
                   workdir: str | pathlib.Path | None = None) -> PolicySource:
    """Load the policy RUN names. Downloads (MLflow) go to `workdir` (a temp dir if None;
    the loaded state does not need the file afterwards)."""
    path = pathlib.Path(run).expanduser()
    if path.is_dir():
        return _from_directory(path)
    if path.is_file():
        return _from_file(path, str(path))
    work = pathlib.Path(workdir) if workdir else pathlib.Path(tempfile.mkdtemp(prefix="safex-"))
    if _RUN_ID.match(run):
        return _from_mlflow(run, f"run {run}", tracking_uri, work)
    experiment, sep, trial = run.partition("/")
    if sep and experiment and trial and "/" not in trial:
        from safex.eval.tracking import trial_run_id

        run_id = trial_run_id(tracking_uri, experiment, trial)
        return _from_mlflow(run_id, run, tracking_uri, work)
    raise FileNotFoundError(f"RUN {run!r} is neither an existing run directory or checkpoint "
                            "file, an MLflow run id (32 hex digits) nor EXPERIMENT/TRIAL_ID")
