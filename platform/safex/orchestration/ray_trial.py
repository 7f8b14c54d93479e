"""One trial on Ray: the trial loop of `safex.orchestration.trial` over actors.

`RayExecutor` runs a learner actor and rollout-worker actors: weights go out once per epoch
as one object-store reference, trajectories come back as numpy arrays. A worker that dies
mid-epoch is restarted by Ray and restored to its state at the start of that sampling,
then asked again: the epoch is neither lost nor counted twice.

`trial_trainable` is the Ray Tune function trainable that runs one such trial inside the
placement group Tune reserved for it.
"""

from __future__ import annotations

import pathlib
import tempfile
import time
from collections.abc import Mapping, Sequence
from typing import Any

import ray
from ray import tune
from ray.exceptions import ActorDiedError, ActorUnavailableError, RayActorError
from ray.util.scheduling_strategies import PlacementGroupSchedulingStrategy

from safex.algorithms import registry
from safex.algorithms.config_budget import env_transform_of
from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.core.types import Trajectory, UpdateStats
from safex.learners.actor import learner_actor
from safex.orchestration.trial import TrialLoop
from safex.workers.actor import RolloutWorkerActor

WORKER_RETRIES = 3
VIDEO_WAIT_S = 300.0  # at a trial's end, for the evaluator to film its last epoch videos
RESTART_TIMEOUT_S = 60.0
CHECKPOINT_FILE = "trial.pt"
_ACTOR_ERRORS = (RayActorError, ActorDiedError, ActorUnavailableError)


