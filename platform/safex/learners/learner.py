"""`Learner`: owns the models, the observation statistics and the registered algorithm.

One `update` turns the workers' trajectories into a `Batch`: chunks sorted by
(worker_id, chunk_index) so arrival order never matters, observations normalised with the
statistics the workers sampled with, values recomputed with the current critics, GAE for
reward and cost (truncations bootstrap from V(final_obs)), and the mean episodic cost that
drives the multiplier computed here, from these trajectories. Only then are the statistics
updated with the new observations and the version bumped.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from safex.algorithms import registry
from safex.algorithms.base import Batch, NonFiniteLossError
from safex.core.gae import discounted_gae
from safex.core.normalizer import RunningMeanStd
from safex.core.types import Trajectory, UpdateStats
from safex.envs.suite import EPISODE_STEPS
from safex.models import build_models

_STAT_KEYS = ("loss_pi", "loss_v_r", "loss_v_c", "kl", "entropy", "clip_frac", "lagrange")


def explained_variance(pred: np.ndarray, target: np.ndarray) -> float:
    """1 - Var[target - pred] / Var[target]; NaN when the target is constant."""
    var = float(np.var(target))
    return float("nan") if var == 0.0 else 1.0 - float(np.var(target - pred)) / var


def mean_episode_cost(trajectories: Sequence[Trajectory]) -> float:
    """J_C of this batch: mean cost of the episodes that finished in it.

    When no episode finished (a batch shorter than an episode), the batch's cost rate
    times the episode length estimates it, so the multiplier still gets a measurement.
    """
    costs = [ep.cost for traj in trajectories for ep in traj.episodes]
    if costs:
        return float(np.mean(costs))
    steps = sum(t.num_steps for t in trajectories)
    return float(sum(float(t.costs.sum()) for t in trajectories)) / steps * EPISODE_STEPS


class Learner:
    """Applies one registered algorithm to batches of trajectories."""

    def __init__(self, algo: str, obs_dim: int, act_dim: int, seed: int,
                 config: Mapping[str, Any] | None = None, batch_size: int | None = None) -> None:
        torch.set_num_threads(1)
        self.algo_key = algo
        self.config = registry.make_config(algo, dict(config or {}))
        if batch_size is not None:
            self.config.check_batch(batch_size)
        self.obs_dim, self.act_dim, self.seed = obs_dim, act_dim, seed
        torch.manual_seed(seed)
        self.models = build_models(obs_dim, act_dim, self.config)
        self.algorithm = registry.algorithm_class(algo)(self.config, self.models, seed=seed)
        self.obs_stats = RunningMeanStd(obs_dim)
        self.version = 0
        self.epoch = 0

    # ------------------------------------------------------------------ weights
    def get_weights(self) -> dict[str, Any]:
        """Numpy copies of the model parameters plus the observation statistics."""
        return {
            "models": {k: v.detach().cpu().numpy().copy()
                       for k, v in self.models.state_dict().items()},
            "obs_stats": self.obs_stats.state_dict(),
            "version": self.version,
        }

    def _normalize(self, obs: np.ndarray) -> torch.Tensor:
        if not self.config.normalize_obs:
            return torch.as_tensor(obs, dtype=torch.float32)
        return torch.as_tensor(self.obs_stats.normalize(obs.astype(np.float32)))

    # ------------------------------------------------------------------ update
    @torch.no_grad()
    def _advantages(self, traj: Trajectory) -> dict[str, np.ndarray]:
        cfg = self.config
        horizon, n = traj.rewards.shape
        flat_obs = self._normalize(traj.obs.reshape(horizon * n, -1))
        v_r = self.models.reward_critic(flat_obs).numpy().reshape(horizon, n)
        v_c = self.models.cost_critic(flat_obs).numpy().reshape(horizon, n)
        boot_r = np.full((horizon, n), np.nan)
        boot_c = np.full((horizon, n), np.nan)
        last = self._normalize(traj.last_obs)
        boot_r[-1] = self.models.reward_critic(last).numpy()
        boot_c[-1] = self.models.cost_critic(last).numpy()
        if traj.final_index.size:
            final = self._normalize(traj.final_obs)
            rows, cols = np.divmod(traj.final_index, n)
            boot_r[rows, cols] = self.models.reward_critic(final).numpy()
            boot_c[rows, cols] = self.models.cost_critic(final).numpy()
        adv_r, ret_r = discounted_gae(traj.rewards.astype(np.float64), v_r, boot_r,
                                      traj.terminated, traj.truncated, cfg.gamma, cfg.lam)
        adv_c, ret_c = discounted_gae(traj.costs.astype(np.float64), v_c, boot_c,
                                      traj.terminated, traj.truncated, cfg.cost_gamma,
                                      cfg.cost_lam)
        return {"adv_r": adv_r, "adv_c": adv_c, "ret_r": ret_r, "ret_c": ret_c,
                "values_r": v_r, "values_c": v_c}

    def build_batch(self, trajectories: Sequence[Trajectory]) -> Batch:
        """Sorted, normalised, flattened training data of one epoch."""
        ordered = sorted(trajectories, key=lambda t: t.sort_key)
        parts = [self._advantages(t) for t in ordered]

        def cat(values: list[np.ndarray], dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.as_tensor(np.concatenate([v.reshape(-1) for v in values]), dtype=dtype)

        obs = np.concatenate([t.obs.reshape(-1, self.obs_dim) for t in ordered])
        actions = np.concatenate([t.actions.reshape(-1, self.act_dim) for t in ordered])
        return Batch(
            obs=self._normalize(obs),
            actions=torch.as_tensor(actions, dtype=torch.float32),
            logp_old=cat([t.logp for t in ordered]),
            adv_r=cat([p["adv_r"] for p in parts]),
            adv_c=cat([p["adv_c"] for p in parts]),
            ret_r=cat([p["ret_r"] for p in parts]),
            ret_c=cat([p["ret_c"] for p in parts]),
            values_r=cat([p["values_r"] for p in parts]),
            values_c=cat([p["values_c"] for p in parts]),
            mean_ep_cost=mean_episode_cost(ordered),
        )

    def update(self, trajectories: Sequence[Trajectory]) -> UpdateStats:
        """One algorithm update on the given trajectories; returns its stats."""
        if not trajectories:
            raise ValueError("update() needs at least one trajectory")
        batch = self.build_batch(trajectories)
        try:
            raw = self.algorithm.update(batch)
        except NonFiniteLossError as exc:
            exc.stats.setdefault("epoch", float(self.epoch))
            raise
        with torch.no_grad():
            ev_r = explained_variance(batch.values_r.numpy(), batch.ret_r.numpy())
            ev_c = explained_variance(batch.values_c.numpy(), batch.ret_c.numpy())
        for traj in sorted(trajectories, key=lambda t: t.sort_key):
            self.obs_stats.update(traj.obs.reshape(-1, self.obs_dim))
        stats = UpdateStats(
            epoch=self.epoch,
            **{k: float(raw.get(k, math.nan)) for k in _STAT_KEYS},
            explained_var_r=ev_r, explained_var_c=ev_c, mean_ep_cost=batch.mean_ep_cost,
            extras={k: float(v) for k, v in raw.items() if k not in _STAT_KEYS},
        )
        self.version += 1
        self.epoch += 1
        return stats

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically (tensors and plain values only)."""
        return {
            "algo": self.algo_key,
            "config": self.config.model_dump(mode="json"),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "seed": self.seed,
            "models": self.models.state_dict(),
            "algorithm": self.algorithm.state_dict(),
            "obs_stats": {k: (torch.as_tensor(v) if isinstance(v, np.ndarray) else v)
                          for k, v in self.obs_stats.state_dict().items()},
            "version": self.version,
            "epoch": self.epoch,
            "torch_rng": torch.get_rng_state(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state["algo"] != self.algo_key:
            raise ValueError(f"checkpoint is for {state['algo']!r}, not {self.algo_key!r}")
        self.models.load_state_dict(state["models"])
        self.algorithm.load_state_dict(state["algorithm"])
        self.obs_stats.load_state_dict({k: (v.numpy() if isinstance(v, torch.Tensor) else v)
                                        for k, v in state["obs_stats"].items()})
        self.version = int(state["version"])
        self.epoch = int(state["epoch"])
        torch.set_rng_state(state["torch_rng"])

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> Learner:
        learner = cls(state["algo"], int(state["obs_dim"]), int(state["act_dim"]),
                      int(state["seed"]), config=state["config"])
        learner.load_state_dict(state)
        return learner
