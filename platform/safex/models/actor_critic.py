"""Gaussian actor and separate reward/cost critics (thesis §7.4.2: separate MLPs).

Initialisation: orthogonal weights with gain √2 on hidden layers (ReLU/tanh), 0.01 on the
policy-mean output and 1.0 on value outputs, zero biases. The small policy output makes
the initial policy nearly state-independent around 0, which Andrychowicz et al. 2021
("What matters in on-policy RL?") found to help PPO; orthogonal init is the PPO
baselines convention. Construction draws only from torch's global RNG, in a fixed order
(actor, reward critic, cost critic), so it is deterministic under ``torch.manual_seed``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn
from torch.distributions import Normal

__all__ = ["ActorCritic", "Critic", "GaussianActor", "build_models", "mlp"]

_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
_ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


def mlp(
    in_dim: int,
    out_dim: int,
    hidden_sizes: Sequence[int],
    activation: str,
    out_gain: float,
) -> nn.Sequential:
    """Linear layers with ``activation`` between them, orthogonally initialised."""
    if activation not in _ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {activation!r}")
    sizes = [int(in_dim), *(int(h) for h in hidden_sizes), int(out_dim)]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, gain=out_gain if last else math.sqrt(2.0))
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(_ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """π(a|s) = N(μ_θ(s), diag σ²) with a learned, state-independent log σ (§6.11.2)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int] = (256, 256),
        activation: str = "tanh",
        log_std_init: float = -0.5,
    ) -> None:
        super().__init__()
        self.mean_net = mlp(obs_dim, act_dim, hidden_sizes, activation, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((int(act_dim),), float(log_std_init)))

    def forward(self, obs: Tensor) -> Tensor:
        """The mean action (deterministic policy for evaluation)."""
        return self.mean_net(obs)

    def distribution(self, obs: Tensor) -> Normal:
        return Normal(self.mean_net(obs), self.log_std.exp(), validate_args=False)

    def log_prob(self, obs: Tensor, act: Tensor) -> Tensor:
        """log π(a|s), summed over action dimensions → shape (B,)."""
        return self.distribution(obs).log_prob(act).sum(-1)

    def sample(self, obs: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """(a ~ π(·|s), log π(a|s)) for acting, bit-identical to `distribution(obs)`'s
        `mean + stddev·N(0, 1)` and `log_prob`. Rollouts call this once per env step;
        skipping the `Normal` object saves about a fifth of the inference time at batch 10.
        """
        mean = self.mean_net(obs)
        std = self.log_std.exp()
        action = mean + std * torch.randn(mean.shape, generator=generator)
        # Normal.log_prob's own expression (log of exp(log σ), not log σ), term for term.
        logp = -((action - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI
        return action, logp.sum(-1)


class Critic(nn.Module):
    """State-value function V(s) → shape (B,)."""

    def __init__(
        self, obs_dim: int, hidden_sizes: Sequence[int] = (256, 256), activation: str = "tanh"
    ) -> None:
        super().__init__()
        self.net = mlp(obs_dim, 1, hidden_sizes, activation, out_gain=1.0)

    def forward(self, obs: Tensor) -> Tensor:
        return self.net(obs).squeeze(-1)


class ActorCritic(nn.Module):
    """The three networks an algorithm trains; separate, so no gradient crosstalk and λ
    changes never disturb the critics (§8.5.1 argues for separate V and V_C)."""

    def __init__(self, actor: GaussianActor, reward_critic: Critic, cost_critic: Critic) -> None:
        super().__init__()
        self.actor = actor
        self.reward_critic = reward_critic
        self.cost_critic = cost_critic


@dataclass(frozen=True)
class ModelShape:
    """The architecture fields `build_models` reads, for callers without an algorithm
    config (rollout workers, evaluation): the weights arrive later."""

    hidden_sizes: tuple[int, ...]
    activation: str


def build_models(obs_dim: int, act_dim: int, config: Any) -> ActorCritic:
    """Build from any config with ``hidden_sizes``, ``activation`` (and ``log_std_init``)."""
    hidden = tuple(config.hidden_sizes)
    act = str(config.activation)
    actor = GaussianActor(
        obs_dim, act_dim, hidden, act, float(getattr(config, "log_std_init", -0.5))
    )
    return ActorCritic(actor, Critic(obs_dim, hidden, act), Critic(obs_dim, hidden, act))