class RayExecutor:
    """Actors for one TrialSpec: a learner and `num_workers` rollout workers.

    Weights go out as one object-store reference per epoch; calls to one actor run in the
    order they were submitted, so a worker's snapshot (`get_state`) taken right before
    `sample` is exactly where that sampling started. A worker that died is restored from
    that snapshot with the same weights and asked again: the epoch is neither lost nor
    counted twice, and its data are the same as without the crash.
    """

    def __init__(self, spec: TrialSpec, learner_cpus: float = 1.0, worker_cpus: float = 1.0,
                 placement_group: Any = None, device: str = "cpu") -> None:
        config = registry.make_config(spec.algo, spec.config)
        config.check_batch(spec.steps_per_epoch)
        transform = env_transform_of(config)  # a budget transform (Saute, ET) or None

        def placed(bundle: int) -> dict[str, Any]:
            if placement_group is None:
                return {}
            return {"scheduling_strategy": PlacementGroupSchedulingStrategy(
                placement_group, placement_group_bundle_index=bundle)}

        gpu = device != "cpu"
        first_worker = 2 if gpu and placement_group is not None else 1
        self.workers = [
            RolloutWorkerActor.options(num_cpus=worker_cpus, **placed(first_worker + i)).remote(
                spec.env, spec.envs_per_worker, spec.seed, worker_id=i,
                env_transform=transform)
            for i in range(spec.num_workers)
        ]
        self.shape = ray.get(self.workers[0].env_shape.remote())
        # The learner shares bundle 0 with the Tune function that drives this trial: that
        # function only waits on actors, so the reservation is the learner's. Its GPU has
        # bundle 1 to itself (see TrialResources.bundles), so Ray gives the device to it.
        learner_options: dict[str, Any] = (
            {"num_cpus": 0, **placed(1 if gpu else 0)} if placement_group is not None
            else {"num_cpus": learner_cpus})
        if gpu:
            learner_options["num_gpus"] = 1
        self.learner = learner_actor(spec.algo).options(**learner_options).remote(
            spec.algo, self.shape, spec.seed, config=spec.config,
            batch_size=spec.steps_per_epoch, device=device)
        self.worker_restarts = 0
        self._steps = spec.steps_per_worker
        self._weights: Any = None
        self._snapshots: list[dict[str, Any]] | None = None
        self._samples: list[Any] | None = None

    @property
    def weights_ref(self) -> Any:
        """The object ref of the weights broadcast last: the policy the workers act with."""
        return self._weights

    def broadcast(self) -> None:
        self._weights = self.learner.get_weights.remote()
        for worker in self.workers:
            worker.set_weights.remote(self._weights)

    def start_sampling(self, steps_per_worker: int) -> None:
        self._steps = steps_per_worker
        # Synchronous, so the state is safe here before a worker can die while sampling.
        self._snapshots = ray.get([w.get_state.remote() for w in self.workers])
        self._samples = [w.sample.remote(steps_per_worker) for w in self.workers]

    def collect(self, policy_version: int) -> list[Trajectory]:
        """Every worker's chunk; a dead worker is restored and asked again.

        A worker that died during sampling raises an actor error; one that died before it
        comes back from Ray's restart with fresh state, which shows as a chunk with the
        wrong index or policy version. Both are restored to the snapshot and re-sampled.
        """
        if self._samples is None or self._snapshots is None:
            raise RuntimeError("collect() without start_sampling()")
        refs, snapshots = self._samples, self._snapshots
        self._samples = None
        trajectories = []
        for i, ref in enumerate(refs):
            expected = (int(snapshots[i]["chunk_index"]), policy_version)
            for attempt in range(WORKER_RETRIES + 1):
                try:
                    traj = ray.get(ref)
                    if (traj.chunk_index, traj.policy_version) == expected:
                        trajectories.append(traj)
                        break
                except _ACTOR_ERRORS:
                    pass
                if attempt == WORKER_RETRIES:
                    raise RuntimeError(f"rollout worker {i} failed {WORKER_RETRIES + 1} times "
                                       f"in epoch {policy_version}")
                self.worker_restarts += 1
                self._restore_worker(i, snapshots[i])
                ref = self.workers[i].sample.remote(self._steps)
        self._snapshots = None
        return trajectories

    def _restore_worker(self, i: int, state: Mapping[str, Any]) -> None:
        """Put worker i back to `state`, waiting (bounded) for Ray's restart."""
        worker = self.workers[i]
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        while True:
            try:
                ray.get([worker.set_state.remote(state),
                         worker.set_weights.remote(self._weights)])
                return
            except _ACTOR_ERRORS:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def update_policy(self, trajectories: list[Trajectory]) -> None:
        ray.get(self.learner.update_policy.remote(trajectories))

    def fit(self) -> UpdateStats:
        return ray.get(self.learner.fit.remote())

    def learner_state(self) -> dict[str, Any]:
        return ray.get(self.learner.state_dict.remote())

    def load_learner_state(self, state: Mapping[str, Any]) -> None:
        ray.get(self.learner.load_state_dict.remote(state))

    def worker_states(self) -> list[dict[str, Any]]:
        if self._snapshots is not None:
            return list(self._snapshots)
        return ray.get([w.get_state.remote() for w in self.workers])

    def set_worker_states(self, states: Sequence[Mapping[str, Any]]) -> None:
        ray.get([w.set_state.remote(s) for w, s in zip(self.workers, states, strict=True)])

    def shutdown(self) -> None:
        for actor in (*self.workers, self.learner):
            ray.kill(actor)


class RayTrialRunner(TrialLoop):
    """The trial loop over a `RayExecutor` (same epochs, metrics and checkpoints as
    `safex train`)."""

    def __init__(self, spec: TrialSpec, learner_cpus: float = 1.0, worker_cpus: float = 1.0,
                 placement_group: Any = None, overlap: bool = True,
                 device: str = "cpu") -> None:
        super().__init__(spec, RayExecutor(spec, learner_cpus, worker_cpus, placement_group,
                                           device), overlap=overlap)

    @property
    def worker_restarts(self) -> int:
        return self.executor.worker_restarts


