"""Failure-prediction cost shaping (thesis §6.5.3, eq. 6.15), as an `Auxiliary`.

C⁺_t = C_t + α·P_φ(s_t), where P_φ(s) estimates the probability of entering an unsafe
state within the next T steps. Using C⁺ in place of C makes the constraint conservative
(an upper bound on the true cost when P_φ is right), so CPO keeps a margin and violates
less during training (Fig. 6.3). Per epoch, in the CPO code's order:

1. `transform` (before GAE): the bonus of this batch from the predictor as fitted so far
   (zero until it was fitted ``warmup_fits`` times), added to the costs in place. It also
   records how much the bonus adds to the mean episodic cost, ``ep_cost_offset`` =
   mean(α·P)·(mean episode length): over whole episodes mean_ep Σ_t C⁺ = J_C + that.
   The algorithms add it to the batch's J_C (`AlgorithmBase.constraint_batch`).
2. `fit` (fit phase): labels from this batch's chunks, then ``sgd_steps`` full-batch
   Adam steps on the MSE between P_φ and the labels.

Labels respect episode boundaries and chunk ends: y_t = 1 if a cost occurs at steps
t … t+T−1 of t's episode. When the window runs past the end of a chunk whose episode goes
on in the next one and no cost was seen, the label is unknown (the CPO code sampled whole
paths, where it could not happen) and the row is left out of the fit.

Choice (unconfirmed in the thesis, spec §7 item 2): the cost critic is fit to the shaped
cost-to-go, since GAE sees C⁺; the CPO code fit it to the true cost's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from safex.algorithms.base import NonFiniteLossError
from safex.core.types import Trajectory

__all__ = ["FailurePredictorShaping", "failure_labels"]

#: Episode length assumed when no episode finished in a batch (the learner's J_C fallback).
FALLBACK_EPISODE_STEPS = 1000
_ACTIVATIONS: dict[str, type[nn.Module]] = {"sigmoid": nn.Sigmoid, "tanh": nn.Tanh,
                                             "relu": nn.ReLU}


def failure_labels(costs: np.ndarray, done: np.ndarray, horizon: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(labels, known), both (T, N), for a time-major chunk.

    ``done[t]`` marks rows after which the episode ended (terminated or truncated).
    labels[t] = 1 when some cost > 0 lies in rows t … t+horizon−1 of t's episode; known[t]
    is False where that window reaches past the chunk's last row into an episode that
    continues beyond it, with no cost before.
    """
    steps, n = costs.shape
    # until[t]: rows from t to the next costly row of t's episode (0 if t itself), inf if
    # none in the chunk; left[t]: rows of t's episode from t to the chunk end, inf if the
    # episode ends inside the chunk (the window is then fully observed).
    until = np.full((steps + 1, n), np.inf)
    left = np.full((steps + 1, n), np.inf)
    left[steps] = 0.0
    for t in range(steps - 1, -1, -1):
        nxt_until = np.where(done[t], np.inf, until[t + 1] + 1.0)
        until[t] = np.where(costs[t] > 0.0, 0.0, nxt_until)
        left[t] = np.where(done[t], np.inf, left[t + 1] + 1.0)
    until, left = until[:steps], left[:steps]
    labels = (until < horizon).astype(np.float64)
    known = (labels > 0.0) | (left >= horizon)
    return labels, known


