"""The single-step second-order update of thesis §3.6, for the dynamics model (3.11).

    max_φ L(φ) = (1/|d|) Σ log P_φ(s′|s, a) − α·½ Σ‖W‖²   s.t.   D̄_KL(P_φ_old ‖ P_φ) ≤ κ

L is linearised (g = ∇L at φ_old) and the KL taken to second order (A = its Hessian at φ_old,
applied by double back-propagation, plus damping 10⁻⁵ I); x = A⁻¹g by conjugate gradient
(10 iterations, A never formed); the full step √(2κ / xᵀAx)·x (3.14); then backtracking
(3.15) by 0.8 from the full step, up to 15 tries, accepting the first step whose loss
decreased and whose KL is ≤ κ, else keeping φ_old. A is estimated on a random `subsample`
fraction of d, g on all of it (spec §4.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from safex.algorithms.exploration.dynamics import GaussianDynamics, mean_kl
from safex.core.trust_region import (
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    flat_grad,
    flat_params,
    set_flat_params,
)

__all__ = ["DAMPING", "SecondOrderResult", "objective", "second_order_step"]

DAMPING = 1e-5
CG_ITERS = 10
BACKTRACKS = 15
DECAY = 0.8


@dataclass(frozen=True)
class SecondOrderResult:
    accepted: bool
    step_fraction: float
    loss_before: float
    loss_after: float
    kl: float


def objective(model: GaussianDynamics, obs: Tensor, actions: Tensor, next_obs: Tensor,
              l2: float) -> Tensor:
    """L(φ): mean log-likelihood minus α·½·Σ W² (weights only)."""
    penalty = 0.5 * sum((w * w).sum() for w in model.weights())
    return model.log_likelihood(obs, actions, next_obs).mean() - l2 * penalty


def second_order_step(model: GaussianDynamics, obs: Tensor, actions: Tensor,
                      next_obs: Tensor, kappa: float, l2: float, subsample: float,
                      generator: torch.Generator) -> SecondOrderResult:
    """One KL-constrained step of `model` on (s, a, s′); returns what happened."""
    params = list(model.parameters())
    theta_old = flat_params(model)
    with torch.no_grad():
        old_mean, old_log_std = model(obs, actions)
    obj = objective(model, obs, actions, next_obs, l2)
    g = flat_grad(obj, params)
    loss_before = -float(obj.detach())
    n = obs.shape[0]
    k = max(1, round(subsample * n))
    rows = torch.randperm(n, generator=generator)[:k] if k < n else torch.arange(n)
    sub_obs, sub_act = obs[rows], actions[rows]
    sub_mean, sub_log_std = old_mean[rows], old_log_std[rows]

    def kl_sub() -> Tensor:
        mean, log_std = model(sub_obs, sub_act)
        return mean_kl(sub_mean, sub_log_std, mean, log_std)

    avp = fisher_vector_product(kl_sub, params, DAMPING)
    x = conjugate_gradient(avp, g, CG_ITERS)
    quad = float(torch.dot(x, avp(x)))
    scale = math.sqrt(2.0 * kappa / quad) if quad > 0 else 1.0
    if not math.isfinite(scale):
        scale = 1.0
    full = scale * x

    def evaluate(frac: float) -> tuple[bool, dict[str, float]]:
        set_flat_params(model, theta_old + frac * full)
        with torch.no_grad():
            loss = -float(objective(model, obs, actions, next_obs, l2))
            mean, log_std = model(obs, actions)
            kl = float(mean_kl(old_mean, old_log_std, mean, log_std))
        ok = math.isfinite(loss) and loss < loss_before and kl <= kappa
        return ok, {"loss": loss, "kl": kl}

    frac, info = backtracking_line_search(evaluate, BACKTRACKS, DECAY)
    if frac is None:
        set_flat_params(model, theta_old)
        return SecondOrderResult(False, 0.0, loss_before, loss_before, 0.0)
    return SecondOrderResult(True, frac, loss_before, float(info["loss"]), float(info["kl"]))
