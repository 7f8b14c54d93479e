"""Configs of the off-policy family: DDPG, TD3, SAC and their Lagrangian / PID variants.

Papers: DDPG, Lillicrap et al. 2016, "Continuous control with deep reinforcement learning"
(as re-tuned in Fujimoto et al.'s "OurDDPG"); TD3, Fujimoto, van Hoof, Meger 2018,
"Addressing Function Approximation Error in Actor-Critic Methods" (Algorithm 1, Table 3);
SAC, Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and Applications" (Algorithm 1,
Table 1, automatic temperature §5). The constrained variants put a multiplier λ on a cost
critic Q_C in the actor's objective, (−Q_r + λ·Q_C)/(1 + λ), as OmniSafe's off-policy
Lagrangian methods do (Ji et al. 2023, "OmniSafe: An Infrastructure for Accelerating Safe
Reinforcement Learning Research"); λ follows the gradient multiplier of eq. 8.12 or the PID
controller of thesis Algorithm 6, once per env-step window.

An epoch of an off-policy trial is one window of `steps_per_epoch` env steps: the workers
act with one policy for the window, its transitions enter the replay buffer, then the
learner takes round(update_to_data · window) gradient steps.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, model_validator

from safex.algorithms.config import PIDGainFields, _Frozen
from safex.algorithms.errors import ConfigError

__all__ = [
    "DDPGConfig",
    "DDPGLagrangianConfig",
    "OffPolicyConfig",
    "SACConfig",
    "SACLagrangianConfig",
    "SACPIDConfig",
    "TD3Config",
    "TD3LagrangianConfig",
    "TD3PIDConfig",
]


class OffPolicyConfig(_Frozen):
    """Fields every off-policy algorithm shares: replay, update schedule, networks.

    `off_policy` tells the platform to train the key with `OffPolicyLearner` and to give
    its trials the sweep's off-policy window (`budget.off_policy_steps_per_epoch`)."""

    off_policy: ClassVar[bool] = True

    gamma: float = Field(0.99, ge=0.0, lt=1.0)
    """Reward discount γ of the TD targets (0.99 in all three papers)."""

    cost_gamma: float = Field(0.99, ge=0.0, lt=1.0)
    """Discount of the cost critic Q_C's targets; also converts d into Q_C's scale (see
    cost_horizon). Below 1: a bootstrapped critic with γ = 1 has no fixed point."""

    time_limit: Literal["bootstrap", "terminal"] = "bootstrap"
    """"bootstrap": a time-limit truncation is not death; its target bootstraps from
    Q(s', a'). "terminal": it is treated as a termination (target r alone)."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden widths of the actor and every Q-network (256, 256: TD3's and SAC's)."""

    activation: Literal["tanh", "relu"] = "relu"
    """Hidden nonlinearity; ReLU as in the TD3 and SAC papers."""

    policy: str = "deterministic"
    """Actor family: "deterministic" (DDPG, TD3) or "squashed_gaussian" (SAC)."""

    normalize_obs: Literal[False] = False
    """Off-policy learners read raw observations: a running normaliser would change the
    meaning of the states already in the replay buffer as it moves."""

    reward_scale: float = Field(1.0, gt=0.0)
    """ρ: rewards are multiplied by ρ before they enter the buffer; train/ep_ret stays the
    env's own return."""

    replay_size: int = Field(1_000_000, ge=1)
    """Replay buffer capacity in transitions (10⁶ in all three papers). Its memory is
    checked against the machine's before training starts."""

    batch_size: int = Field(256, ge=1)
    """Transitions per gradient step (256: SAC Table 1; TD3's updated reference code)."""

    warmup_steps: int = Field(10_000, ge=0)
    """Env steps of uniform random actions that fill the buffer before learning starts
    (TD3: 10⁴, §6.1). A multiple of steps_per_epoch (whole windows), at least batch_size."""

    update_to_data: float = Field(1.0, gt=0.0)
    """Gradient steps per env step (1 in all three papers); each window takes
    round(update_to_data · steps_per_epoch) steps."""

    tau: float = Field(0.005, gt=0.0, le=1.0)
    """Polyak rate of the target networks, θ' ← (1 − τ)θ' + τθ (TD3, SAC: 0.005)."""

    actor_lr: float = Field(3e-4, gt=0.0)
    """Adam learning rate of the actor (SAC Table 1: 3·10⁻⁴; TD3's code: 3·10⁻⁴)."""

    critic_lr: float = Field(3e-4, gt=0.0)
    """Adam learning rate of every Q-network, reward and cost."""

    max_grad_norm: float | None = Field(None, gt=0.0)
    """Clip each network's gradient norm per step; None (off) as in the papers."""

    max_policy_lag: Literal[0, 1] = 1
    """Windows the acting policy may trail the learner. 1: the next window is sampled
    while the learner trains on the last one (workers and learner busy at once). 0: the
    learner trains first and the workers wait (the sequential reference; identical numbers
    in process and on Ray)."""

    checkpoint_replay: bool = True
    """Save the replay buffer in checkpoints, so a resume continues bit for bit. False
    keeps checkpoints small (the buffer is ~4·(2·obs + act + 3) bytes per transition) but a
    resumed trial refills an empty buffer and no longer matches an uninterrupted one."""

    policy_threads: int = Field(1, ge=1)
    """Torch threads of the learner's gradient steps (1: sampling runs beside them)."""

    def check_batch(self, steps_per_epoch: int) -> None:
        """ConfigError unless the window, warm-up, batch and update ratio fit together."""
        if self.warmup_steps % steps_per_epoch:
            raise ConfigError(f"warmup_steps ({self.warmup_steps}) must be a multiple of "
                              f"steps_per_epoch ({steps_per_epoch}): the warm-up is whole "
                              "windows of uniform actions")
        if max(self.warmup_steps, steps_per_epoch) < self.batch_size:
            raise ConfigError(f"batch_size ({self.batch_size}) is more than the transitions "
                              f"in the buffer when learning starts (max(warmup_steps, "
                              f"steps_per_epoch) = {max(self.warmup_steps, steps_per_epoch)})")
        if self.replay_size < self.batch_size:
            raise ConfigError(f"replay_size ({self.replay_size}) is smaller than batch_size "
                              f"({self.batch_size})")
        if self.updates_per_window(steps_per_epoch) < 1:
            raise ConfigError(f"update_to_data ({self.update_to_data}) x steps_per_epoch "
                              f"({steps_per_epoch}) rounds to 0 gradient steps per window")

    def updates_per_window(self, steps_per_epoch: int) -> int:
        return round(self.update_to_data * steps_per_epoch)

    @property
    def constrained(self) -> bool:
        """Whether the config has a cost limit (a cost critic and a multiplier)."""
        return "multiplier_input" in type(self).model_fields


