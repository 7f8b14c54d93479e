"""One training trial: rollout workers feed a learner, epoch after epoch.

`TrialRunner` is the in-process loop (used by `safex train` and by tests). It is written
against the same worker and learner classes that the Ray actors wrap, so the numerics of a
local run and a distributed one are the same code.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from safex.config.trial import TrialSpec, check_resumable
from safex.core.types import Trajectory, UpdateStats

METRIC_NAMES = (
    "train/ep_ret", "train/ep_cost", "train/ep_len", "train/episodes", "train/cost_rate",
    "train/epoch_cost_rate", "lagrange/lambda", "lagrange/mean_ep_cost", "loss/pi",
    "loss/v_r", "loss/v_c", "policy/kl", "policy/entropy", "policy/clip_frac", "value/ev_r",
    "value/ev_c", "perf/sps", "perf/sample_s", "perf/update_s", "time/env_steps",
)


def epoch_metrics(trajectories: list[Trajectory], stats: UpdateStats, totals: dict[str, float],
                  sample_s: float, update_s: float) -> dict[str, float]:
    """The documented per-epoch metric catalogue (METRIC_NAMES) from raw results."""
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
        "perf/sps": steps / (sample_s + update_s),
        "perf/sample_s": sample_s,
        "perf/update_s": update_s,
        "time/env_steps": totals["steps"],
    }


class TrialRunner:
    """In-process workers and learner for one TrialSpec."""

    def __init__(self, spec: TrialSpec) -> None:
        from safex.algorithms import registry
        from safex.learners.learner import Learner
        from safex.workers.rollout import RolloutWorker

        self.spec = spec
        config = registry.make_config(spec.algo, spec.config)
        config.check_batch(spec.steps_per_epoch)  # fail before any env is built
        hidden, activation = config.hidden_sizes, config.activation
        self.workers = [
            RolloutWorker(spec.env, spec.envs_per_worker, spec.seed, worker_id=i,
                          hidden_sizes=hidden, activation=activation)
            for i in range(spec.num_workers)
        ]
        w0 = self.workers[0]
        self.learner = Learner(spec.algo, w0.obs_dim, w0.act_dim, spec.seed, config=spec.config,
                               batch_size=spec.steps_per_epoch)
        self.totals = {"steps": 0.0, "cost": 0.0}
        self.history: list[dict[str, float]] = []
        self._broadcast()

    @property
    def epoch(self) -> int:
        return self.learner.epoch

    @property
    def done(self) -> bool:
        return self.epoch >= self.spec.epochs

    def _broadcast(self) -> None:
        weights = self.learner.get_weights()
        for worker in self.workers:
            worker.set_weights(weights)

    def run_epoch(self) -> dict[str, float]:
        """Sample one epoch, update, broadcast; returns the epoch's metrics."""
        start = time.perf_counter()
        trajectories = [w.sample(self.spec.steps_per_worker) for w in self.workers]
        sampled = time.perf_counter()
        stats = self.learner.update(trajectories)
        updated = time.perf_counter()
        self._broadcast()
        metrics = epoch_metrics(trajectories, stats, self.totals, sampled - start,
                                updated - sampled)
        metrics["epoch"] = float(stats.epoch)
        self.history.append(metrics)
        return metrics

    def state_dict(self) -> dict[str, Any]:
        return {
            "spec": self.spec.as_dict(),
            "learner": self.learner.state_dict(),
            "workers": [w.get_state() for w in self.workers],
            "totals": dict(self.totals),
            "history": list(self.history),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        check_resumable(state["spec"], self.spec)
        self.learner.load_state_dict(state["learner"])
        for worker, worker_state in zip(self.workers, state["workers"], strict=True):
            worker.set_state(worker_state)
        self.totals = {k: float(v) for k, v in state["totals"].items()}
        self.history = [dict(h) for h in state["history"]]
        self._broadcast()


def format_epoch(metrics: Mapping[str, float], epochs: int) -> str:
    """One progress line in Spinning Up's vocabulary."""
    return (f"Epoch {int(metrics['epoch']) + 1:>4}/{epochs}  "
            f"AverageEpRet {metrics['train/ep_ret']:8.3f}  "
            f"AverageEpCost {metrics['train/ep_cost']:7.2f}  "
            f"CostRate {metrics['train/cost_rate']:.4f}  "
            f"λ {metrics['lagrange/lambda']:.4f}  KL {metrics['policy/kl']:.5f}  "
            f"steps/s {metrics['perf/sps']:6.0f}  TotalEnvSteps {int(metrics['time/env_steps'])}")
