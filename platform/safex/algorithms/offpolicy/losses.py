"""The off-policy family's equations as plain tensor functions (tested against hand values).

Notation: r, c reward and cost of a transition, d its done flag (1 only for a termination:
a time-limit truncation keeps d = 0 and bootstraps), γ the discount, Q' a target network.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import Tensor, nn

__all__ = ["lagrangian_actor_loss", "polyak_update", "sac_temperature_loss", "smoothed_action",
           "soft_value", "td_target"]


def td_target(reward: Tensor, done: Tensor, next_value: Tensor, gamma: float) -> Tensor:
    """y = r + γ·(1 − d)·V(s'): no bootstrap past a termination, a full one past a
    truncation (TD3 Algorithm 1, SAC eq. 3 with d)."""
    return reward + gamma * (1.0 - done) * next_value


def smoothed_action(unit_action: Tensor, noise: Tensor, noise_clip: float) -> Tensor:
    """TD3's target policy smoothing (eq. 15): clip(μ'(s') + clip(ε, −c, c), −1, 1), in the
    actor's [-1, 1] units; `noise` is ε ~ N(0, σ²) already drawn."""
    return (unit_action + noise.clamp(-noise_clip, noise_clip)).clamp(-1.0, 1.0)


def soft_value(q_next: Tensor, logp_next: Tensor, alpha: float | Tensor) -> Tensor:
    """SAC's soft state value of s': min_i Q'_i(s', a') − α·log π(a'|s') (eq. 3), with
    `q_next` (n, B) from n target critics (the twin minimum of TD3 §4.2)."""
    return q_next.min(dim=0).values - alpha * logp_next


def sac_temperature_loss(log_alpha: Tensor, logp: Tensor, target_entropy: float) -> Tensor:
    """J(α) of SAC §5 (eq. 18) in log α: −log α·E[log π(a|s) + H̄], the policy's term
    detached, so its gradient −E[log π + H̄] lowers α while the entropy is above H̄."""
    return -(log_alpha * (logp.detach() + target_entropy)).mean()


def lagrangian_actor_loss(reward_loss: Tensor, cost_q: Tensor, lam: float) -> Tensor:
    """(L_r + λ·E[Q_C(s, π(s))]) / (1 + λ): the multiplier's penalty on the actor, scaled
    so the step size stays bounded as λ grows (OmniSafe's off-policy Lagrangians)."""
    return (reward_loss + lam * cost_q.mean()) / (1.0 + lam)


@torch.no_grad()
def polyak_update(target: nn.Module | Iterable[Tensor], source: nn.Module | Iterable[Tensor],
                  tau: float) -> None:
    """θ' ← (1 − τ)·θ' + τ·θ for every parameter (TD3 Algorithm 1; SAC's target update)."""
    tgt = list(target.parameters()) if isinstance(target, nn.Module) else list(target)
    src = list(source.parameters()) if isinstance(source, nn.Module) else list(source)
    if len(tgt) != len(src):
        raise ValueError("target and source networks differ in their parameters")
    torch._foreach_lerp_(tgt, src, tau)
