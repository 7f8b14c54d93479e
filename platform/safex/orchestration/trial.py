"""One training trial: one epoch loop for every executor.

`TrialLoop` is the loop; an executor runs its steps, either in this process
(`LocalExecutor`: plain objects, sampling in a background thread) or on Ray actors
(`safex.orchestration.ray_trial.RayExecutor`). Both run the same worker and learner classes,
so a local run and a distributed one have the same numerics.

Per epoch k (overlapped, the default):

    trajectories_k = collect(sampling of epoch k)        # policy k
    learner.update_policy(trajectories_k)                # policy k+1
    broadcast policy k+1; start sampling epoch k+1       # workers busy from here ...
    stats_k = learner.fit()                              # ... while critics/aux models fit
    metrics_k

Sampling needs only the policy and the observation statistics, which `update_policy` has
already produced, and batch k+1's values come from the critics `fit` left, exactly as in
the sequential order (`overlap=False`: sample, update_policy, fit, broadcast), so both
orders give bit-identical trajectories, parameters and metrics
(tests/integration/test_trial_loop.py). The workers' state is snapshotted right before
each sampling starts: that is what checkpoints hold and where a restarted Ray worker
resumes, so neither an interruption nor a crash loses or repeats an epoch.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from safex.config.trial import TrialSpec, check_resumable
from safex.core.types import EnvShape, Trajectory, UpdateStats

METRIC_NAMES = (
    "train/ep_ret", "train/ep_cost", "train/ep_len", "train/episodes", "train/cost_rate",
    "train/epoch_cost_rate", "lagrange/lambda", "lagrange/mean_ep_cost", "loss/pi",
    "loss/v_r", "loss/v_c", "policy/kl", "policy/entropy", "policy/clip_frac", "value/ev_r",
    "value/ev_c", "perf/sps", "perf/sample_s", "perf/update_s", "perf/fit_s", "perf/epoch_s",
    "perf/worker_restarts", "perf/load1", "time/env_steps",
)


def epoch_metrics(trajectories: Sequence[Trajectory], stats: UpdateStats,
                  totals: dict[str, float], timing: Mapping[str, float]) -> dict[str, float]:
    """The documented per-epoch metric catalogue (METRIC_NAMES) from raw results, plus the
    algorithm's namespaced extras (keys with a '/', e.g. ``explore/bonus``).

    ``timing``: ``sample_s`` (the slowest worker's own sampling time), ``update_s`` (policy
    step and broadcast: the part sampling waits for), ``fit_s`` (critics and auxiliary
    models, overlapped with the next sampling), ``epoch_s`` (wall time of the epoch),
    ``load1`` (the machine's 1-minute load average at the epoch's end: a timing taken
    beside other work is told apart from one on an idle machine afterwards).
    """
    episodes = [ep for t in trajectories for ep in t.episodes]
    steps = sum(t.num_steps for t in trajectories)
    epoch_cost = float(sum(float(t.costs.sum()) for t in trajectories))
    totals["steps"] += steps
    totals["cost"] += epoch_cost

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else math.nan

    return {
        "train/ep_ret": mean([e.ret for e in episodes]),
        "train/ep_cost": mean([e.cost for e in episodes]),
        "train/ep_len": mean([float(e.length) for e in episodes]),
        "train/episodes": float(len(episodes)),
        "train/cost_rate": totals["cost"] / totals["steps"],
        "train/epoch_cost_rate": epoch_cost / steps,
        "lagrange/lambda": stats.lagrange,
        "lagrange/mean_ep_cost": stats.mean_ep_cost,
        "loss/pi": stats.loss_pi,
        "loss/v_r": stats.loss_v_r,
        "loss/v_c": stats.loss_v_c,
        "policy/kl": stats.kl,
        "policy/entropy": stats.entropy,
        "policy/clip_frac": stats.clip_frac,
        "value/ev_r": stats.explained_var_r,
        "value/ev_c": stats.explained_var_c,
        "perf/sps": steps / timing["epoch_s"],
        "perf/sample_s": timing["sample_s"],
        "perf/update_s": timing["update_s"],
        "perf/fit_s": timing["fit_s"],
        "perf/epoch_s": timing["epoch_s"],
        "perf/worker_restarts": timing.get("worker_restarts", 0.0),
        "perf/load1": timing.get("load1", math.nan),
        "time/env_steps": totals["steps"],
        **{k: v for k, v in stats.extras.items() if "/" in k},
    }


def _policy_lag(spec: TrialSpec) -> int:
    """The lag in windows a trial's config allows (on-policy: any; the orders agree)."""
    from safex.algorithms import registry

    return int(getattr(registry.make_config(spec.algo, spec.config), "max_policy_lag", 1))


