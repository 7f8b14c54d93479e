"""One trial on Ray: a learner actor and rollout-worker actors, driven epoch by epoch.

`RayTrialRunner` has the interface of the in-process `TrialRunner` (same epochs, same
metrics, same checkpoints) with the work done by actors: weights go out once per epoch as
one object-store reference, trajectories come back as numpy arrays and are handed to the
learner by reference. A worker that dies mid-epoch is restarted by Ray and restored to its
state at the start of the epoch, then asked again: the epoch is neither lost nor counted
twice, and its data are the same as without the crash.

`trial_trainable` is the Ray Tune function trainable that runs one such trial inside the
placement group Tune reserved for it.
"""

from __future__ import annotations

import pathlib
import tempfile
import time
from collections.abc import Mapping
from typing import Any

import ray
from ray import tune
from ray.exceptions import ActorDiedError, ActorUnavailableError, RayActorError
from ray.util.scheduling_strategies import PlacementGroupSchedulingStrategy

from safex.algorithms import registry
from safex.config.trial import TrialSpec, check_resumable
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.envs.suite import act_dim, get_spec, obs_dim
from safex.learners.actor import LearnerActor
from safex.orchestration.trial import epoch_metrics
from safex.workers.actor import RolloutWorkerActor

WORKER_RETRIES = 3
RESTART_TIMEOUT_S = 60.0
CHECKPOINT_FILE = "trial.pt"
_ACTOR_ERRORS = (RayActorError, ActorDiedError, ActorUnavailableError)


