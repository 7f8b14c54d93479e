"""The dynamics model P_φ(s′|s, a): a fully factored Gaussian (thesis §3.2.2, §3.7.4).

Two MLPs on [s, a] (a one-hot for Discrete actions), the same hidden sizes and tanh: one
gives the mean μ_φ(s, a), the other log σ_φ(s, a) directly (linear output, unbounded). The
target is s′ itself, not a delta, and nothing is normalised, as in the chapter's code (spec
§4.2). Glorot-uniform weights and zero biases.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

__all__ = ["GaussianDynamics", "mean_kl"]

_LOG_2PI = math.log(2.0 * math.pi)


def _mlp(in_dim: int, out_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    sizes = [in_dim, *hidden, out_dim]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        nn.init.xavier_uniform_(linear.weight)
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class GaussianDynamics(nn.Module):
    """μ_φ(s, a) and log σ_φ(s, a) for every dimension of s′."""

    def __init__(self, obs_dim: int, action_dim: int, discrete: bool,
                 hidden_sizes: Sequence[int] = (64, 64)) -> None:
        super().__init__()
        self.obs_dim, self.action_dim, self.discrete = obs_dim, action_dim, discrete
        self.mean_net = _mlp(obs_dim + action_dim, obs_dim, hidden_sizes)
        self.log_std_net = _mlp(obs_dim + action_dim, obs_dim, hidden_sizes)

    def inputs(self, obs: Tensor, actions: Tensor) -> Tensor:
        if self.discrete:
            actions = nn.functional.one_hot(actions.long().reshape(-1), self.action_dim)
        return torch.cat([obs, actions.to(obs.dtype).reshape(obs.shape[0], -1)], dim=-1)

    def forward(self, obs: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        x = self.inputs(obs, actions)
        return self.mean_net(x), self.log_std_net(x)

    def log_likelihood(self, obs: Tensor, actions: Tensor, next_obs: Tensor) -> Tensor:
        """log P_φ(s′|s, a) per row: −Σ log σ − ½Σ((s′ − μ)/σ)² − (n/2) log 2π."""
        mean, log_std = self(obs, actions)
        z = (next_obs - mean) * torch.exp(-log_std)
        return -log_std.sum(-1) - 0.5 * (z * z).sum(-1) - 0.5 * self.obs_dim * _LOG_2PI

    def weights(self) -> list[Tensor]:
        """The weight matrices (the L2 penalty's parameters; biases are not penalised)."""
        return [m.weight for m in self.modules() if isinstance(m, nn.Linear)]


def mean_kl(old_mean: Tensor, old_log_std: Tensor, mean: Tensor, log_std: Tensor) -> Tensor:
    """Mean over rows of KL(N_old ‖ N_new), summed over dimensions (closed form)."""
    var_ratio = torch.exp(2.0 * (old_log_std - log_std))
    diff = (old_mean - mean) * torch.exp(-log_std)
    per_dim = log_std - old_log_std + 0.5 * (var_ratio + diff * diff - 1.0)
    return per_dim.sum(-1).mean()
