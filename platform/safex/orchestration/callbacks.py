"""Ray Tune callbacks that run in the sweep driver: the MLflow writer and the progress line.

Both run in the driver process only, so the MLflow store needs to be reachable from there
and nowhere else. The Tuner itself holds only a `DriverCallbacks` forwarder (see there):
the live callbacks are never pickled into the experiment directory, and a resumed driver
brings its own.

Exactly-once metrics: a trial reports every epoch, but an epoch is written to MLflow only
once a checkpoint at or after it has been reported. If the trial (or the driver) dies, the
trial resumes from its last checkpoint and re-runs just the epochs that were never written,
so nothing is lost and nothing is logged twice. Each child run also remembers the last
epoch it holds, so a restarted driver skips what an earlier one already wrote.
"""

from __future__ import annotations

import contextlib
import json
import pathlib
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import ray
from ray import tune

from safex import __version__
from safex.algorithms import registry
from safex.core.checkpoint import load_checkpoint
from safex.envs.factory import env_family
from safex.envs.suite import get_spec
from safex.eval.option_traces import TRACE_ARTIFACT
from safex.eval.tracking import MlflowTracker, flatten
from safex.orchestration.estimate import human
from safex.orchestration.trial import METRIC_NAMES

LOGGED_KEYS = METRIC_NAMES
_TUNE_PREFIXES = ("config/", "time_", "timers/")


def _is_extra(key: str) -> bool:
    """A metric an algorithm added (`explore/bonus`), not one Ray Tune adds itself."""
    return "/" in key and not key.startswith(_TUNE_PREFIXES)
EPOCH_KEY = "time/env_steps"  # every epoch logs it; its steps are the logged epochs


def safex_trial_id(trial: Any) -> str:
    return str(trial.config["plan"]["trial_id"])


def trial_params(spec: Mapping[str, Any]) -> dict[str, str]:
    """A trial run's MLflow params: its TrialSpec fields and the fully resolved algorithm
    config (`algo.*`, defaults included, not just overrides)."""
    params = flatten("", {k: v for k, v in spec.items() if k != "config"})
    resolved = registry.make_config(spec["algo"], spec["config"]).model_dump(mode="json")
    params.update(flatten("algo", resolved))
    return params


def env_tags(env: str) -> dict[str, str]:
    """The env tags of a trial run: ``env`` and ``env_family`` always, and ``robot``,
    ``task``, ``level`` for Safety Gym envs (the only ones that have them)."""
    family = env_family(env)
    if family != "safety-gym":
        return {"env": env, "env_family": family}
    spec = get_spec(env)
    return {"env": spec.name, "env_family": family, "robot": spec.robot, "task": spec.task,
            "level": str(spec.level)}


# --------------------------------------------------------------------- the Tuner's callback
_LIVE: dict[str, list[tune.Callback]] = {}  # key -> this process's live callbacks


class DriverCallbacks(tune.Callback):
    """The one callback a sweep's Tuner holds: a key to the driver's live callbacks.

    Tune pickles the run config, callbacks included, into the experiment directory, and
    `Tuner.restore` runs the unpickled copies; Ray has no public way to give a restored
    Tuner new callbacks. Ours hold an MLflow client (whose URI may carry credentials) and
    an evaluator actor handle, which must not be pickled and die with the driver anyway.
    So the Tuner gets this forwarder, whose only state is a key (the submission id), and
    every driver, the first and each resumed one, registers its own live callbacks under
    that key with `driver_callbacks` for as long as the Tuner runs.
    """

    def __init__(self, key: str) -> None:
        self.key = key

    def live(self) -> list[tune.Callback]:
        try:
            return _LIVE[self.key]
        except KeyError:
            raise RuntimeError(
                f"no live callbacks for sweep submission {self.key!r} in this process: a "
                "Tuner holding DriverCallbacks must run inside driver_callbacks()") from None


def _forward(name: str) -> Callable[..., None]:
    def hook(self: DriverCallbacks, **info: Any) -> None:
        for callback in self.live():
            getattr(callback, name)(**info)

    hook.__name__ = hook.__qualname__ = name
    hook.__doc__ = f"`tune.Callback.{name}`, forwarded to the live callbacks in order."
    return hook


# Every hook of the public base class (Tune calls them with keyword arguments only), so a
# hook added by a later Ray reaches the live callbacks too.
FORWARDED_HOOKS = tuple(name for name in vars(tune.Callback)
                        if name == "setup" or name.startswith("on_"))
for _name in FORWARDED_HOOKS:
    setattr(DriverCallbacks, _name, _forward(_name))
del _name


