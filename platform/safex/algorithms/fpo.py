"""FPO, fixed-penalty TRPO (thesis §6.7.3): the trust-region step on A_r − ν·A_c.

The chapter-6 baseline that shows why a fixed trade-off is not enough: with ν ∈ {1, 5, 50}
(Fig. 6.4) either the constraint breaks or the return stalls, while CPO adapts. The
TRPO counterpart of `ppo_penalty`; ``cost_shaping`` turns A_c into the advantage of C⁺.
"""

from __future__ import annotations

from safex.algorithms.config import TRPOPenaltyConfig
from safex.algorithms.onpolicy import PenalizedPolicyGradient
from safex.algorithms.penalties import FixedPenalty
from safex.algorithms.policy_steps import TrustRegionPolicyStep
from safex.models.actor_critic import ActorCritic

__all__ = ["TRPOPenalty"]


class TRPOPenalty(PenalizedPolicyGradient):
    """TRPO's natural-gradient step with a KL-checked line search, on A_r − ν·A_c."""

    def __init__(self, config: TRPOPenaltyConfig, models: ActorCritic, seed: int) -> None:
        super().__init__(config, models, seed,
                         policy_step=TrustRegionPolicyStep(models.actor, config),
                         penalty=FixedPenalty(config.penalty_coef))
