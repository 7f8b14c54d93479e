"""TRPO (Schulman et al. 2015), the unconstrained trust-region baseline of §7.4.2."""

from __future__ import annotations

from safex.algorithms.config import TRPOConfig
from safex.algorithms.onpolicy import PenalizedPolicyGradient
from safex.algorithms.penalties import NoPenalty
from safex.algorithms.policy_steps import TrustRegionPolicyStep
from safex.models.actor_critic import ActorCritic

__all__ = ["TRPO"]


class TRPO(PenalizedPolicyGradient):
    """Natural-gradient step to the KL boundary with a backtracking line search."""

    def __init__(self, config: TRPOConfig, models: ActorCritic, seed: int) -> None:
        super().__init__(config, models, seed,
                         policy_step=TrustRegionPolicyStep(models.actor, config),
                         penalty=NoPenalty())