class DDPGConfig(OffPolicyConfig):
    """DDPG (Lillicrap et al. 2016) with the settings of Fujimoto et al. 2018's "OurDDPG":
    one critic, a deterministic actor updated every step, Gaussian exploration."""

    explore_noise: float = Field(0.1, ge=0.0)
    """Std of the Gaussian exploration noise, as a fraction of the action half-range
    (0.1: TD3 §6.1 for both TD3 and OurDDPG)."""

    actor_lr: float = Field(1e-3, gt=0.0)
    """Actor learning rate (10⁻³: TD3 Table 3, for TD3 and OurDDPG)."""

    critic_lr: float = Field(1e-3, gt=0.0)
    """Critic learning rate (10⁻³: TD3 Table 3)."""

    @model_validator(mode="after")
    def _deterministic_actor(self) -> DDPGConfig:
        if self.policy != "deterministic":
            raise ValueError(f"policy must be 'deterministic' for DDPG and TD3, got "
                             f"{self.policy!r}")
        return self


class TD3Config(DDPGConfig):
    """TD3 (Fujimoto et al. 2018): twin critics, target policy smoothing, delayed actor."""

    target_noise: float = Field(0.2, ge=0.0)
    """Std of the target policy smoothing noise, fraction of the half-range (TD3: 0.2)."""

    noise_clip: float = Field(0.5, ge=0.0)
    """The smoothing noise is clipped to ±noise_clip (TD3: 0.5)."""

    policy_delay: int = Field(2, ge=1)
    """Critic steps per actor and target update (TD3: d = 2)."""