@contextlib.contextmanager
def driver_callbacks(key: str, callbacks: Sequence[tune.Callback]) -> Iterator[DriverCallbacks]:
    """Make `callbacks` the live callbacks of `key` in this process while the block runs."""
    if key in _LIVE:
        raise RuntimeError(f"sweep submission {key!r} is already being driven in this process")
    _LIVE[key] = list(callbacks)
    try:
        yield DriverCallbacks(key)
    finally:
        del _LIVE[key]


class MlflowCallback(tune.Callback):
    """One MLflow child run per trial under the submission's parent run."""

    def __init__(self, tracker: MlflowTracker, parent_run_id: str, submission_id: str,
                 git_commit: str, resolved_configs: Mapping[str, str],
                 evaluator: Any = None) -> None:
        self.tracker = tracker
        self.parent_run_id = parent_run_id
        self.submission_id = submission_id
        self.git_commit = git_commit
        self.resolved_configs = resolved_configs
        self.run_ids: dict[str, str] = {}
        self.last_logged: dict[str, int] = {}
        self.pending: dict[str, list[tuple[int, dict[str, float]]]] = defaultdict(list)
        self.nodes: dict[str, str] = {}
        self.evaluator = evaluator  # EvaluationServiceActor handle, or None
        self.evaluations: dict[Any, str] = {}  # report ref -> the trial's run id
        # report ref -> the name its final video also goes by: the last epoch's periodic
        # video (video_every), which the trial leaves to the final evaluation
        self.final_epoch_video: dict[Any, str] = {}
        self._epoch_videos: Any = None  # the evaluator's take_epoch_videos call in flight

    def _run(self, trial: Any) -> str:
        tid = safex_trial_id(trial)
        if tid in self.run_ids:
            return self.run_ids[tid]
        keys = {"safex.submission_id": self.submission_id, "safex.trial_id": tid}
        run_id = self.tracker.find_run(keys)
        if run_id is None:
            spec = trial.config["plan"]["trial"]
            tags = {**keys, "algorithm": spec["algo"], **env_tags(spec["env"]),
                    "seed": str(spec["seed"]), "safex.version": __version__,
                    "git_commit": self.git_commit, "safex.sweep": self.tracker.experiment}
            params = trial_params(spec)
            run_id = self.tracker.start_run(tid, tags, params, parent_run_id=self.parent_run_id)
            self.tracker.log_text(run_id, self.resolved_configs.get(tid, ""), "resolved.yaml")
            self.last_logged[tid] = -1
        else:
            self.tracker.reopen(run_id)
            steps = self.tracker.logged_steps(run_id, EPOCH_KEY)
            self.last_logged[tid] = steps[-1] if steps else -1
        self.run_ids[tid] = run_id
        return run_id

    def _flush(self, trial: Any) -> None:
        tid = safex_trial_id(trial)
        run_id = self._run(trial)
        for epoch, metrics in self.pending.pop(tid, []):
            if epoch > self.last_logged[tid]:
                self.tracker.log_metrics(run_id, metrics, step=epoch)
                self.last_logged[tid] = epoch

    def on_trial_start(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        self._run(trial)

    def on_trial_result(self, iteration: int, trials: list[Any], trial: Any,
                        result: dict[str, Any], **info: Any) -> None:
        if "epoch" not in result:
            return
        tid = safex_trial_id(trial)
        node = result.get("node_id")
        if node and self.nodes.get(tid) != node:
            self.nodes[tid] = node
            self.tracker.set_tags(self._run(trial), {"ray.node_id": str(node)})
        # The catalogue plus the algorithm's namespaced extras (explore/*, aux/*, ...).
        metrics = {k: float(result[k]) for k in result
                   if k in LOGGED_KEYS or (_is_extra(k) and isinstance(result[k], int | float))}
        self.pending[safex_trial_id(trial)].append((int(result["epoch"]), metrics))

    def on_checkpoint(self, iteration: int, trials: list[Any], trial: Any, checkpoint: Any,
                      **info: Any) -> None:
        self._flush(trial)

    def on_trial_recover(self, iteration: int, trials: list[Any], trial: Any,
                         **info: Any) -> None:
        # The retry restarts from the last checkpoint: drop the epochs it will redo.
        self.pending.pop(safex_trial_id(trial), None)

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any,
                          **info: Any) -> None:
        self._flush(trial)
        run_id = self._run(trial)
        checkpoint = getattr(trial, "checkpoint", None)
        if checkpoint is not None and checkpoint.path:
            path = pathlib.Path(checkpoint.path) / "trial.pt"
            if path.exists():
                self.tracker.log_artifact(run_id, path, "checkpoint")
                self._submit_evaluation(trial, run_id, path)
        self.tracker.finish(run_id, "FINISHED")

    # ------------------------------------------------------------------ evaluation
    def _submit_evaluation(self, trial: Any, run_id: str, path: pathlib.Path) -> None:
        if self.evaluator is None:
            return
        state = load_checkpoint(path)
        tid = safex_trial_id(trial)
        ref = self.evaluator.evaluate.remote(tid, trial.config["plan"]["trial"],
                                             state["learner"], state["history"])
        self.evaluations[ref] = run_id
        every, epochs = int(trial.config.get("video_every") or 0), len(state["history"])
        if every and epochs and epochs % every == 0:
            self.final_epoch_video[ref] = f"epoch_{epochs - 1}"

    def collect_evaluations(self, timeout: float | None = 0.0) -> None:
        """Write every finished evaluation report to its trial's run (non-blocking at 0)."""
        if not self.evaluations:
            return
        done, _ = ray.wait(list(self.evaluations), num_returns=len(self.evaluations),
                           timeout=timeout)
        for ref in done:
            run_id = self.evaluations.pop(ref)
            try:
                report = ray.get(ref)
            except Exception as exc:  # an evaluation failure must not end the sweep
                self.tracker.set_tags(run_id, {"safex.eval_error": str(exc)[-5000:]})
                continue
            self.tracker.log_metrics(run_id, report.metrics(), step=0)
            epoch_name = self.final_epoch_video.pop(ref, None)
            if report.video is not None:  # video/final.mp4 + its keyframe filmstrip
                self.tracker.log_video(run_id, report.video.mp4, report.video.filmstrip)
                if epoch_name is not None:
                    self.tracker.log_video(run_id, report.video.mp4, name=epoch_name)
            if report.xy_traces is not None:  # option discovery: every context's x-y path
                self.tracker.log_text(run_id, json.dumps(report.xy_traces), TRACE_ARTIFACT)
            self.tracker.set_tags(run_id, {
                "eval.reference": report.reference,
                "eval.seeds": ",".join(map(str, report.eval_seeds))})
            self.tracker.log_text(run_id, json.dumps(report.as_dict(), indent=2),
                                  "eval_report.json")

    def collect_epoch_videos(self, wait: bool = False) -> None:
        """Log the periodic videos the evaluator has filmed (`video/epoch_<E>.mp4`).

        One `take_epoch_videos` call is in flight at a time and is only read once done, so
        the driver's loop never waits for an evaluator busy filming; `wait` drains it (at
        the end, when every trial has waited for its own videos)."""
        if self.evaluator is None:
            return
        # Draining takes two calls: one in flight may have been answered before the last
        # videos were filmed.
        for _ in range(2 if wait else 1):
            if self._epoch_videos is None:
                self._epoch_videos = self.evaluator.take_epoch_videos.remote()
            if not wait and not ray.wait([self._epoch_videos], timeout=0)[0]:
                return
            ref, self._epoch_videos = self._epoch_videos, None
            try:
                videos = ray.get(ref)
            except Exception as exc:  # the evaluator died: its videos are lost, not the sweep
                print(f"[safex] periodic videos lost: {exc}", file=sys.stderr)
                return
            self._log_epoch_videos(videos)

    def _log_epoch_videos(self, videos: Sequence[Any]) -> None:
        for item in videos:
            run_id = self.run_ids.get(item.trial_id)
            if run_id is None:
                continue
            if item.video is None:
                self.tracker.set_tags(run_id, {"safex.video_error": f"epoch {item.epoch}: "
                                                                    f"{item.error}"[:5000]})
            else:
                self.tracker.log_video(run_id, item.video.mp4, name=f"epoch_{item.epoch}")

    def on_step_begin(self, iteration: int, trials: list[Any], **info: Any) -> None:
        self.collect_evaluations(timeout=0.0)
        self.collect_epoch_videos()

    def on_experiment_end(self, trials: list[Any], **info: Any) -> None:
        self.collect_evaluations(timeout=None)
        self.collect_epoch_videos(wait=True)

    def mark_stopped(self, trial_ids: list[str], signal_name: str) -> None:
        """Trials an interrupt stopped: their runs become KILLED (RUNNING again on resume).

        Epochs after their last checkpoint were never logged and are dropped here; the
        resumed trial trains them again from that checkpoint.
        """
        for tid in trial_ids:
            self.pending.pop(tid, None)
            run_id = self.run_ids.get(tid)
            if run_id is None:
                continue
            self.tracker.set_tags(run_id, {
                "safex.stopped_by": signal_name,
                "safex.stopped_after_epoch": str(self.last_logged.get(tid, -1))})
            self.tracker.finish(run_id, "KILLED")

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any,
                       **info: Any) -> None:
        self.pending.pop(safex_trial_id(trial), None)
        run_id = self._run(trial)
        message = _error_text(trial)
        self.tracker.set_tags(run_id, {"safex.error": message.strip().splitlines()[-1][:5000]
                                       if message.strip() else "unknown error"})
        self.tracker.log_text(run_id, message, "error.txt")
        self.tracker.finish(run_id, "FAILED")


