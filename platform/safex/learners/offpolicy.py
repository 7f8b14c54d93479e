"""`OffPolicyLearner`: the `Learner` contract for algorithms that learn from a replay buffer.

The trial loop and both executors are unchanged; an epoch is one window of env steps:

1. `update_policy(trajectories)`: chunks sorted by (worker, chunk); every row becomes a
   transition (s, a, ρ·r, c, s', done) in the buffer (done = terminated; a truncation
   bootstraps from its final observation); the version is bumped (the loop's epoch count).
   No gradient step happens here, so it is quick: what the workers wait for is only this.
2. `fit()`: round(update_to_data · window) gradient steps once the warm-up has filled the
   buffer, then the multiplier's step; the window's statistics.

With `max_policy_lag: 1` the loop broadcasts between the two calls, so the next window is
sampled while the learner trains: its policy trails the learner by one window. With 0 the
loop runs them back to back before broadcasting (`TrialLoop` reads the field), the
sequential reference. `offpolicy/policy_lag` logs the lag actually seen: fits applied
since the weights a window was sampled with were taken.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from safex.algorithms import registry
from safex.core.checkpoint import to_numpy
from safex.core.replay import ReplayBuffer
from safex.core.types import EnvShape, Trajectory, UpdateStats
from safex.learners.learner import checkpoint_header, mean_episode_cost, resolve_device
from safex.models import ModelSpec, build_models

__all__ = ["OffPolicyLearner"]

_STAT_KEYS = ("loss_pi", "loss_v_r", "loss_v_c", "entropy", "lagrange")


class OffPolicyLearner:
    """Actor, replay buffer and an off-policy algorithm (`algorithms.offpolicy`)."""

    def __init__(self, algo: str, shape: EnvShape, seed: int,
                 config: Mapping[str, Any] | None = None, batch_size: int | None = None,
                 device: str = "cpu") -> None:
        torch.set_num_threads(1)
        self.algo_key = algo
        self.config = registry.make_config(algo, dict(config or {}))
        if batch_size is None:
            raise ValueError("an off-policy learner needs the window (steps_per_epoch) as "
                             "batch_size")
        self.config.check_batch(batch_size)
        if shape.discrete:
            raise ValueError(f"{algo} needs a Box action space; this env's actions are "
                             f"discrete ({shape.action_dim} choices)")
        self.window = int(batch_size)
        self.shape, self.seed = shape, seed
        self.device = resolve_device(device)
        self.model_spec = ModelSpec.from_config(shape, self.config)
        self.replay_bytes = ReplayBuffer.check_fits(self.config.replay_size, shape.obs_dim,
                                                    shape.action_dim)
        torch.manual_seed(seed)
        self.models = build_models(self.model_spec).to(self.device)
        self.actor = self.models.actor
        self.algorithm = registry.algorithm_class(algo)(self.config, self.actor,
                                                        self.model_spec, seed, self.device)
        self.buffer = ReplayBuffer(self.config.replay_size, shape.obs_dim, shape.action_dim)
        self.version = 0
        self.epoch = 0
        self.steps_seen = 0
        self.fits = 0
        self._fits_at_version: dict[int, int] = {}
        self._pending: dict[str, float] | None = None
        self._last_weights: dict[str, Any] | None = None
        self._resume_weights: dict[str, Any] | None = None

    @property
    def learning(self) -> bool:
        """Whether the warm-up is over (gradient steps happen in `fit`)."""
        return self.steps_seen >= self.config.warmup_steps

    # ------------------------------------------------------------------ weights
    def get_weights(self) -> dict[str, Any]:
        """What a worker acts with (the `Learner` format); uniform actions while the steps
        the buffer will hold after the next window are still warm-up.

        After `load_state_dict` the first call returns the weights the checkpointed run had
        broadcast last: with a lag of one window the next window was sampled with those,
        not with the learner's newer actor, and a resume must sample the same."""
        if self._resume_weights is not None:
            weights, self._resume_weights = self._resume_weights, None
            return weights
        with torch.no_grad():
            self.actor.uniform.fill_(0.0 if self.learning else 1.0)
        self._fits_at_version[self.version] = self.fits
        self._last_weights = {
            "model_spec": self.model_spec.as_dict(),
            "actor": {k: v.detach().cpu().numpy().copy()
                      for k, v in self.actor.state_dict().items()},
            "obs_stats": None,
            "rollout": {},
            "version": self.version,
        }
        return self._last_weights

    # ------------------------------------------------------------------ update
    def _add(self, traj: Trajectory) -> None:
        rows = traj.num_steps
        done = traj.terminated
        if self.config.time_limit == "terminal":
            done = done | traj.truncated
        self.buffer.add(traj.obs.reshape(rows, -1), traj.actions.reshape(rows, -1),
                        traj.rewards.reshape(rows) * self.config.reward_scale,
                        traj.costs.reshape(rows), traj.next_obs().reshape(rows, -1),
                        done.reshape(rows).astype(np.float32))

    def update_policy(self, trajectories: Sequence[Trajectory]) -> None:
        """Phase 1: the window's transitions into the buffer (no gradient step)."""
        if not trajectories:
            raise ValueError("update_policy() needs at least one trajectory")
        if self._pending is not None:
            raise RuntimeError("fit() must follow update_policy() before the next update")
        ordered = sorted(trajectories, key=lambda t: t.sort_key)
        for traj in ordered:
            self._add(traj)
        self.steps_seen += sum(t.num_steps for t in ordered)
        sampled_with = {t.policy_version for t in ordered}
        lag = max(self.fits - self._fits_at_version.get(v, self.fits) for v in sampled_with)
        self._fits_at_version = {v: f for v, f in self._fits_at_version.items()
                                 if v > max(sampled_with)}
        self.version += 1
        self._pending = {"mean_ep_cost": mean_episode_cost(ordered), "policy_lag": float(lag)}

    def fit(self) -> UpdateStats:
        """Phase 2: the window's gradient steps (after the warm-up) and the multiplier."""
        if self._pending is None:
            raise RuntimeError("fit() needs a preceding update_policy()")
        pending, self._pending = self._pending, None
        updates = 0
        if self.learning and len(self.buffer) >= self.config.batch_size:
            updates = self.config.updates_per_window(self.window)
            torch.set_num_threads(int(self.config.policy_threads))
            try:
                self.algorithm.train(self.buffer, updates)
            finally:
                torch.set_num_threads(1)
            self.fits += 1
        raw = self.algorithm.end_window(pending["mean_ep_cost"])
        extras = {f"offpolicy/{k}": float(v) for k, v in raw.items() if k not in _STAT_KEYS}
        extras.update({
            "offpolicy/updates": float(updates),
            "offpolicy/total_updates": float(self.algorithm.updates),
            "offpolicy/policy_lag": pending["policy_lag"],
            "offpolicy/buffer_size": float(len(self.buffer)),
            "offpolicy/buffer_mib": self.buffer.nbytes / 2**20,
        })
        stats = UpdateStats(
            epoch=self.epoch,
            loss_pi=float(raw.get("loss_pi", math.nan)),
            loss_v_r=float(raw.get("loss_v_r", math.nan)),
            loss_v_c=float(raw.get("loss_v_c", math.nan)),
            kl=math.nan, entropy=float(raw.get("entropy", math.nan)), clip_frac=math.nan,
            lagrange=float(raw.get("lagrange", 0.0)), explained_var_r=math.nan,
            explained_var_c=math.nan, mean_ep_cost=pending["mean_ep_cost"], extras=extras)
        self.epoch += 1
        return stats

    def update(self, trajectories: Sequence[Trajectory]) -> UpdateStats:
        self.update_policy(trajectories)
        return self.fit()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit for bit, the replay buffer included unless
        `checkpoint_replay` is off."""
        state = {
            **checkpoint_header(self),
            "obs_stats": None,
            "version": self.version, "epoch": self.epoch, "steps_seen": self.steps_seen,
            "fits": self.fits, "fits_at_version": dict(self._fits_at_version),
            "broadcast": self._last_weights,
            "torch_rng": torch.get_rng_state(),
        }
        if self.config.checkpoint_replay:
            state["replay"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state["algo"] != self.algo_key:
            raise ValueError(f"checkpoint is for {state['algo']!r}, not {self.algo_key!r}")
        self.models.load_state_dict(state["models"])
        self.algorithm.load_state_dict(state["algorithm"])
        self.version, self.epoch = int(state["version"]), int(state["epoch"])
        self.steps_seen, self.fits = int(state["steps_seen"]), int(state["fits"])
        self._fits_at_version = {int(k): int(v) for k, v in state["fits_at_version"].items()}
        if "replay" in state:
            self.buffer.load_state_dict(state["replay"])
        broadcast = state.get("broadcast")
        if broadcast is not None and int(broadcast["version"]) == self.version:
            self._resume_weights = to_numpy(dict(broadcast))
            self._last_weights = self._resume_weights
        torch.set_rng_state(state["torch_rng"])