def trial_trainable(config: dict[str, Any],
                    init_states: Mapping[str, Any] | None = None) -> None:
    """Ray Tune function trainable: one safex trial per Tune trial.

    `config` carries the trial spec, the per-actor CPUs and the checkpoint interval. Every
    report with a checkpoint is a point the trial can resume from; the driver-side MLflow
    writer logs metrics only up to such points, so a resumed trial never logs an epoch twice.
    When the driver raises its stop flag (Ctrl-C, SIGTERM: see `interrupt`), the trial
    checkpoints the epoch it is in, reports that it stopped and idles until Tune ends it,
    without returning (a returned trial would count as finished). `init_states` (bound by
    `tune.with_parameters`, so they travel through the object store) holds the
    `transfer.InitState` of every resolved `init_from` source; a trial with one starts from
    it unless it resumes from its own checkpoint.
    """
    from safex.orchestration.interrupt import STOP_KEY, find_stop_flag, flag_raised

    flag = find_stop_flag(config.get("submission_id"))
    if flag_raised(flag):  # started while the sweep is stopping: train nothing
        tune.report({STOP_KEY: 1.0})
        _idle()
    spec = TrialSpec(**config["plan"]["trial"])
    runner = RayTrialRunner(spec, learner_cpus=config["learner_cpus"],
                            worker_cpus=config["worker_cpus"],
                            placement_group=ray.util.get_current_placement_group(),
                            device=str(config.get("learner_device", "cpu")))
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:
        with checkpoint.as_directory() as directory:
            runner.load_state_dict(load_checkpoint(pathlib.Path(directory) / CHECKPOINT_FILE))
    elif spec.init_from is not None:
        from safex.orchestration.transfer import apply_init

        apply_init(runner, (init_states or {})[spec.init_from])
    every = int(config["checkpoint_every"])
    node_id = ray.get_runtime_context().get_node_id()
    videos = PeriodicVideos(config, spec)
    try:
        while not runner.done:
            metrics: dict[str, Any] = {**runner.run_epoch(), "node_id": node_id}
            videos.after_epoch(runner, int(metrics["epoch"]))
            stop = not runner.done and flag_raised(flag)
            if stop:
                metrics[STOP_KEY] = 1.0
            if runner.done or stop or runner.epoch % every == 0:
                with tempfile.TemporaryDirectory() as directory:
                    save_checkpoint(pathlib.Path(directory) / CHECKPOINT_FILE,
                                    runner.state_dict())
                    tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(directory))
            else:
                tune.report(metrics)
            if stop:
                runner.executor.shutdown()  # free the CPUs now; the next sampling is moot
                _idle()
        videos.finish()
    finally:
        runner.shutdown()


class PeriodicVideos:
    """`evaluation.video_every: N`: after every N-th epoch, the trial hands the weights it
    just broadcast (an object-store reference, nothing is copied here) to the sweep's
    evaluation service, which films them while the trial trains on.

    The last epoch is not sent: its policy is the final one, which the service films
    anyway (the same episode); the driver logs that video under the epoch's name too. The
    weights' references belong to this trial, so before it returns it waits (at most
    `VIDEO_WAIT_S`) until the service has filmed what it sent.
    """

    def __init__(self, config: Mapping[str, Any], spec: TrialSpec) -> None:
        from safex.eval.actor import find_evaluator

        self.every = int(config.get("video_every") or 0)
        self.evaluator = find_evaluator(config.get("submission_id")) if self.every else None
        self.trial_id = str(config["plan"]["trial_id"])
        self.env = spec.env
        self.pending: list[Any] = []

    def after_epoch(self, runner: RayTrialRunner, epoch: int) -> None:
        if self.evaluator is None or runner.done or (epoch + 1) % self.every:
            return
        self.pending.append(self.evaluator.film_epoch.remote(
            self.trial_id, epoch, self.env, runner.executor.weights_ref))
        _, self.pending = ray.wait(self.pending, num_returns=len(self.pending), timeout=0)

    def finish(self) -> None:
        if self.pending:
            ray.wait(self.pending, num_returns=len(self.pending), timeout=VIDEO_WAIT_S)


def _idle() -> None:
    """Wait for Tune to end this trial's actor (it does once every trial has stopped)."""
    while True:
        time.sleep(1.0)