def _error_text(trial: Any) -> str:
    for attr in ("error_file", "local_error_file"):
        path = getattr(trial, attr, None)
        if path and pathlib.Path(path).exists():
            return pathlib.Path(path).read_text(errors="replace")
    return str(getattr(trial, "error_msg", "") or "")


class ProgressCallback(tune.Callback):
    """A live status line: trials done/running/failed/pending, env steps, steps/s, ETA."""

    def __init__(self, total_steps: int, write: Callable[[str], None] | None = None,
                 every_s: float = 2.0) -> None:
        self.total_steps = total_steps
        self.write = write or (lambda line: print(line, file=sys.stderr, flush=True))
        self.every_s = every_s
        self.steps: dict[str, float] = {}
        self.rates: dict[str, float] = {}
        self._last_seen: dict[str, str] = {}
        self._status: dict[str, str] = {}  # overrides of t.status (at the experiment's end)
        self.start = time.monotonic()
        self.start_steps: float | None = None
        self._last = 0.0

    def _line(self, trials: list[Any]) -> str:
        status: dict[str, int] = defaultdict(int)
        for t in trials:
            status[self._status.get(safex_trial_id(t), t.status)] += 1
            self._count_finished_before(t)
        done = sum(self.steps.values())
        if self.start_steps is None:
            self.start_steps = done
        elapsed = time.monotonic() - self.start
        # The running trials' own measured rates (their last epoch's perf/sps), summed:
        # what the cluster does now, unlike the average since start that counts start-up.
        running = [safex_trial_id(t) for t in trials if t.status == "RUNNING"]
        rate = sum(self.rates.get(tid, 0.0) for tid in running)
        if rate <= 0:
            rate = (done - self.start_steps) / elapsed if elapsed > 0 else 0.0
        left = max(0.0, self.total_steps - done)
        eta = human(left / rate) if rate > 0 else "?"
        return (f"[safex] trials: {status['TERMINATED']} done, {status['RUNNING']} running, "
                f"{status['ERROR']} failed, {status['PENDING'] + status['PAUSED']} pending | "
                f"env steps {int(done):,}/{self.total_steps:,} | {rate:,.0f} steps/s | "
                f"ETA {eta}")

    def _count_finished_before(self, trial: Any) -> None:
        """A resumed sweep's trials that finished before it report nothing now: their steps
        come from the result Tune restored, or the line would count them as never run."""
        tid = safex_trial_id(trial)
        if tid in self.steps or trial.status != "TERMINATED":
            return
        metadata = getattr(trial, "run_metadata", None)
        restored = (getattr(metadata, "last_result", None) or {}).get("time/env_steps")
        if restored:
            self.steps[tid] = float(restored)

    def on_trial_result(self, iteration: int, trials: list[Any], trial: Any,
                        result: dict[str, Any], **info: Any) -> None:
        if "epoch" not in result:  # e.g. a trial's "stopped" report
            return
        self.steps[safex_trial_id(trial)] = float(result.get("time/env_steps", 0.0))
        if result.get("perf/sps"):
            self.rates[safex_trial_id(trial)] = float(result["perf/sps"])
        now = time.monotonic()
        if now - self._last >= self.every_s:
            self._last = now
            self.write(self._line(trials))

    def on_trial_complete(self, iteration: int, trials: list[Any], trial: Any,
                          **info: Any) -> None:
        self.write(f"[safex] finished {safex_trial_id(trial)}")
        self.write(self._line(trials))

    def on_trial_error(self, iteration: int, trials: list[Any], trial: Any, **info: Any) -> None:
        self.write(f"[safex] FAILED {safex_trial_id(trial)}: {_error_text(trial).strip()[-300:]}")

    def on_step_end(self, iteration: int, trials: list[Any], **info: Any) -> None:
        # Tune marks every trial TERMINATED while it cleans up, also trials an interrupt
        # stopped: the last line shows them as the loop last saw them.
        self._last_seen = {safex_trial_id(t): str(t.status) for t in trials}

    def on_experiment_end(self, trials: list[Any], **info: Any) -> None:
        self._status = dict(self._last_seen)
        self.write(self._line(trials))
