"""Typed, frozen algorithm configs (pydantic v2); every field documents itself.

The string literal under each field is its documentation (``use_attribute_docstrings``),
so ``safex explain <algo>`` can print field, type, default and why. Defaults follow the
thesis (Safety Gym baselines §7.4.2, CPO §6.11, PID Lagrangian Table 8.1) where it gives
a value, and are otherwise sized so that one update at batch 30,000 with (256, 256)
networks runs in ~10 s on one CPU core (measured numbers are in the field docs).

Advantage conventions (shared by every algorithm, see ``base.normalize_advantages``):
reward advantages are standardised per batch, cost advantages are only centred.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from safex.algorithms.errors import ConfigError

__all__ = [
    "AlgoConfig",
    "CPOConfig",
    "PIDLagrangianConfig",
    "PPOConfig",
    "PPOLagrangianConfig",
    "PPOPenaltyConfig",
    "TRPOConfig",
    "TRPOLagrangianConfig",
]



class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", use_attribute_docstrings=True)


class AlgoConfig(_Frozen):
    """Fields every algorithm shares: discounting, GAE, networks, critics."""

    gamma: float = Field(0.99, ge=0.0, le=1.0)
    """Reward discount γ. 0.99 as in the Safety Gym baselines and Table 8.1."""

    lam: float = Field(0.97, ge=0.0, le=1.0)
    """GAE λ for reward advantages. 0.97 (Table 8.1, Spinning Up default)."""

    cost_gamma: float = Field(0.99, ge=0.0, le=1.0)
    """Cost discount for the cost critic/advantages; same as gamma unless tuned separately."""

    cost_lam: float = Field(0.97, ge=0.0, le=1.0)
    """GAE λ for cost advantages. §6.11.2 found λ_C < 1 important (0.5–0.92 on hard tasks)."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the actor and of each critic (separate nets, §7.4.2)."""

    activation: Literal["tanh", "relu"] = "tanh"
    """Hidden nonlinearity; tanh as in every thesis experiment (§6.11.2, §7.4.2, Table 8.1)."""

    log_std_init: float = -0.5
    """Initial state-independent log-std of the Gaussian policy (σ≈0.61, Spinning Up's)."""

    vf_lr: float = Field(1e-3, gt=0.0)
    """Adam learning rate of both critics (Spinning Up's 1e-3)."""

    vf_epochs: int = Field(10, ge=1)
    """Passes over the batch when fitting critics: 10×10 minibatches = 100 Adam steps,
    close to Spinning Up's 80 full-batch steps at a fraction of the cost."""

    vf_minibatches: int = Field(10, ge=1)
    """Critic minibatches per epoch; must divide the batch (30,000 → 3,000 rows each).
    Measured: both critics, 10 epochs at batch 30,000, ≈4 s on one core."""

    normalize_obs: bool = True
    """Learner normalises observations with running statistics (Table 8.1: True)."""

    max_grad_norm: float | None = Field(None, gt=0.0)
    """Clip the global gradient norm of each Adam step; None (off) as in Spinning Up."""

    policy: str = "mlp"
    """Policy family (`safex.models.POLICY_FAMILIES`): "mlp" is a Gaussian for Box actions
    and a Categorical for Discrete ones; "lstm" is recurrent (state carried through the
    rollout, reset at episode starts)."""

    recurrent_size: int = Field(64, ge=1)
    """LSTM width of the "lstm" family (64, the option-discovery policies of §4.8.2)."""

    sequence_length: int | None = Field(None, ge=1)
    """Recurrent policies learn on windows of this many steps, each started from the state
    the rollout had there; None uses each worker chunk's whole columns. Must divide the
    rows per env of a chunk."""

    num_contexts: int = Field(0, ge=0)
    """Largest number of per-episode contexts the policy and critics are conditioned on
    (0: none). Which of them rollouts draw is the algorithm's choice (its rollout_spec)."""

    context_encoding: Literal["onehot", "embedding"] = "onehot"
    """How the policy sees the context: one-hot, or a learned embedding of context_dim."""

    context_dim: int = Field(32, ge=1)
    """Size of the learned context embedding (32 as in §4.8.2)."""

    def check_batch(self, batch_size: int) -> None:
        """Raise ConfigError unless every ``*_minibatches`` count divides ``batch_size``.

        The learner calls this before any work, so a misconfigured run fails at start-up
        instead of silently dropping a ragged last minibatch.
        """
        if batch_size < 1:
            raise ConfigError(f"batch size must be >= 1, got {batch_size}")
        for name in type(self).model_fields:
            if name.endswith("_minibatches"):
                count = getattr(self, name)
                if batch_size % count:
                    raise ConfigError(
                        f"{type(self).__name__}.{name}={count} does not divide the batch "
                        f"size {batch_size}; pick a divisor of {batch_size}"
                    )