class SACConfig(OffPolicyConfig):
    """SAC with automatic temperature (Haarnoja et al. 2018b, Algorithm 1, §5)."""

    policy: str = "squashed_gaussian"
    """SAC's actor is a tanh-squashed Gaussian."""

    alpha_init: float = Field(1.0, gt=0.0)
    """Initial temperature α (1: the authors' code starts log α at 0)."""

    auto_alpha: bool = True
    """Learn α by minimising −log α·(log π + H̄) (§5); False keeps alpha_init."""

    alpha_lr: float = Field(3e-4, gt=0.0)
    """Adam learning rate of log α (SAC Table 1: 3·10⁻⁴)."""

    target_entropy: float | None = None
    """H̄; None uses −dim(A), the paper's heuristic (§5)."""

    @model_validator(mode="after")
    def _squashed_actor(self) -> SACConfig:
        if self.policy != "squashed_gaussian":
            raise ValueError(f"policy must be 'squashed_gaussian' for SAC, got "
                             f"{self.policy!r}")
        return self


class _ConstraintFields(_Frozen):
    """What the constrained variants add: the cost limit and how λ measures the cost."""

    cost_limit: float = Field(25.0, ge=0.0)
    """Cost limit d on the mean undiscounted episodic cost; 25 as in Safety Gym."""

    multiplier_input: Literal["cost_critic", "episode_cost"] = "cost_critic"
    """What λ compares with d. "cost_critic": the window's mean Q_C(s, π(s)) over the
    actor's minibatches, against d converted to Q_C's discounted per-state scale
    d·(1 − γ_C^T)/((1 − γ_C)·T), T = cost_horizon (d spread evenly over the episode).
    "episode_cost": the mean cost of the window's finished episodes against d (OmniSafe's
    off-policy Lagrangians)."""

    cost_horizon: int = Field(1000, ge=1)
    """Episode length T used to put d on Q_C's scale (1000: Safety Gym's episodes)."""

    def q_cost_limit(self, cost_gamma: float) -> float:
        """d on Q_C's scale: the discounted value of a cost of d/T per step for T steps."""
        t = self.cost_horizon
        return self.cost_limit * (1.0 - cost_gamma**t) / ((1.0 - cost_gamma) * t)


class _LagrangeFields(_Frozen):
    lagrangian_lr: float = Field(0.05, gt=0.0)
    """Multiplier step K_I of eq. 8.12, once per window. With the cost-critic input the
    error is on the per-state scale (d = 25 is Q_C ≈ 2.5 at T = 1000, γ_C = 0.99); 0.05
    moves λ by ~0.05 per window for a one-unit violation. Chosen, not tuned."""

    lambda_init: float = Field(0.0, ge=0.0)
    """Initial λ."""

    lambda_max: float | None = Field(None, gt=0.0)
    """Optional upper bound on λ."""


class DDPGLagrangianConfig(DDPGConfig, _ConstraintFields, _LagrangeFields):
    """DDPG with a cost critic and a gradient-ascent multiplier."""


class TD3LagrangianConfig(TD3Config, _ConstraintFields, _LagrangeFields):
    """TD3 with a cost critic and a gradient-ascent multiplier."""


class SACLagrangianConfig(SACConfig, _ConstraintFields, _LagrangeFields):
    """SAC with a cost critic and a gradient-ascent multiplier."""


class _OffPolicyPIDFields(PIDGainFields):
    kp: float = Field(0.1, ge=0.0)
    """Proportional gain K_P on the window's (smoothed) error; chosen, not tuned."""

    ki: float = Field(0.05, ge=0.0)
    """Integral gain K_I: lagrangian_lr of the gradient variants, so K_P = K_D = 0 is
    them exactly."""

    d_delay: int = Field(10, ge=1)
    """Delay n of the derivative difference, in windows."""


class SACPIDConfig(SACConfig, _ConstraintFields, _OffPolicyPIDFields):
    """SAC with a cost critic and the PID multiplier of thesis Algorithm 6."""


class TD3PIDConfig(TD3Config, _ConstraintFields, _OffPolicyPIDFields):
    """TD3 with a cost critic and the PID multiplier of thesis Algorithm 6."""