class FailurePredictorShaping:
    """The `Auxiliary` behind ``cost_shaping``: predictor P_φ, its Adam state, the shaping."""

    name = "cost_shaping"

    def __init__(self, config: Any, obs_dim: int, seed: int) -> None:
        self.config = config
        generator = torch.Generator().manual_seed(int(seed) + 104729)
        sizes = [int(obs_dim), *(int(h) for h in config.hidden_sizes), 1]
        layers: list[nn.Module] = []
        # nn.Linear draws its default init from the global RNG, which the learner
        # checkpoints: build under a forked RNG and initialise from our own generator
        # (Glorot-uniform weights, zero biases, as the CPO code's lasagne layers).
        with torch.random.fork_rng(devices=[]):
            for i in range(len(sizes) - 1):
                linear = nn.Linear(sizes[i], sizes[i + 1])
                nn.init.xavier_uniform_(linear.weight, generator=generator)
                nn.init.zeros_(linear.bias)
                layers.append(linear)
                layers.append(_ACTIVATIONS[config.activation]() if i < len(sizes) - 2
                              else nn.Sigmoid())
        self.net = nn.Sequential(*layers)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=float(config.lr))
        self.fits = 0
        self.ep_cost_offset = 0.0

    @property
    def active(self) -> bool:
        return self.fits >= int(self.config.warmup_fits)

    @torch.no_grad()
    def predict(self, obs: np.ndarray) -> np.ndarray:
        """P_φ(s) for raw observations (..., D) → (...) float64."""
        flat = torch.as_tensor(obs.reshape(-1, obs.shape[-1]), dtype=torch.float32)
        return self.net(flat).squeeze(-1).double().numpy().reshape(obs.shape[:-1])

    # ------------------------------------------------------------------ Auxiliary
    def transform(self, chunks: Sequence[Trajectory], rewards: list[np.ndarray],
                  costs: list[np.ndarray]) -> dict[str, float]:
        alpha = float(self.config.alpha)
        bonus_sum, steps = 0.0, 0
        if self.active:
            for traj, cost in zip(chunks, costs, strict=True):
                bonus = alpha * self.predict(traj.obs)
                cost += bonus
                bonus_sum += float(bonus.sum())
                steps += bonus.size
        lengths = [ep.length for traj in chunks for ep in traj.episodes]
        episode_steps = float(np.mean(lengths)) if lengths else float(FALLBACK_EPISODE_STEPS)
        mean_bonus = bonus_sum / steps if steps else 0.0
        self.ep_cost_offset = mean_bonus * episode_steps
        true_cost = [ep.cost for traj in chunks for ep in traj.episodes]
        j_c = float(np.mean(true_cost)) if true_cost else math.nan
        return {"shaping/active": float(self.active), "shaping/bonus_mean": mean_bonus,
                "shaping/ep_cost_offset": self.ep_cost_offset, "shaping/ep_cost_true": j_c,
                "shaping/ep_cost_shaped": j_c + self.ep_cost_offset}

    def fit(self, batch: Any) -> dict[str, float]:
        cfg = self.config
        obs, labels = self.training_data(batch.chunks)
        x = torch.as_tensor(obs, dtype=torch.float32)
        y = torch.as_tensor(labels, dtype=torch.float32)
        losses: list[float] = []
        for _ in range(int(cfg.sgd_steps)):
            loss = (self.net(x).squeeze(-1) - y).pow(2).mean()
            value = float(loss.detach())
            if not math.isfinite(value):
                raise NonFiniteLossError("non-finite shaping/loss in the failure predictor",
                                         {"shaping/loss": value})
            if losses and abs(losses[-1] - value) < 1e-6:
                break  # the CPO optimiser's tolerance
            losses.append(value)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
        self.fits += 1
        with torch.no_grad():
            final = float((self.net(x).squeeze(-1) - y).pow(2).mean())
        return {"shaping/loss": final, "shaping/label_rate": float(labels.mean()),
                "shaping/fit_steps": float(len(losses)), "shaping/fits": float(self.fits),
                "shaping/rows": float(len(labels))}

    def training_data(self, chunks: Sequence[Trajectory]) -> tuple[np.ndarray, np.ndarray]:
        """Raw observations and labels of the rows whose label is known."""
        xs, ys = [], []
        for traj in chunks:
            labels, known = failure_labels(traj.costs, traj.terminated | traj.truncated,
                                           int(self.config.horizon))
            xs.append(traj.obs[known])
            ys.append(labels[known])
        return np.concatenate(xs), np.concatenate(ys)

    def state_dict(self) -> dict[str, Any]:
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                "fits": self.fits}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.fits = int(state["fits"])


def build_shaping(config: Any, models: Any, seed: int) -> tuple[FailurePredictorShaping, ...]:
    """The auxiliaries an algorithm config asks for: () unless ``cost_shaping`` is set."""
    shaping = getattr(config, "cost_shaping", None)
    if shaping is None:
        return ()
    spec = getattr(models, "spec", None)
    if spec is None:
        raise ValueError("cost_shaping needs models built from a ModelSpec (for obs_dim)")
    return (FailurePredictorShaping(shaping, spec.obs_dim, seed),)
