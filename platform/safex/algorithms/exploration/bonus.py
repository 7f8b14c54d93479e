"""Intrinsic rewards of thesis ch. 3 as an auxiliary model of any on-policy algorithm.

Per epoch (spec §4.1): the batch's steps get r⁺ from the *current* model (the last step of
every episode gets 0), scaled to η₀·r⁺ / max(1, |mean r⁺|) (§3.2.2), and the scaled bonus is
added to the GAE deltas only: advantages see it, the critics' targets stay extrinsic (the
chapter's `use_bonus_in_baseline=False`). Then, in the fit phase, the steps join the replay
memory and the model takes one KL-constrained second-order step on a sample of it (§3.6).

Bonuses (table of spec §4.5):

* ``surprisal``: −log P_φ(s′|s, a) (eq. 3.5);
* ``learning_progress``: log P_φ_t(s′|s, a) − log P_φ_{t−k}(s′|s, a) (eq. 3.8), φ_{t−k} the
  model k updates ago (the thesis's definition; the published code compared one update
  further back), the oldest model kept while fewer than k updates happened;
* ``prediction_error``: ‖s′ − μ_φ(s, a)‖₂ (eq. 3.12, the plain norm as the thesis writes it);
* ``random``: −log P_φ₀(s′|s, a) under the initial model, never trained (§3.3).
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from safex.algorithms.exploration.dynamics import GaussianDynamics
from safex.algorithms.exploration.memory import ReplayMemory
from safex.algorithms.exploration.second_order import second_order_step
from safex.algorithms.exploration.settings import ExplorationConfig
from safex.core.types import EnvShape, Trajectory

__all__ = ["ExplorationBonus", "build_exploration", "scale_bonus"]


def scale_bonus(raw: np.ndarray, eta0: float, nonnegative_mean: bool) -> np.ndarray:
    """η₀·r⁺ / max(1, |mean r⁺|), then (optionally) minus η₀·min(0, m/max(1, |m|))."""
    mean = float(raw.mean()) if raw.size else 0.0
    norm = max(1.0, abs(mean))
    scaled = eta0 * raw / norm
    if nonnegative_mean:
        scaled = scaled - eta0 * min(0.0, mean / norm)
    return scaled


class ExplorationBonus:
    """The dynamics model, its memory and the bonus; an `Auxiliary` of the algorithm."""

    name = "exploration"

    def __init__(self, config: ExplorationConfig, shape: EnvShape, seed: int) -> None:
        self.config = config
        self.shape = shape
        with torch.random.fork_rng(devices=[]):  # the learner's RNG stream stays as it was
            torch.manual_seed(seed + 7_919)
            self.model = GaussianDynamics(shape.obs_dim, shape.action_dim, shape.discrete,
                                          config.hidden_sizes)
        self.past: deque[dict[str, torch.Tensor]] = deque(maxlen=config.k)
        action_shape = () if shape.discrete else (shape.action_dim,)
        self.memory = ReplayMemory(config.memory_steps, shape.obs_dim, action_shape,
                                   np.int64 if shape.discrete else np.float32,
                                   config.memory_max_bytes, config.memory_ram_bytes,
                                   config.memory_dir)
        self.rng = np.random.default_rng(seed + 104_729)
        self.generator = torch.Generator().manual_seed(seed + 1_299_709)
        self._bonus: list[np.ndarray] = []
        self.updates = 0

    # -------------------------------------------------------------- bonus
    @torch.no_grad()
    def raw_bonus(self, chunk: Trajectory) -> np.ndarray:
        """r⁺ of every row of a chunk (T, N); 0 where an episode ended."""
        horizon, n = chunk.rewards.shape
        d = self.shape.obs_dim
        obs = torch.as_tensor(chunk.obs.reshape(-1, d))
        nxt = torch.as_tensor(chunk.next_obs().reshape(-1, d))
        act = torch.as_tensor(chunk.actions.reshape(horizon * n, -1) if not self.shape.discrete
                              else chunk.actions.reshape(-1))
        kind = self.config.bonus
        if kind == "prediction_error":
            mean, _ = self.model(obs, act)
            raw = torch.linalg.vector_norm(nxt - mean, dim=-1)
        elif kind == "learning_progress":
            now = self.model.log_likelihood(obs, act, nxt)
            before = self._model_at(self.past[0]) if self.past else self.model
            raw = now - before.log_likelihood(obs, act, nxt)
        else:  # surprisal; random uses the same model, which it never trains
            raw = -self.model.log_likelihood(obs, act, nxt)
        out = raw.numpy().astype(np.float64).reshape(horizon, n)
        out[chunk.terminated | chunk.truncated] = 0.0
        return out

    def _model_at(self, params: Mapping[str, torch.Tensor]) -> GaussianDynamics:
        old = copy.deepcopy(self.model)
        old.load_state_dict(params)
        return old

    def transform(self, chunks: Sequence[Trajectory], rewards: list[np.ndarray],
                  costs: list[np.ndarray]) -> dict[str, float]:
        """Compute and scale this epoch's bonus (kept for `advantage_bonus`); the rewards
        and costs themselves are left as they are."""
        raw = [self.raw_bonus(chunk) for chunk in chunks]
        flat = np.concatenate([r.reshape(-1) for r in raw])
        scaled = scale_bonus(flat, self.config.eta0, self.config.nonnegative_mean)
        self._bonus, offset = [], 0
        for r in raw:
            self._bonus.append(scaled[offset:offset + r.size].reshape(r.shape))
            offset += r.size
        return {"explore/bonus_raw_mean": float(flat.mean()),
                "explore/bonus_raw_max": float(flat.max()),
                "explore/bonus_scaled_mean": float(scaled.mean()),
                "explore/eta": self.config.eta0 / max(1.0, abs(float(flat.mean())))}

    def advantage_bonus(self, chunks: Sequence[Trajectory]) -> list[np.ndarray]:
        """The scaled bonus per chunk, to add to the GAE deltas of the reward channel."""
        if len(self._bonus) != len(chunks):
            raise RuntimeError("advantage_bonus() before transform() of the same chunks")
        return self._bonus

    # -------------------------------------------------------------- model
    def fit(self, batch: Any) -> dict[str, float]:
        for chunk in batch.chunks:
            self.memory.add_chunk(chunk)
        stats = {"explore/memory_steps": float(self.memory.size)}
        if self.config.bonus == "random":
            return stats
        obs, act, nxt = self.memory.sample(self.config.model_batch, self.rng)
        before = {k: v.detach().clone() for k, v in self.model.state_dict().items()}
        result = second_order_step(
            self.model, torch.as_tensor(obs),
            torch.as_tensor(act), torch.as_tensor(nxt), self.config.kappa, self.config.l2,
            self.config.subsample, self.generator)
        self.past.append(before)
        self.updates += 1
        stats.update({"explore/model_loss": result.loss_after,
                      "explore/model_loss_before": result.loss_before,
                      "explore/model_kl": result.kl,
                      "explore/model_step_fraction": result.step_fraction,
                      "explore/model_updates": float(self.updates)})
        return stats

    # -------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, Any]:
        return copy.deepcopy({
            "model": self.model.state_dict(), "past": list(self.past),
            "memory": self.memory.state_dict(), "rng": self.rng.bit_generator.state,
            "generator": self.generator.get_state(), "updates": self.updates})

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.past = deque((dict(p) for p in state["past"]), maxlen=self.config.k)
        self.memory.load_state_dict(state["memory"])
        self.rng.bit_generator.state = state["rng"]
        self.generator.set_state(state["generator"])
        self.updates = int(state["updates"])


def build_exploration(config: Any, models: Any, seed: int) -> tuple[ExplorationBonus, ...]:
    """The exploration auxiliary an algorithm config asks for (its `exploration` block)."""
    block = getattr(config, "exploration", None)
    if block is None:
        return ()
    if models.spec is None:
        raise ValueError("exploration needs models built by safex.models.build_models")
    return (ExplorationBonus(block, models.spec.shape, seed),)