class PPOConfig(AlgoConfig):
    """PPO-Clip with KL early stopping (Spinning Up variant, thesis §7.4.2)."""

    pi_lr: float = Field(3e-4, gt=0.0)
    """Adam learning rate of the policy (Spinning Up's 3e-4)."""

    clip_ratio: float = Field(0.2, gt=0.0)
    """PPO clip range ε on the probability ratio (Schulman et al. 2017's 0.2)."""

    pi_epochs: int = Field(10, ge=1)
    """Maximum passes over the batch; KL early stopping usually ends sooner.
    Measured: 10 epochs at batch 30,000 ≈ 2.5 s on one core."""

    pi_minibatches: int = Field(10, ge=1)
    """Policy minibatches per epoch; must divide the batch (30,000 → 3,000 rows each)."""

    target_kl: float | None = Field(0.01, gt=0.0)
    """Stop the policy epochs once a minibatch's approx KL exceeds 1.5×target_kl
    (Spinning Up's rule); None disables early stopping."""

    entropy_coef: float = Field(0.0, ge=0.0)
    """Entropy bonus weight; 0 as in Spinning Up (exploration comes from σ)."""


class TRPOConfig(AlgoConfig):
    """TRPO: natural gradient by conjugate gradient plus a KL-checked line search."""

    max_kl: float = Field(0.01, gt=0.0)
    """Trust-region size δ on the mean KL; 0.01 as in the CPO experiments (§6.11.2)."""

    cg_iters: int = Field(10, ge=1)
    """Conjugate-gradient iterations for H⁻¹g; ~10 suffices for a step direction."""

    cg_damping: float = Field(0.1, ge=0.0)
    """Damping added to the Fisher-vector product, keeps CG well-posed."""

    backtrack_iters: int = Field(10, ge=1)
    """Line-search tries (fractions 1, c, c², …); no step is taken if all fail."""

    backtrack_coeff: float = Field(0.8, gt=0.0, lt=1.0)
    """Line-search decay c of the step fraction."""

    fvp_fraction: float = Field(0.2, gt=0.0, le=1.0)
    """Fraction of the batch (a random subset drawn each update) used for Fisher-vector
    products. 0.2 as OpenAI Baselines' TRPO (every 5th sample): 10 CG iterations at batch
    30,000 drop from ≈7 s to ≈1.4 s on one core, and H only shapes the step direction."""


class _LagrangeFields(_Frozen):
    cost_limit: float = Field(25.0, ge=0.0)
    """Cost limit d on the mean undiscounted episodic cost; 25 as in Safety Gym (§7.4.2)."""

    lagrangian_lr: float = Field(0.01, gt=0.0)
    """Multiplier step K_I of eq. 8.12. 0.01: the 'aggressive' rate that worked better
    in the PDO comparison (§6.11.3) and the Lagrangian baseline of Fig. 8.3."""

    lambda_init: float = Field(0.0, ge=0.0)
    """Initial λ; 0 as in chapter 8 ('here we left λ₀ = 0')."""

    lambda_max: float | None = Field(None, gt=0.0)
    """Optional upper bound on λ; None leaves it unbounded (eq. 8.12 projects on λ ≥ 0)."""


class PPOLagrangianConfig(PPOConfig, _LagrangeFields):
    """PPO with a gradient-ascent Lagrange multiplier (Algorithm 5 with eq. 8.12)."""


