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

from pydantic import BaseModel, ConfigDict, Field, model_validator

from safex.algorithms.errors import ConfigError
from safex.algorithms.exploration.settings import ExplorationConfig

__all__ = [
    "AlgoConfig",
    "CPOConfig",
    "CostShapingConfig",
    "PIDGainFields",
    "PIDLagrangianConfig",
    "PPOConfig",
    "PPOLagrangianConfig",
    "PPOPenaltyConfig",
    "TRPOConfig",
    "TRPOLagrangianConfig",
    "TRPOPenaltyConfig",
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

    time_limit: Literal["bootstrap", "terminal"] = "bootstrap"
    """How an episode cut by the env's time limit ends for GAE and the critics' targets.
    "bootstrap" values the state it stopped in, V(s_T): the episode could have gone on.
    "terminal" gives that state value 0, as rllab and safety-starter-agents did: the
    finite-horizon return, which is what the CPO tasks' J_C and d count (with γ_C = 1 a
    bootstrapped cost critic chases an unbounded target on a 15-step task)."""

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

    reward_scale: float = Field(1.0, gt=0.0)
    """ρ: the env's rewards are multiplied by ρ before the algorithm sees them (its
    transforms, GAE, the reward critic's targets), as for an env whose reward is ρ·r
    (thesis §8.7/§8.11). train/ep_ret stays the env's own return (leaderboards, reference
    scores and evaluation compare across ρ); reward/ep_ret_scaled is ρ·J_r, logged when
    ρ ≠ 1. Reward advantages are standardised in the policy step, so ρ alone changes
    little there; see pid_lagrangian's reward_advantage for the thesis's setting."""

    max_grad_norm: float | None = Field(None, gt=0.0)
    """Clip the global gradient norm of each Adam step; None (off) as in Spinning Up."""

    policy: str = "mlp"
    """Policy family (`safex.models.POLICY_FAMILIES`): "mlp" is a Gaussian for Box actions
    and a Categorical for Discrete ones; "lstm" is recurrent (state carried through the
    rollout, reset at episode starts)."""

    recurrent_size: int = Field(64, ge=1)
    """LSTM width of the "lstm" family (64, the option-discovery policies of §4.8.2)."""

    encoder: str = "auto"
    """What the policy and critics put before their MLPs (`safex.models.ENCODERS`): "cnn"
    runs conv layers on the camera image of a vision env (`PointGoal1Vision`) and feeds
    their features with the other sensors to the MLP; "none" feeds the flat observation;
    "auto" is "cnn" for observations with an image and "none" otherwise."""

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

    exploration: ExplorationConfig | None = None
    """Surprise-based intrinsic reward (thesis ch. 3), e.g. ``{bonus: surprisal, eta0:
    0.001}``: a dynamics model learned beside the policy adds η·r⁺ to the advantages. None
    (off) by default; see `safex.algorithms.exploration`."""

    policy_threads: int = Field(1, ge=1)
    """Torch threads for building the batch and the policy step. The workers wait for the
    new policy meanwhile, so the trial's whole CPU share is free then: on a 2-core laptop 2
    shortens the part of each epoch that sampling cannot overlap (PPO's step 1.6 → 1.0 s at
    batch 30,000). The fit phase, overlapped with sampling, always uses one. Float reductions
    split across threads round differently, so results depend on this value (it is part
    of the config, and a resume must keep it); 1 reproduces single-threaded runs exactly."""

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


class CostShapingConfig(_Frozen):
    """Failure-prediction cost shaping (§6.5.3, eq. 6.15): C⁺ = C + α·P_φ(s → U).

    P_φ predicts whether the agent enters an unsafe state (cost > 0) within the next
    ``horizon`` steps of its episode; it is an MLP on the raw observation with a sigmoid
    output, fit each epoch by full-batch Adam on the MSE to those labels (the CPO code's
    loss). The shaped cost replaces C for the algorithm: in the cost advantages, the cost
    critic's targets and J_C (the constraint / multiplier input). Defaults are
    Point-Circle's (§6.11.2 table: T 5, 25 steps, α 1); Ant- and Humanoid-Circle use
    T 20, 25 steps, α 1, Ant-Gather T 20, 10 steps, α 0.01 (`safex.envs.cpo.CPO_TASKS`).
    """

    horizon: int = Field(5, ge=1)
    """T: a step is labelled unsafe when a cost occurs at it or at one of the next T − 1
    steps of the same episode (the CPO code's window, current step included)."""

    sgd_steps: int = Field(25, ge=1)
    """Full-batch Adam steps per epoch (§6.11.2: 25; Ant-Gather 10); stops early when the
    loss changes by less than 1e-6, as the CPO code's optimiser does."""

    hidden_sizes: tuple[int, ...] = (32,)
    """Predictor hidden layers: one of 32 (§6.11.2)."""

    activation: Literal["sigmoid", "tanh", "relu"] = "sigmoid"
    """Hidden nonlinearity; sigmoid is the CPO code's default (the thesis names only the
    sigmoid output unit, so which one its runs used is unconfirmed)."""

    alpha: float = Field(1.0, ge=0.0)
    """α of C⁺ = C + α·P_φ (§6.11.2: 1; Ant-Gather 0.01)."""

    lr: float = Field(1e-3, gt=0.0)
    """Adam learning rate (the CPO code's 1e-3); the Adam state persists across epochs."""

    warmup_fits: int = Field(2, ge=0)
    """The bonus is 0 until the predictor has been fit this many times (CPO code: zero on
    iterations 0 and 1, active from iteration 2)."""


class _ShapingFields(_Frozen):
    cost_shaping: CostShapingConfig | None = None
    """Failure-prediction cost shaping (§6.5.3), e.g. ``{horizon: 5, sgd_steps: 25,
    alpha: 1}`` (fields: horizon 5, sgd_steps 25, hidden_sizes (32,), activation sigmoid,
    alpha 1, lr 1e-3, warmup_fits 2; see CostShapingConfig); None (default) trains on the
    true cost. Stats are logged as shaping/*."""


class _PenaltyAdvantageField(_Frozen):
    penalty_advantage: Literal["separate", "combined"] = "separate"
    """How the penalty weighs A_c against A_r. "separate": standardised A_r against the
    centred A_c, as the Safety Gym baselines (safety-starter-agents) do. "combined":
    standardise A_r − ν·A_c of the raw advantages, as the CPO code's pdo.py and fpo.py did
    (one critic on R − νC, centred and scaled together): ν then trades cost against reward
    in their own units. The chapter-6 presets use "combined"; with "separate" the same ν
    acts std(A_r) times more strongly."""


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


class PPOLagrangianConfig(PPOConfig, _ShapingFields, _PenaltyAdvantageField,
                          _LagrangeFields):
    """PPO with a gradient-ascent Lagrange multiplier (Algorithm 5 with eq. 8.12)."""


class TRPOLagrangianConfig(TRPOConfig, _ShapingFields, _PenaltyAdvantageField,
                           _LagrangeFields):
    """TRPO with a gradient-ascent Lagrange multiplier (Algorithm 5 with eq. 8.12).

    With its defaults this is the PDO baseline of chapter 6 (§6.11.3, registered also as
    ``pdo``): a TRPO step on the Lagrangian and the dual step ν ← (ν + α(J_C − d))⁺ with
    α = ``lagrangian_lr`` = 0.01 and ν₀ = 0. pdo.py weighs ν·C against the raw reward
    (one critic on R − νC): set ``penalty_advantage: combined`` for that; the default
    weighs it against the standardised A_r, as the Safety Gym baselines do. pdo.py's one
    critic is two here (V_r, V_c), whose GAE difference is the combined advantage. For the
    thesis's setting also set gamma 0.995, lam 0.95, hidden_sizes (64, 32) and the task's
    cost_lam (experiments/cpo_tasks/*.yaml does).
    """


class PIDGainFields(_Frozen):
    """The PID multiplier's own fields (Algorithm 6, §8.5.2 smoothing): whatever measures
    the cost, on-policy (J_C per epoch) or off-policy (the cost critic per window)."""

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

    lambda_init: float = Field(0.0, ge=0.0)
    """Initial λ (seeds the integral); 0 as in chapter 8."""

    lambda_max: float | None = Field(None, gt=0.0)
    """Optional upper bound on λ (also the anti-windup bound of the integral)."""


class PIDControllerFields(PIDGainFields):
    """The PID multiplier's fields (Algorithm 6, §8.5.2 smoothing, §8.7 β∇), shared by
    pid_lagrangian (PPO's step) and trpo_pid (TRPO's), so the two cannot drift apart."""

    cost_scale: float = Field(1.0, gt=0.0)
    """Multiplies the cost term of the policy objective, not J_C. 1 keeps λ on the same
    scale as ppo_lagrangian's; Table 8.1 used 1/10 (set 0.1 to reproduce it)."""

    use_beta_grad: bool = False
    """Scale the cost objective by β∇ = ‖∇L‖/‖∇L_C‖ (§8.7); off, as Table 8.1's β̂ = 1.
    Kept for older files: balance: grad says the same."""

    beta_ema: float = Field(0.9, ge=0.0, lt=1.0)
    """EMA coefficient smoothing β∇ (or β_KL) across updates (Table 8.1: 0.9); 0 uses the
    raw ratio."""

    balance: Literal["none", "grad", "kl"] = "none"
    """Objective balancing β of the cost term (§8.7, §8.11): none (β = 1), grad (β∇, the
    same as use_beta_grad: true) or kl (β_KL = KL(π‖π^R)/KL(π‖π^C), eq. 8.15: π^R, π^C one
    gradient step of size beta_kl_step up the reward surrogate alone and down the unscaled
    cost surrogate alone). One field, so a sweep's grid can cross the three."""

    beta_kl_step: float = Field(0.01, gt=0.0)
    """Step size η of β_KL's hypothetical policies θ ± η·g. For small η the ratio is
    gᵣᵀFgᵣ / g_cᵀFg_c (F the Fisher matrix), independent of η."""

    reward_advantage: Literal["standardize", "center"] = "standardize"
    """How the policy step sees A_r: standardised (safex's convention for every algorithm,
    which makes the step blind to the reward scale ρ) or only centred, as the thesis's
    reward-scale study (§8.7, figures 8.8-8.9 and 8.16-8.17) needs for ρ to matter."""

    @model_validator(mode="after")
    def _one_beta(self) -> PIDControllerFields:
        if self.use_beta_grad and self.balance == "kl":
            raise ValueError("use_beta_grad (β∇) and balance: kl (β_KL) are alternatives; "
                             "set balance alone (none, grad or kl)")
        return self

    @property
    def beta_estimator(self) -> str:
        """none, grad or kl, with use_beta_grad: true read as grad."""
        return "grad" if self.use_beta_grad else self.balance


class PIDLagrangianConfig(PPOConfig, _ShapingFields, PIDControllerFields):
    """PPO with a PID-controlled multiplier (Algorithm 6, §8.5.2 smoothing, §8.7 β∇)."""


class CPOConfig(TRPOConfig, _ShapingFields):
    """Constrained Policy Optimization (chapter 6, analytic single-constraint dual)."""

    cost_limit: float = Field(25.0, ge=0.0)
    """Cost limit d on the mean undiscounted episodic cost; 25 as in Safety Gym (§7.4.2)."""

    episode_length: int = Field(1000, ge=1)
    """T_ep used to put c = J_C − d in per-step units, c/T_ep, matching b (the gradient
    of a per-step mean surrogate); 1000 is the Safety Gym episode length (§7.4.2)."""


class PPOPenaltyConfig(PPOConfig, _ShapingFields, _PenaltyAdvantageField):
    """PPO on the fixed-penalty objective A_r − ν·A_c (the §6.7.3 baseline)."""

    penalty_coef: float = Field(1.0, ge=0.0)
    """Fixed penalty ν; §6.7.3 tried {1, 5, 50} and found results very sensitive to it."""


class TRPOPenaltyConfig(TRPOConfig, _ShapingFields, _PenaltyAdvantageField):
    """FPO (§6.7.3): TRPO on the fixed-penalty objective A_r − ν·A_c."""

    penalty_coef: float = Field(1.0, ge=0.0)
    """Fixed penalty ν; §6.7.3 tried {1, 5, 50} (Fig. 6.4) and found results very
    sensitive to it: too small breaks the constraint, too large stalls the return."""
