"""PPO-/TRPO-Lagrangian: Algorithm 5 with the gradient (integral) multiplier, eq. 8.12.

Each is the PPO / TRPO policy step composed with a GradientMultiplier; the step ascends
(A_r − λ·A_c)/(1+λ) with λ updated from the batch's J_C just before the step.
"""

from __future__ import annotations

from safex.algorithms.config import PPOLagrangianConfig, TRPOLagrangianConfig
from safex.algorithms.onpolicy import PenalizedPolicyGradient
from safex.algorithms.penalties import MultiplierPenalty
from safex.algorithms.policy_steps import PPOPolicyStep, TrustRegionPolicyStep
from safex.core.multipliers import GradientMultiplier
from safex.models.actor_critic import ActorCritic

__all__ = ["PPOLagrangian", "TRPOLagrangian", "gradient_multiplier"]


def gradient_multiplier(config: PPOLagrangianConfig | TRPOLagrangianConfig) -> GradientMultiplier:
    return GradientMultiplier(
        config.cost_limit, config.lagrangian_lr, config.lambda_init, config.lambda_max
    )


class PPOLagrangian(PenalizedPolicyGradient):
    def __init__(self, config: PPOLagrangianConfig, models: ActorCritic, seed: int) -> None:
        super().__init__(config, models, seed, policy_step=PPOPolicyStep(models.actor, config),
                         penalty=MultiplierPenalty(gradient_multiplier(config)))


class TRPOLagrangian(PenalizedPolicyGradient):
    def __init__(self, config: TRPOLagrangianConfig, models: ActorCritic, seed: int) -> None:
        super().__init__(config, models, seed,
                         policy_step=TrustRegionPolicyStep(models.actor, config),
                         penalty=MultiplierPenalty(gradient_multiplier(config)))
