"""Off-policy actors, whose actions stay inside the env's Box bounds, and Q-networks.

Two policy families, registered as bounded (`ModelSpec.action_low/high` carry the bounds):

* ``squashed_gaussian`` (SAC, Haarnoja et al. 2018): u ~ N(μ(s), σ(s)²), a = tanh(u)
  scaled into [low, high]; log π(a|s) includes the tanh and scale Jacobians;
* ``deterministic`` (DDPG, TD3): a = tanh(μ(s)) scaled into [low, high]; acting adds
  Gaussian exploration noise of ``explore_std`` (a fraction of the half-range), clipped.

What acting needs besides the weights rides in two buffers of the actor's state_dict, so
it reaches rollout workers with every broadcast and never needs a new message:
``explore_std`` (the deterministic family's exploration noise) and ``uniform`` (1 during
the warm-up: actions uniform in the bounds, the replay buffer's first fill).
Evaluation's deterministic action is the squashed mean for both.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from safex.models.networks import mlp
from safex.models.policies import ActResult, Policy, register_policy

if TYPE_CHECKING:
    from safex.models.actor_critic import ModelSpec

__all__ = ["DeterministicActor", "QEnsemble", "SquashedGaussianActor", "squash_log_det"]

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # SAC's reference clamp of log σ(s)
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def squash_log_det(u: Tensor) -> Tensor:
    """log |d tanh(u)/du| = log(1 − tanh(u)²), summed over action dims, in the stable form
    2·(log 2 − u − softplus(−2u)) (no log of a number that rounds to 0)."""
    return (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)


class _BoundedActor(Policy):
    """Actions in [low, high]: `scale`·tanh(·) + `bias`; warm-up and noise in buffers."""

    def __init__(self, spec: ModelSpec) -> None:
        super().__init__()
        low = torch.tensor(spec.action_low or (-1.0,) * spec.action_dim, dtype=torch.float32)
        high = torch.tensor(spec.action_high or (1.0,) * spec.action_dim, dtype=torch.float32)
        self.register_buffer("scale", (high - low) / 2.0)
        self.register_buffer("bias", (high + low) / 2.0)
        self.register_buffer("explore_std", torch.zeros(()))
        self.register_buffer("uniform", torch.zeros(()))
        self.context_encoder = None

    def to_env(self, squashed: Tensor) -> Tensor:
        """[-1, 1] → the env's bounds."""
        return squashed * self.scale + self.bias

    def to_unit(self, action: Tensor) -> Tensor:
        """The env's bounds → [-1, 1] (what the Q-networks read)."""
        return (action - self.bias) / self.scale

    def _uniform(self, n: int, generator: torch.Generator) -> ActResult:
        unit = torch.rand((n, self.scale.shape[0]), generator=generator) * 2.0 - 1.0
        return ActResult(self.to_env(unit), torch.zeros(n), {})


class SquashedGaussianActor(_BoundedActor):
    """SAC's actor: a tanh-squashed Gaussian with state-dependent σ (Haarnoja et al. 2018,
    "Soft Actor-Critic Algorithms and Applications", appendix C, eq. 21)."""

    def __init__(self, spec: ModelSpec) -> None:
        super().__init__(spec)
        self.net = mlp(spec.obs_dim, 2 * spec.action_dim, spec.hidden_sizes, spec.activation,
                       out_gain=0.01)

    def _mean_log_std(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        mean, log_std = self.net(obs).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def forward(self, obs: Tensor, context: Tensor | None = None) -> Tensor:
        """The deterministic action: the squashed mean, in the env's bounds."""
        return self.to_env(torch.tanh(self._mean_log_std(obs)[0]))

    def rsample(self, obs: Tensor, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """(a, log π(a|s)) reparameterised (gradients flow to μ and σ), a in [-1, 1] units:
        the learner's Q-networks and entropy term work in those units. The noise comes
        from the (CPU) `generator` and moves to the model's device."""
        mean, log_std = self._mean_log_std(obs)
        std = log_std.exp()
        u = mean + std * torch.randn(mean.shape, generator=generator).to(mean.device)
        gauss = (-((u - mean) ** 2) / (2 * std**2) - log_std - _LOG_SQRT_2PI).sum(-1)
        return torch.tanh(u), gauss - squash_log_det(u)

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        if deterministic:
            return ActResult(self(obs), torch.zeros(obs.shape[0]), {})
        if bool(self.uniform):
            return self._uniform(obs.shape[0], generator)
        unit, logp = self.rsample(obs, generator)
        # log-density of the env-scale action: minus log|scale| per dimension
        return ActResult(self.to_env(unit), logp - self.scale.log().sum(), {})


class DeterministicActor(_BoundedActor):
    """DDPG's and TD3's actor μ(s) (Lillicrap et al. 2016; Fujimoto et al. 2018)."""

    def __init__(self, spec: ModelSpec) -> None:
        super().__init__(spec)
        self.net = mlp(spec.obs_dim, spec.action_dim, spec.hidden_sizes, spec.activation,
                       out_gain=0.01)

    def unit_action(self, obs: Tensor) -> Tensor:
        """μ(s) in [-1, 1] units."""
        return torch.tanh(self.net(obs))

    def forward(self, obs: Tensor, context: Tensor | None = None) -> Tensor:
        return self.to_env(self.unit_action(obs))

    def act(self, obs: Tensor, generator: torch.Generator, *, context: Tensor | None = None,
            state: dict[str, Tensor] | None = None, deterministic: bool = False) -> ActResult:
        n = obs.shape[0]
        if not deterministic and bool(self.uniform):
            return self._uniform(n, generator)
        unit = self.unit_action(obs)
        if not deterministic:
            noise = torch.randn(unit.shape, generator=generator) * self.explore_std
            unit = (unit + noise).clamp(-1.0, 1.0)
        return ActResult(self.to_env(unit), torch.zeros(n), {})


class QEnsemble(nn.Module):
    """`n` independent Q(s, a) MLPs (twin critics: n = 2) → (n, B); actions in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: tuple[int, ...],
                 activation: str, n: int) -> None:
        super().__init__()
        self.nets = nn.ModuleList(
            mlp(obs_dim + act_dim, 1, hidden_sizes, activation, out_gain=1.0) for _ in range(n))

    def forward(self, obs: Tensor, unit_action: Tensor) -> Tensor:
        x = torch.cat([obs, unit_action], dim=-1)
        return torch.stack([net(x).squeeze(-1) for net in self.nets])


register_policy("squashed_gaussian", SquashedGaussianActor, bounded=True)
register_policy("deterministic", DeterministicActor, bounded=True)
