"""A new algorithm family added from outside safex, touching no loop code.

What a user writes: a typed config, an algorithm class (here vanilla policy gradient with
Adam, the update the option-discovery chapter uses), optionally an auxiliary learned model
that rewrites rewards before GAE, and optionally a policy family (here a GRU). They are
registered by name (`register`); the trial loop, workers, learner and checkpoints are
safex's own. Used by tests/integration/test_algorithm_families.py.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from pydantic import Field
from torch import Tensor, nn
from torch.distributions import Categorical, Distribution

from safex.algorithms import register
from safex.algorithms.base import AlgorithmBase, Batch, CriticFitter, normalize_advantages
from safex.algorithms.config import AlgoConfig
from safex.core.types import Trajectory
from safex.models import ActorCritic, Policy, PolicyInputs, register_policy
from safex.models.networks import mlp
from safex.models.policies import ActResult


class VPGConfig(AlgoConfig):
    """Vanilla policy gradient: one Adam step per epoch on E[log π(a|s)·Â]."""

    pi_lr: float = Field(0.01, gt=0.0)
    """Adam step size of the policy."""

    pi_steps: int = Field(1, ge=1)
    """Full-batch Adam steps per epoch."""

    bonus_scale: float = Field(0.0, ge=0.0)
    """Weight of the auxiliary model's surprise bonus (0: the model only learns)."""

    active_contexts: int | None = Field(None, ge=1)
    """How many of the policy's num_contexts rollouts draw from (None: all), as a
    curriculum would set it."""


class RewardPredictor:
    """An auxiliary model: predicts r from (s, a); its error is a bonus, as surprise is."""

    name = "reward_model"

    def __init__(self, obs_dim: int, scale: float, seed: int) -> None:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.net = mlp(obs_dim + 1, 1, (16,), "tanh", out_gain=1.0)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=1e-2)
        self.scale = scale
        self.fits = 0

    def _predict(self, obs: np.ndarray, actions: np.ndarray) -> Tensor:
        x = np.concatenate([obs.reshape(-1, obs.shape[-1]),
                            actions.reshape(-1, 1).astype(np.float32)], axis=1)
        return self.net(torch.as_tensor(x)).squeeze(-1)

    def transform(self, chunks: Sequence[Trajectory], rewards: list[np.ndarray],
                  costs: list[np.ndarray]) -> dict[str, float]:
        errors = []
        with torch.no_grad():
            for chunk, r in zip(chunks, rewards, strict=True):
                error = (self._predict(chunk.obs, chunk.actions).numpy().reshape(r.shape)
                         - chunk.rewards)
                r += self.scale * np.abs(error)
                errors.append(np.abs(error).mean())
        return {"aux/reward_model_error": float(np.mean(errors))}

    def fit(self, batch: Batch) -> dict[str, float]:
        chunks = batch.chunks
        obs = np.concatenate([c.obs.reshape(-1, c.obs.shape[-1]) for c in chunks])
        act = np.concatenate([c.actions.reshape(-1) for c in chunks])
        target = torch.as_tensor(np.concatenate([c.rewards.reshape(-1) for c in chunks]))
        loss = (self._predict(obs, act) - target).pow(2).mean()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.fits += 1
        return {"aux/reward_model_loss": float(loss.detach()),
                "aux/reward_model_fits": float(self.fits)}

    def state_dict(self) -> dict[str, Any]:
        return copy.deepcopy({"net": self.net.state_dict(),
                              "optimizer": self.optimizer.state_dict(), "fits": self.fits})

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.fits = int(state["fits"])


