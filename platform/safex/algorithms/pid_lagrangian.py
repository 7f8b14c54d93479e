"""PID Lagrangian (thesis ch. 8): PPO + PIDMultiplier (Algorithm 6, §8.5.2 smoothing),
with the Table 8.1 cost scaling and optional β∇ reward-scale invariance (§8.7)."""

from __future__ import annotations

from safex.algorithms.config import PIDLagrangianConfig
from safex.algorithms.onpolicy import PenalizedPolicyGradient
from safex.algorithms.penalties import MultiplierPenalty
from safex.algorithms.policy_steps import PPOPolicyStep
from safex.core.multipliers import PIDMultiplier
from safex.models.actor_critic import ActorCritic

__all__ = ["PIDLagrangian"]


class PIDLagrangian(PenalizedPolicyGradient):
    """K_P = K_D = 0 gives the λ sequence of PPO-Lagrangian with lagrangian_lr = K_I."""

    def __init__(self, config: PIDLagrangianConfig, models: ActorCritic, seed: int) -> None:
        multiplier = PIDMultiplier(
            config.cost_limit, config.kp, config.ki, config.kd,
            d_delay=config.d_delay, ema_alpha_p=config.ema_alpha_p,
            ema_alpha_d=config.ema_alpha_d, init=config.lambda_init,
            max_value=config.lambda_max,
        )
        penalty = MultiplierPenalty(multiplier, config.cost_scale, config.use_beta_grad,
                                    config.beta_ema)
        super().__init__(config, models, seed, policy_step=PPOPolicyStep(models.actor, config),
                         penalty=penalty)