def _load1() -> float:
    """1-minute load average (NaN where the platform has none)."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return math.nan


class Executor(Protocol):
    """Where a trial's learner and workers run. Sampling is asynchronous: `start_sampling`
    snapshots every worker and starts it; `collect` waits for the chunks."""

    shape: EnvShape
    worker_restarts: int

    def broadcast(self) -> None: ...

    def start_sampling(self, steps_per_worker: int) -> None: ...

    def collect(self, policy_version: int) -> list[Trajectory]: ...

    def update_policy(self, trajectories: list[Trajectory]) -> None: ...

    def fit(self) -> UpdateStats: ...

    def learner_state(self) -> dict[str, Any]: ...

    def load_learner_state(self, state: Mapping[str, Any]) -> None: ...

    def worker_states(self) -> list[dict[str, Any]]: ...

    def set_worker_states(self, states: Sequence[Mapping[str, Any]]) -> None: ...

    def shutdown(self) -> None: ...


class TrialLoop:
    """The epoch loop of one TrialSpec over any executor."""

    def __init__(self, spec: TrialSpec, executor: Executor, overlap: bool = True) -> None:
        self.spec = spec
        self.executor = executor
        # An off-policy learner trains in `fit`: overlapping it with the next window's
        # sampling is a policy lag of one window, which `max_policy_lag: 0` rules out.
        self.overlap = overlap and _policy_lag(spec) > 0
        self.epoch = 0
        self.totals = {"steps": 0.0, "cost": 0.0}
        self.history: list[dict[str, float]] = []
        self._sampling = False
        self._last_end = 0.0
        executor.broadcast()

    @property
    def done(self) -> bool:
        return self.epoch >= self.spec.epochs

    @property
    def learner(self) -> Any:
        """The executor's learner: an object in process, an actor handle on Ray."""
        return self.executor.learner  # type: ignore[attr-defined]

    @property
    def workers(self) -> list[Any]:
        return self.executor.workers  # type: ignore[attr-defined]

    def run_epoch(self) -> dict[str, float]:
        """Sample (or finish sampling) one epoch, update, broadcast; the epoch's metrics."""
        ex, steps = self.executor, self.spec.steps_per_worker
        start = time.perf_counter()
        epoch_start = self._last_end if self._sampling else start
        if not self._sampling:
            ex.start_sampling(steps)
        trajectories = ex.collect(self.epoch)
        self._sampling = False
        collected = time.perf_counter()
        ex.update_policy(trajectories)
        if self.overlap:
            ex.broadcast()
            if self.epoch + 1 < self.spec.epochs:
                ex.start_sampling(steps)
                self._sampling = True
            updated = time.perf_counter()
            stats = ex.fit()
            fitted = time.perf_counter()
            update_s, fit_s = updated - collected, fitted - updated
        else:
            policy_done = time.perf_counter()
            stats = ex.fit()
            fitted = time.perf_counter()
            ex.broadcast()
            update_s = time.perf_counter() - fitted + policy_done - collected
            fit_s = fitted - policy_done
        end = time.perf_counter()
        self._last_end = end
        timing = {"sample_s": max(t.sample_s for t in trajectories), "update_s": update_s,
                  "fit_s": fit_s, "epoch_s": end - epoch_start,
                  "worker_restarts": float(ex.worker_restarts), "load1": _load1()}
        metrics = epoch_metrics(trajectories, stats, self.totals, timing)
        metrics["epoch"] = float(stats.epoch)
        self.history.append(metrics)
        self.epoch += 1
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """Learner, workers as of the start of the next epoch's sampling, totals, history."""
        return {
            "spec": self.spec.as_dict(),
            "learner": self.executor.learner_state(),
            "workers": self.executor.worker_states(),
            "totals": dict(self.totals),
            "history": list(self.history),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        check_resumable(state["spec"], self.spec)
        if self._sampling:  # sampled with the old policy: discard
            self.executor.collect(self.epoch)
            self._sampling = False
        self.executor.load_learner_state(state["learner"])
        self.executor.set_worker_states(state["workers"])
        self.totals = {k: float(v) for k, v in state["totals"].items()}
        self.history = [dict(h) for h in state["history"]]
        self.epoch = len(self.history)
        self.executor.broadcast()

    def shutdown(self) -> None:
        """Wait for a sampling in flight (its data are not needed) and release the
        executor; an error of that sampling must not hide the one that stopped the run."""
        if self._sampling:
            self._sampling = False
            try:
                self.executor.collect(self.epoch)
            except Exception:  # discarded data; already stopping
                pass
        self.executor.shutdown()


SAMPLERS = ("thread", "process")


class LocalExecutor:
    """Workers and learner without Ray. The learner is an object in this process; the
    workers sample in one background thread (`sampler="thread"`, `ThreadWorkers`) or live
    in one child process (`sampler="process"`, `ProcessWorkers`: sampling gets a core of
    its own, at the cost of a second interpreter's start-up). Both have one interface."""

    def __init__(self, spec: TrialSpec, device: str = "cpu", sampler: str = "thread") -> None:
        from safex.algorithms import registry
        from safex.algorithms.config_budget import env_transform_of
        from safex.learners import make_learner

        if sampler not in SAMPLERS:
            raise ValueError(f"sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
        config = registry.make_config(spec.algo, spec.config)
        config.check_batch(spec.steps_per_epoch)  # fail before any env is built
        transform = env_transform_of(config)  # a budget transform (Saute, ET) or None
        self.sampler = sampler
        if sampler == "process":
            from safex.orchestration.sampler_process import ProcessWorkers as Sampling
        else:
            from safex.orchestration.sampler_thread import ThreadWorkers as Sampling
        self.sampling: Any = Sampling(spec.env, spec.envs_per_worker, spec.seed,
                                      spec.num_workers, env_transform=transform)
        self.shape = self.sampling.shape
        try:
            self.learner = make_learner(spec.algo, self.shape, spec.seed, config=spec.config,
                                        batch_size=spec.steps_per_epoch, device=device)
        except BaseException:
            self.shutdown()
            raise
        self.worker_restarts = 0
        self._snapshot: list[dict[str, Any]] | None = None

    @property
    def workers(self) -> list[Any]:
        """The worker objects (thread sampler only: the process sampler's live in its
        child)."""
        return self.sampling.workers

    def broadcast(self) -> None:
        self.sampling.set_weights(self.learner.get_weights())

    def start_sampling(self, steps_per_worker: int) -> None:
        self._snapshot = self.sampling.get_states()
        self.sampling.start_sample(steps_per_worker)

    def collect(self, policy_version: int) -> list[Trajectory]:
        if self._snapshot is None:
            raise RuntimeError("collect() without start_sampling()")
        self._snapshot = None
        return self.sampling.collect_sample()

    def update_policy(self, trajectories: list[Trajectory]) -> None:
        self.learner.update_policy(trajectories)

    def fit(self) -> UpdateStats:
        return self.learner.fit()

    def learner_state(self) -> dict[str, Any]:
        return self.learner.state_dict()

    def load_learner_state(self, state: Mapping[str, Any]) -> None:
        self.learner.load_state_dict(state)

    def worker_states(self) -> list[dict[str, Any]]:
        if self._snapshot is not None:
            return list(self._snapshot)
        return self.sampling.get_states()

    def set_worker_states(self, states: Sequence[Mapping[str, Any]]) -> None:
        self.sampling.set_states(states)

    def shutdown(self) -> None:
        sampling = getattr(self, "sampling", None)  # None: failed before it was built
        if sampling is not None:
            sampling.close()
            self.sampling = None


class TrialRunner(TrialLoop):
    """`safex train`'s trial: the loop over a `LocalExecutor`."""

    def __init__(self, spec: TrialSpec, overlap: bool = True, device: str = "cpu",
                 sampler: str = "thread") -> None:
        super().__init__(spec, LocalExecutor(spec, device, sampler), overlap=overlap)


def format_epoch(metrics: Mapping[str, float], epochs: int) -> str:
    """One progress line in Spinning Up's vocabulary."""
    return (f"Epoch {int(metrics['epoch']) + 1:>4}/{epochs}  "
            f"AverageEpRet {metrics['train/ep_ret']:8.3f}  "
            f"AverageEpCost {metrics['train/ep_cost']:7.2f}  "
            f"CostRate {metrics['train/cost_rate']:.4f}  "
            f"λ {metrics['lagrange/lambda']:.4f}  {_step_summary(metrics)}  "
            f"steps/s {metrics['perf/sps']:6.0f}  TotalEnvSteps {int(metrics['time/env_steps'])}")


def _step_summary(metrics: Mapping[str, float]) -> str:
    """The policy step's KL, or an off-policy window's gradient steps and policy lag."""
    if "offpolicy/updates" in metrics:
        return (f"GradSteps {int(metrics['offpolicy/updates'])}  "
                f"Lag {int(metrics['offpolicy/policy_lag'])}")
    return f"KL {metrics['policy/kl']:.5f}"
