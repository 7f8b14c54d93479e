"""`Learner`: owns the models, the observation statistics and the registered algorithm.

An epoch is two calls, so the trial loop can send the new policy to the workers between
them and fit while they sample:

1. `update_policy(trajectories)`: chunks sorted by (worker_id, chunk_index) so arrival
   order never matters; the algorithm's reward/cost transform (intrinsic rewards, shaped
   costs); observations normalised with the statistics the workers sampled with; values
   computed once, with the current critics (which the previous `fit` left); GAE for reward
   and cost (truncations bootstrap from V(final_obs)); the mean episodic cost that drives
   the multiplier; the policy step. Then the statistics take in the new observations and
   the version is bumped: `get_weights()` is now the next epoch's policy.
2. `fit()`: critics and auxiliary models on the same batch; returns the epoch's stats.

`update(trajectories)` runs both back to back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from safex.algorithms import registry
from safex.algorithms.base import Batch, NonFiniteLossError, Sequences
from safex.core.gae import discounted_gae
from safex.core.normalizer import RunningMeanStd
from safex.core.types import EnvShape, Trajectory, UpdateStats
from safex.models import ModelSpec, build_models

_STAT_KEYS = ("loss_pi", "loss_v_r", "loss_v_c", "kl", "entropy", "clip_frac", "lagrange")
#: J_C estimated from the cost rate when no episode finished in a batch (Safety Gym's T).
DEFAULT_EPISODE_STEPS = 1000


def explained_variance(pred: np.ndarray, target: np.ndarray) -> float:
    """1 - Var[target - pred] / Var[target]; NaN when the target is constant."""
    var = float(np.var(target))
    return float("nan") if var == 0.0 else 1.0 - float(np.var(target - pred)) / var


def mean_episode_cost(trajectories: Sequence[Trajectory],
                      episode_steps: int = DEFAULT_EPISODE_STEPS) -> float:
    """J_C of this batch: mean cost of the episodes that finished in it.

    When no episode finished (a batch shorter than an episode), the batch's cost rate
    times the episode length estimates it, so the multiplier still gets a measurement.
    """
    costs = [ep.cost for traj in trajectories for ep in traj.episodes]
    if costs:
        return float(np.mean(costs))
    steps = sum(t.num_steps for t in trajectories)
    return float(sum(float(t.costs.sum()) for t in trajectories)) / steps * episode_steps


def resolve_device(device: str) -> torch.device:
    """A torch device for the learner; CUDA that is not there is a clear error."""
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"learner_device {device!r} was requested but CUDA is not "
                           f"available here (torch {torch.__version__}, "
                           f"CUDA build: {torch.version.cuda or 'none'}); use 'cpu'")
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"learner_device must be 'cpu' or 'cuda[:N]', got {device!r}")
    return dev


class Learner:
    """Applies one registered algorithm to batches of trajectories.

    Models and batches live on `device` (CPU by default); weights leave as CPU numpy
    arrays and checkpoints hold CPU tensors, so workers and files never see the device.
    """

    def __init__(self, algo: str, shape: EnvShape, seed: int,
                 config: Mapping[str, Any] | None = None, batch_size: int | None = None,
                 device: str = "cpu") -> None:
        torch.set_num_threads(1)
        self.algo_key = algo
        self.config = registry.make_config(algo, dict(config or {}))
        if batch_size is not None:
            self.config.check_batch(batch_size)
        self.shape, self.seed = shape, seed
        self.device = resolve_device(device)
        self.model_spec = ModelSpec.from_config(shape, self.config)
        torch.manual_seed(seed)
        self.models = build_models(self.model_spec).to(self.device)
        self.algorithm = registry.algorithm_class(algo)(self.config, self.models, seed=seed)
        self.obs_stats = RunningMeanStd(shape.obs_dim)
        self.version = 0
        self.epoch = 0
        self._pending: tuple[Batch, dict[str, float]] | None = None

    # ------------------------------------------------------------------ weights
    def get_weights(self) -> dict[str, Any]:
        """What a rollout worker acts with: spec, actor tensors (CPU numpy), observation
        statistics (None without normalisation), the algorithm's rollout spec, version."""
        rollout = getattr(self.algorithm, "rollout_spec", dict)()
        return {
            "model_spec": self.model_spec.as_dict(),
            "actor": {k: v.detach().cpu().numpy().copy()
                      for k, v in self.models.actor.state_dict().items()},
            "obs_stats": self.obs_stats.state_dict() if self.config.normalize_obs else None,
            "rollout": dict(rollout),
            "version": self.version,
        }

    def _normalize(self, obs: np.ndarray) -> torch.Tensor:
        if self.config.normalize_obs:
            obs = self.obs_stats.normalize(obs.astype(np.float32))
        return torch.as_tensor(obs, dtype=torch.float32).to(self.device)

    def _context(self, traj: Trajectory) -> torch.Tensor | None:
        ctx = traj.policy_data.get("context")
        return None if ctx is None else torch.as_tensor(ctx.reshape(-1)).to(self.device)

    # ------------------------------------------------------------------ batch
    @torch.no_grad()
    def _values(self, obs: torch.Tensor, context: torch.Tensor | None
                ) -> tuple[np.ndarray, np.ndarray]:
        v_r = self.models.reward_critic(obs, context).cpu().numpy()
        v_c = self.models.cost_critic(obs, context).cpu().numpy()
        return v_r, v_c

    @torch.no_grad()
    def _advantages(self, traj: Trajectory, rewards: np.ndarray, costs: np.ndarray
                    ) -> dict[str, np.ndarray]:
        cfg = self.config
        horizon, n = traj.rewards.shape
        context = self._context(traj)
        v_r, v_c = self._values(self._normalize(traj.obs.reshape(horizon * n, -1)), context)
        v_r, v_c = v_r.reshape(horizon, n), v_c.reshape(horizon, n)
        boot_r = np.full((horizon, n), np.nan)
        boot_c = np.full((horizon, n), np.nan)
        last_context = None if context is None else context.reshape(horizon, n)[-1]
        boot_r[-1], boot_c[-1] = self._values(self._normalize(traj.last_obs), last_context)
        terminated, truncated = traj.terminated, traj.truncated
        if cfg.time_limit == "terminal":  # the time limit ends the task: no bootstrap
            terminated, truncated = terminated | truncated, np.zeros_like(truncated)
        else:
            keep, flat = traj.truncation_rows()
            if flat.size:
                rows, cols = np.divmod(flat, n)
                final_context = None if context is None else context[torch.as_tensor(flat)]
                boot_r[rows, cols], boot_c[rows, cols] = self._values(
                    self._normalize(traj.final_obs[keep]), final_context)
        adv_r, ret_r = discounted_gae(rewards, v_r, boot_r, terminated, truncated,
                                      cfg.gamma, cfg.lam)
        adv_c, ret_c = discounted_gae(costs, v_c, boot_c, terminated, truncated,
                                      cfg.cost_gamma, cfg.cost_lam)
        return {"adv_r": adv_r, "adv_c": adv_c, "ret_r": ret_r, "ret_c": ret_c,
                "values_r": v_r, "values_c": v_c}

    def _sequences(self, ordered: Sequence[Trajectory]) -> Sequences | None:
        """Windows of whole chunk columns for a recurrent policy (None for feed-forward)."""
        if not getattr(self.models.actor, "recurrent", False):
            return None
        length = self.config.sequence_length
        blocks, offset = [], 0
        for traj in ordered:
            horizon, n = traj.rewards.shape
            window = length or horizon
            if horizon % window:
                raise ValueError(f"sequence_length {window} does not divide the {horizon} "
                                 "rows per env of a worker chunk")
            grid = offset + np.arange(horizon)[:, None] * n + np.arange(n)[None, :]
            # (horizon, n) -> (window, n * horizon/window): window w of column j is column
            # w * n + j.
            blocks.append(grid.reshape(horizon // window, window, n).transpose(1, 0, 2)
                          .reshape(window, -1))
            offset += horizon * n
        if len({b.shape[0] for b in blocks}) != 1:
            raise ValueError("recurrent batches need chunks of one length")
        names = sorted(k[len("state_"):] for k in ordered[0].policy_data
                       if k.startswith("state_"))
        state = {name: torch.as_tensor(np.concatenate(
            [t.policy_data[f"state_{name}"].reshape(t.num_steps, -1) for t in ordered]))
            .to(self.device) for name in names}
        starts = np.concatenate([t.episode_start.reshape(-1) for t in ordered])
        return Sequences(rows=torch.as_tensor(np.concatenate(blocks, axis=1)).to(self.device),
                         episode_start=torch.as_tensor(starts).to(self.device), state=state)

    def build_batch(self, trajectories: Sequence[Trajectory]) -> tuple[Batch, dict[str, float]]:
        """Sorted, transformed, normalised, flattened training data of one epoch, and the
        statistics of the reward/cost transform."""
        ordered = sorted(trajectories, key=lambda t: t.sort_key)
        rewards = [t.rewards.astype(np.float64) for t in ordered]
        costs = [t.costs.astype(np.float64) for t in ordered]
        transform = getattr(self.algorithm, "transform", None)
        transform_stats = transform(ordered, rewards, costs) if transform else {}
        parts = [self._advantages(t, r, c) for t, r, c in zip(ordered, rewards, costs,
                                                               strict=True)]
        bonus_fn = getattr(self.algorithm, "advantage_bonuses", None)
        bonuses = bonus_fn(ordered) if bonus_fn else None
        if bonuses is not None:  # added to the deltas: A += Σ (γλ)^l b_{t+l} per episode
            for part, traj, bonus in zip(parts, ordered, bonuses, strict=True):
                zeros = np.zeros_like(bonus)
                extra, _ = discounted_gae(bonus, zeros, zeros, traj.terminated,
                                          traj.truncated, self.config.gamma, self.config.lam)
                part["adv_r"] = part["adv_r"] + extra
        device = self.device

        def cat(values: list[np.ndarray], dtype: torch.dtype = torch.float32) -> torch.Tensor:
            flat = np.concatenate([v.reshape(-1) for v in values])
            return torch.as_tensor(flat, dtype=dtype).to(device)

        obs = np.concatenate([t.obs.reshape(-1, self.shape.obs_dim) for t in ordered])
        if self.shape.discrete:
            actions = cat([t.actions for t in ordered], torch.int64)
        else:
            actions = torch.as_tensor(np.concatenate(
                [t.actions.reshape(-1, self.shape.action_dim) for t in ordered]),
                dtype=torch.float32).to(device)
        contexts = [t.policy_data.get("context") for t in ordered]
        batch = Batch(
            obs=self._normalize(obs),
            actions=actions,
            logp_old=cat([t.logp for t in ordered]),
            adv_r=cat([p["adv_r"] for p in parts]),
            adv_c=cat([p["adv_c"] for p in parts]),
            ret_r=cat([p["ret_r"] for p in parts]),
            ret_c=cat([p["ret_c"] for p in parts]),
            values_r=cat([p["values_r"] for p in parts]),
            values_c=cat([p["values_c"] for p in parts]),
            mean_ep_cost=mean_episode_cost(ordered),
            context=None if contexts[0] is None else cat(contexts, torch.int64),
            sequences=self._sequences(ordered),
            chunks=tuple(ordered),
        )
        return batch, transform_stats

    # ------------------------------------------------------------------ update
    def update_policy(self, trajectories: Sequence[Trajectory]) -> None:
        """Phase 1: the policy step; afterwards `get_weights()` is the next policy."""
        if not trajectories:
            raise ValueError("update_policy() needs at least one trajectory")
        if self._pending is not None:
            raise RuntimeError("fit() must follow update_policy() before the next update")
        algorithm = self.algorithm
        phased = hasattr(algorithm, "update_policy")
        torch.set_num_threads(int(getattr(self.config, "policy_threads", 1)))
        try:
            batch, stats = self.build_batch(trajectories)
            raw = algorithm.update_policy(batch) if phased else algorithm.update(batch)
        except NonFiniteLossError as exc:
            exc.stats.setdefault("epoch", float(self.epoch))
            raise
        finally:
            torch.set_num_threads(1)  # fitting shares the machine with sampling
        for traj in batch.chunks:
            self.obs_stats.update(traj.obs.reshape(-1, self.shape.obs_dim))
        self.version += 1
        self._pending = (batch, {**stats, **raw})

    def fit(self) -> UpdateStats:
        """Phase 2: critics and auxiliary models on the batch of `update_policy`."""
        if self._pending is None:
            raise RuntimeError("fit() needs a preceding update_policy()")
        batch, raw = self._pending
        try:
            if hasattr(self.algorithm, "update_policy"):
                raw.update(self.algorithm.fit(batch))
        except NonFiniteLossError as exc:
            exc.stats.setdefault("epoch", float(self.epoch))
            raise
        finally:
            self._pending = None
        ev_r = explained_variance(batch.values_r.cpu().numpy(), batch.ret_r.cpu().numpy())
        ev_c = explained_variance(batch.values_c.cpu().numpy(), batch.ret_c.cpu().numpy())
        stats = UpdateStats(
            epoch=self.epoch,
            **{k: float(raw.get(k, math.nan)) for k in _STAT_KEYS},
            explained_var_r=ev_r, explained_var_c=ev_c, mean_ep_cost=batch.mean_ep_cost,
            extras={k: float(v) for k, v in raw.items() if k not in _STAT_KEYS},
        )
        self.epoch += 1
        return stats

    def update(self, trajectories: Sequence[Trajectory]) -> UpdateStats:
        """Both phases: one algorithm update on the given trajectories."""
        self.update_policy(trajectories)
        return self.fit()

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically (CPU tensors and plain values)."""
        return {
            **checkpoint_header(self),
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
        # Optimizer.load_state_dict moves its state onto the parameters' device itself.
        self.algorithm.load_state_dict(state["algorithm"])
        self.obs_stats.load_state_dict({k: (v.numpy() if isinstance(v, torch.Tensor) else v)
                                        for k, v in state["obs_stats"].items()})
        self.version = int(state["version"])
        self.epoch = int(state["epoch"])
        torch.set_rng_state(state["torch_rng"])


def checkpoint_header(learner: Any) -> dict[str, Any]:
    """What every learner's checkpoint starts with (algorithm, config, spaces, models, the
    algorithm's state), refused between the two phases of an update."""
    if learner._pending is not None:
        raise RuntimeError("state_dict() between update_policy() and fit()")
    return {
        "algo": learner.algo_key,
        "config": learner.config.model_dump(mode="json"),
        "shape": learner.shape.as_dict(),
        "model_spec": learner.model_spec.as_dict(),
        "seed": learner.seed,
        "models": {k: v.detach().cpu() for k, v in learner.models.state_dict().items()},
        "algorithm": to_cpu(learner.algorithm.state_dict()),
    }


def to_cpu(obj: Any) -> Any:
    """Tensors of a nested state moved to the CPU (checkpoints never hold device tensors)."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, Mapping):
        return {k: to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(to_cpu(v) for v in obj)
    return obj