class TRPOLagrangianConfig(TRPOConfig, _LagrangeFields):
    """TRPO with a gradient-ascent Lagrange multiplier (Algorithm 5 with eq. 8.12)."""


class PIDLagrangianConfig(PPOConfig):
    """PPO with a PID-controlled multiplier (Algorithm 6, §8.5.2 smoothing, §8.7 β∇)."""

    cost_limit: float = Field(25.0, ge=0.0)
    """Cost limit d on the mean undiscounted episodic cost; 25 as in Safety Gym (§7.4.2)."""

    kp: float = Field(0.25, ge=0.0)
    """Proportional gain K_P; 0.25, the PI setting of Fig. 8.4 that damps overshoot. With
    the 0.95 EMA below, K_P·P acts like a leaky second integral (gain K_P·0.05 = 0.0125 per
    iteration, forgetting over ~20): it answers a sustained violation about twice as fast as
    K_I alone and lets go once the cost settles."""

    ki: float = Field(0.01, ge=0.0)
    """Integral gain K_I; 0.01, ppo_lagrangian's rate, so the default PID is that method
    plus proportional damping (the thesis's comparison). Fig. 8.6 sweeps 1e-3 to 1e-1."""

    kd: float = Field(0.0, ge=0.0)
    """Derivative gain K_D; 0 (PI control, the thesis's main recommendation)."""

    d_delay: int = Field(15, ge=1)
    """Delay n of the derivative difference S_k − S_{k−n} (Table 8.1: 15)."""

    ema_alpha_p: float = Field(0.95, ge=0.0, lt=1.0)
    """EMA coefficient smoothing the proportional error (Table 8.1: 0.95). An epoch's J_C
    is the mean of ~30 episodes and jitters by ±10-20; lightly smoothed (0.5), K_P passes
    that jitter to λ, which then dips to 0 whenever one epoch comes in low, and the policy
    drifts back into hazards. On PointGoal1 (1M steps, 2 seeds, d = 25) the overshoot sum
    Σ(J_C − d)+ was 314 with 0.5 and 252 with 0.95 (`benchmarks/learning_pointgoal1.py`)."""

    ema_alpha_d: float = Field(0.9, ge=0.0, lt=1.0)
    """EMA coefficient smoothing J_C for the derivative (Table 8.1: 0.9)."""

    cost_scale: float = Field(1.0, gt=0.0)
    """Multiplies the cost term of the policy objective, not J_C. 1 keeps λ on the same
    scale as ppo_lagrangian's; Table 8.1 used 1/10 (set 0.1 to reproduce it)."""

    use_beta_grad: bool = False
    """Scale the cost objective by β∇ = ‖∇L‖/‖∇L_C‖ (§8.7); off, as Table 8.1's β̂ = 1."""

    beta_ema: float = Field(0.9, ge=0.0, lt=1.0)
    """EMA coefficient smoothing β∇ across updates (Table 8.1: 0.9); 0 uses the raw ratio."""

    lambda_init: float = Field(0.0, ge=0.0)
    """Initial λ (seeds the integral); 0 as in chapter 8."""

    lambda_max: float | None = Field(None, gt=0.0)
    """Optional upper bound on λ (also the anti-windup bound of the integral)."""


class CPOConfig(TRPOConfig):
    """Constrained Policy Optimization (chapter 6, analytic single-constraint dual)."""

    cost_limit: float = Field(25.0, ge=0.0)
    """Cost limit d on the mean undiscounted episodic cost; 25 as in Safety Gym (§7.4.2)."""

    episode_length: int = Field(1000, ge=1)
    """T_ep used to put c = J_C − d in per-step units, c/T_ep, matching b (the gradient
    of a per-step mean surrogate); 1000 is the Safety Gym episode length (§7.4.2)."""


class PPOPenaltyConfig(PPOConfig):
    """PPO on the fixed-penalty objective A_r − ν·A_c (the §6.7.3 baseline)."""

    penalty_coef: float = Field(1.0, ge=0.0)
    """Fixed penalty ν; §6.7.3 tried {1, 5, 50} and found results very sensitive to it."""
