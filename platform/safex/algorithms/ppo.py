"""PPO (Spinning Up variant, §7.4.2) and the fixed-penalty PPO baseline (§6.7.3)."""

from __future__ import annotations

from safex.algorithms.config import PPOConfig, PPOPenaltyConfig
from safex.algorithms.onpolicy import PenalizedPolicyGradient
from safex.algorithms.penalties import FixedPenalty, NoPenalty
from safex.algorithms.policy_steps import PPOPolicyStep
from safex.models.actor_critic import ActorCritic

__all__ = ["PPO", "PPOPenalty"]


class PPO(PenalizedPolicyGradient):
    """Unconstrained PPO-Clip with KL early stopping; the cost is only logged."""

    def __init__(self, config: PPOConfig, models: ActorCritic, seed: int) -> None:
        super().__init__(config, models, seed, policy_step=PPOPolicyStep(models.actor, config),
                         penalty=NoPenalty())


class PPOPenalty(PenalizedPolicyGradient):
    """PPO on A_r − ν·A_c with a fixed ν: how sensitive a hand-picked penalty is (§6.7.3)."""

    def __init__(self, config: PPOPenaltyConfig, models: ActorCritic, seed: int) -> None:
        super().__init__(config, models, seed, policy_step=PPOPolicyStep(models.actor, config),
                         penalty=FixedPenalty(config.penalty_coef))