class VPG(AlgorithmBase):
    """REINFORCE with GAE advantages and a learned baseline; cost ignored."""

    def __init__(self, config: VPGConfig, models: ActorCritic, seed: int) -> None:
        self.config = config
        self.models = models
        self.optimizer = torch.optim.Adam(models.actor.parameters(), lr=config.pi_lr)
        self.critics = CriticFitter(models, config)
        self.generator = torch.Generator().manual_seed(seed)
        assert models.spec is not None
        self.auxiliaries = (RewardPredictor(models.spec.obs_dim, config.bonus_scale, seed),)

    def rollout_spec(self) -> dict[str, Any]:
        active = self.config.active_contexts
        return {} if active is None else {"num_contexts": active}

    def update_policy(self, batch: Batch) -> dict[str, float]:
        adv, _ = normalize_advantages(batch)
        inputs, rows = batch.policy_inputs()
        actions, adv = batch.take(batch.actions, rows), batch.take(adv, rows)
        for _ in range(self.config.pi_steps):
            dist = self.models.actor.distribution(inputs)
            loss = -(dist.log_prob(actions) * adv).mean()
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        with torch.no_grad():
            dist = self.models.actor.distribution(inputs)
            kl = float((batch.take(batch.logp_old, rows) - dist.log_prob(actions)).mean())
            entropy = float(dist.entropy().mean())
        return {"loss_pi": float(loss.detach()), "kl": kl, "entropy": entropy, "clip_frac": 0.0,
                "lagrange": 0.0}

    def fit(self, batch: Batch) -> dict[str, float]:
        stats = self.critics.fit(batch, self.generator)
        stats.update(self.fit_auxiliaries(batch))
        return stats

    def state_dict(self) -> dict[str, Any]:
        return copy.deepcopy({"optimizer": self.optimizer.state_dict(),
                              "critics": self.critics.state_dict(),
                              "generator": self.generator.get_state(),
                              "auxiliaries": self.auxiliary_state()})

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self.critics.load_state_dict(state["critics"])
        self.generator.set_state(state["generator"])
        self.load_auxiliary_state(state["auxiliaries"])


class GRUCategorical(Policy):
    """A recurrent policy family of our own: GRU cell → linear logits (Discrete actions)."""

    recurrent = True

    def __init__(self, obs_dim: int, n: int, size: int) -> None:
        super().__init__()
        self.cell = nn.GRUCell(obs_dim, size)
        self.logits = nn.Linear(size, n)
        self.size = size

    def initial_state(self, n: int) -> dict[str, Tensor]:
        return {"h": torch.zeros(n, self.size)}

    def distribution(self, inputs: PolicyInputs | Tensor) -> Distribution:
        assert isinstance(inputs, PolicyInputs) and inputs.state is not None
        assert inputs.episode_start is not None
        h, outs = inputs.state["h"], []
        for t in range(inputs.obs.shape[0]):
            h = h * (~inputs.episode_start[t]).float().unsqueeze(-1)
            h = self.cell(inputs.obs[t], h)
            outs.append(h)
        return Categorical(logits=self.logits(torch.stack(outs).reshape(-1, self.size)))

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        h = self.cell(obs, (state or self.initial_state(obs.shape[0]))["h"])
        dist = Categorical(logits=self.logits(h))
        action = (dist.probs.argmax(-1) if deterministic
                  else torch.multinomial(dist.probs, 1, generator=generator).squeeze(-1))
        return ActResult(action, dist.log_prob(action), {"h": h})


def unregister_example() -> None:
    """Leave the registries as they were (other tests list the built-ins)."""
    from safex.algorithms.registry import unregister
    from safex.models import POLICY_FAMILIES

    unregister("example_vpg")
    POLICY_FAMILIES.pop("example_gru")


def register_example() -> None:
    """Idempotent: tests in one process may call it more than once."""
    from safex.algorithms import available
    from safex.models import POLICY_FAMILIES

    if "example_vpg" not in available():
        register("example_vpg", config=f"{__name__}:VPGConfig", algorithm=f"{__name__}:VPG",
                 summary="Vanilla policy gradient (tests' example of a new family).")
    if "example_gru" not in POLICY_FAMILIES:
        register_policy("example_gru",
                        lambda spec: GRUCategorical(spec.obs_dim, spec.action_dim,
                                                    spec.recurrent_size))