class RayTrialRunner:
    """Actors for one TrialSpec; `run_epoch` samples, updates and broadcasts."""

    def __init__(self, spec: TrialSpec, learner_cpus: float = 1.0, worker_cpus: float = 1.0,
                 placement_group: Any = None) -> None:
        self.spec = spec
        config = registry.make_config(spec.algo, spec.config)
        config.check_batch(spec.steps_per_epoch)
        env = get_spec(spec.env)

        def placed(bundle: int) -> dict[str, Any]:
            if placement_group is None:
                return {}
            return {"scheduling_strategy": PlacementGroupSchedulingStrategy(
                placement_group, placement_group_bundle_index=bundle)}

        # The learner shares bundle 0 with the Tune function that drives this trial: that
        # function only waits on actors, so the reservation is the learner's.
        learner_options = ({"num_cpus": 0, **placed(0)} if placement_group is not None
                           else {"num_cpus": learner_cpus})
        self.learner = LearnerActor.options(**learner_options).remote(
            spec.algo, obs_dim(env), act_dim(env), spec.seed, config=spec.config,
            batch_size=spec.steps_per_epoch)
        self.workers = [
            RolloutWorkerActor.options(num_cpus=worker_cpus, **placed(1 + i)).remote(
                spec.env, spec.envs_per_worker, spec.seed, worker_id=i,
                hidden_sizes=tuple(config.hidden_sizes), activation=config.activation)
            for i in range(spec.num_workers)
        ]
        self.epoch = 0
        self.totals = {"steps": 0.0, "cost": 0.0}
        self.history: list[dict[str, float]] = []
        self.worker_restarts = 0
        self._weights = self.learner.get_weights.remote()
        ray.get([w.set_weights.remote(self._weights) for w in self.workers])
        self._snapshot()

    @property
    def done(self) -> bool:
        return self.epoch >= self.spec.epochs

    def _sample(self) -> list[Any]:
        """Trajectories of all workers; a dead worker is restored and asked again.

        A worker that died during the epoch raises an actor error; one that died between
        epochs comes back from Ray's restart with fresh state, which shows as a chunk with
        the wrong index or policy version. Both are restored to the snapshot taken at the
        end of the previous epoch and re-sampled.
        """
        refs = [w.sample.remote(self.spec.steps_per_worker) for w in self.workers]
        trajectories = []
        for i, ref in enumerate(refs):
            for attempt in range(WORKER_RETRIES + 1):
                try:
                    traj = ray.get(ref)
                    if (traj.chunk_index, traj.policy_version) == (self._chunks[i], self.epoch):
                        trajectories.append(traj)
                        break
                except _ACTOR_ERRORS:
                    pass
                if attempt == WORKER_RETRIES:
                    raise RuntimeError(f"rollout worker {i} failed {WORKER_RETRIES + 1} times "
                                       f"in epoch {self.epoch}")
                self.worker_restarts += 1
                self._restore_worker(i)
                ref = self.workers[i].sample.remote(self.spec.steps_per_worker)
        self._chunks = [c + 1 for c in self._chunks]
        return trajectories

    def _restore_worker(self, i: int) -> None:
        """Put worker i back to the last snapshot, waiting (bounded) for Ray's restart."""
        worker = self.workers[i]
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        while True:
            try:
                ray.get([worker.set_state.remote(self._snapshots[i]),
                         worker.set_weights.remote(self._weights)])
                return
            except _ACTOR_ERRORS:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def _snapshot(self) -> None:
        """Every worker's state now: where a restarted worker resumes next epoch."""
        self._snapshots = ray.get([w.get_state.remote() for w in self.workers])
        self._chunks = [int(s["chunk_index"]) for s in self._snapshots]

    def run_epoch(self) -> dict[str, float]:
        start = time.perf_counter()
        trajectories = self._sample()
        sampled = time.perf_counter()
        stats = ray.get(self.learner.update.remote(trajectories))
        self._weights = self.learner.get_weights.remote()
        ray.get([w.set_weights.remote(self._weights) for w in self.workers])
        self._snapshot()
        updated = time.perf_counter()
        metrics = epoch_metrics(trajectories, stats, self.totals, sampled - start,
                                updated - sampled)
        metrics["epoch"] = float(stats.epoch)
        metrics["perf/worker_restarts"] = float(self.worker_restarts)
        self.history.append(metrics)
        self.epoch += 1
        return metrics

    def state_dict(self) -> dict[str, Any]:
        return {
            "spec": self.spec.as_dict(),
            "learner": ray.get(self.learner.state_dict.remote()),
            "workers": ray.get([w.get_state.remote() for w in self.workers]),
            "totals": dict(self.totals),
            "history": list(self.history),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        check_resumable(state["spec"], self.spec)
        ray.get(self.learner.load_state_dict.remote(state["learner"]))
        ray.get([w.set_state.remote(s)
                 for w, s in zip(self.workers, state["workers"], strict=True)])
        self.totals = {k: float(v) for k, v in state["totals"].items()}
        self.history = [dict(h) for h in state["history"]]
        self.epoch = len(self.history)
        self._weights = self.learner.get_weights.remote()
        ray.get([w.set_weights.remote(self._weights) for w in self.workers])
        self._snapshot()

    def shutdown(self) -> None:
        for actor in (*self.workers, self.learner):
            ray.kill(actor)


def trial_trainable(config: dict[str, Any]) -> None:
    """Ray Tune function trainable: one safex trial per Tune trial.

    `config` carries the trial spec, the per-actor CPUs and the checkpoint interval. Every
    report with a checkpoint is a point the trial can resume from; the driver-side MLflow
    writer logs metrics only up to such points, so a resumed trial never logs an epoch twice.
    """
    spec = TrialSpec(**config["plan"]["trial"])
    runner = RayTrialRunner(spec, learner_cpus=config["learner_cpus"],
                            worker_cpus=config["worker_cpus"],
                            placement_group=ray.util.get_current_placement_group())
    checkpoint = tune.get_checkpoint()
    if checkpoint is not None:
        with checkpoint.as_directory() as directory:
            runner.load_state_dict(load_checkpoint(pathlib.Path(directory) / CHECKPOINT_FILE))
    every = int(config["checkpoint_every"])
    node_id = ray.get_runtime_context().get_node_id()
    try:
        while not runner.done:
            metrics = {**runner.run_epoch(), "node_id": node_id}
            if runner.done or runner.epoch % every == 0:
                with tempfile.TemporaryDirectory() as directory:
                    save_checkpoint(pathlib.Path(directory) / CHECKPOINT_FILE,
                                    runner.state_dict())
                    tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(directory))
            else:
                tune.report(metrics)
    finally:
        runner.shutdown()
