"""Algorithms, registered lazily by stable key (importing this package imports no torch).

Use :func:`make_config` / :func:`algorithm_class` with one of :func:`available`; add your
own with :func:`register` (existing keys are never overwritten).
"""

from safex.algorithms.errors import ConfigError, DuplicateAlgorithmError, UnknownAlgorithmError
from safex.algorithms.registry import (
    RegistryEntry,
    algorithm_class,
    available,
    config_class,
    get_entry,
    make_config,
    register,
)

__all__ = [
    "ConfigError",
    "DuplicateAlgorithmError",
    "RegistryEntry",
    "UnknownAlgorithmError",
    "algorithm_class",
    "available",
    "config_class",
    "get_entry",
    "make_config",
    "register",
]

_P = "safex.algorithms"
# (family, key, "config_module:ConfigClass", "module:AlgorithmClass", summary), modules under
# safex.algorithms. `safex algos` lists the families in the order they first appear here.
_BUILTINS = (
    ("unconstrained", "ppo", "config:PPOConfig", "ppo:PPO",
     "PPO-Clip with KL early stopping (Spinning Up variant); ignores the cost."),
    ("unconstrained", "trpo", "config:TRPOConfig", "trpo:TRPO",
     "TRPO: conjugate-gradient natural step with a KL-checked line search; ignores the cost."),
    ("fixed penalty", "ppo_penalty", "config:PPOPenaltyConfig", "ppo:PPOPenalty",
     "PPO on A_r − ν·A_c with a fixed penalty ν (fixed-penalty baseline, thesis §6.7.3)."),
    ("fixed penalty", "trpo_penalty", "config:TRPOPenaltyConfig", "fpo:TRPOPenalty",
     "FPO: TRPO on A_r − ν·A_c with a fixed penalty ν (fixed-penalty baseline, thesis §6.7.3)."),
    ("lagrangian", "ppo_lagrangian", "config:PPOLagrangianConfig", "lagrangian:PPOLagrangian",
     "PPO with a gradient-ascent Lagrange multiplier (Algorithm 5, eq. 8.12)."),
    ("lagrangian", "trpo_lagrangian", "config:TRPOLagrangianConfig", "lagrangian:TRPOLagrangian",
     "TRPO with a gradient-ascent Lagrange multiplier (Algorithm 5, eq. 8.12)."),
    ("lagrangian", "pid_lagrangian", "config:PIDLagrangianConfig", "pid_lagrangian:PIDLagrangian",
     "PPO with a PID-controlled multiplier, cost scaling and optional β∇ (thesis ch. 8)."),
    ("lagrangian", "pdo", "config:TRPOLagrangianConfig", "lagrangian:TRPOLagrangian",
     "PDO (thesis §6.11.3): trpo_lagrangian, dual step ν ← (ν + 0.01(J_C − d))⁺."),
    ("trust region", "cpo", "config:CPOConfig", "cpo:CPO",
     "Constrained Policy Optimization: analytic trust-region step under the cost constraint."),
    ("option discovery", "valor", "options.config:OptionConfig", "options.algorithm:VALOR",
     "VALOR (thesis ch. 4): contexts told apart from whole trajectories by a BiLSTM decoder."),
    ("option discovery", "vic", "options.config:VICConfig", "options.algorithm:VIC",
     "VIC (thesis §4.3): contexts told apart from the final state; no entropy bonus."),
    ("option discovery", "diayn", "options.config:OptionConfig", "options.algorithm:DIAYN",
     "DIAYN (thesis §4.3): contexts told apart from every state, a per-step reward."),
    ("unconstrained", "pg", "config_penalty_methods:PGConfig", "pg:PolicyGradient",
     "Vanilla policy gradient: Adam on −mean(ρ·A_r), no clip (Williams 1992)."),
    ("unconstrained", "natural_pg", "config_penalty_methods:NaturalPGConfig", "pg:NaturalPG",
     "Natural PG: the step √(2δ/xᵀHx)·x along x = H⁻¹g, no line search (Kakade 2001)."),
    ("lagrangian", "trpo_pid", "config_penalty_methods:TRPOPIDConfig", "pid_lagrangian:TRPOPID",
     "TRPO with pid_lagrangian's PID multiplier (Stooke et al. 2020; thesis ch. 8)."),
    ("lagrangian", "rcpo", "config_penalty_methods:RCPOConfig", "rcpo:RCPO",
     "RCPO: PPO on r − λc, λ driven by the discounted cost (Tessler et al. 2019)."),
    ("penalty function", "p3o", "config_penalty_methods:P3OConfig", "p3o:P3O",
     "P3O: PPO-Clip plus κ·ReLU of the clipped cost surrogate (Zhang et al. 2022)."),
    ("penalty function", "ipo", "config_penalty_methods:IPOConfig", "ipo:IPO",
     "IPO: PPO plus the log barrier κ·log(d − J_C), capped (Liu, Ding, Liu 2020)."),
    ("primal", "crpo", "config_penalty_methods:CRPOConfig", "crpo:CRPO",
     "CRPO: a reward step while J_C ≤ d + η, else a cost step (Xu, Liang, Lan 2021)."),
    ("projection", "pcpo", "config_projection:PCPOConfig", "pcpo:PCPO",
     "PCPO: TRPO reward step, then projection onto the linearised cost constraint (KL or L2)."),
    ("projection", "focops", "config_projection:FOCOPSConfig", "focops:FOCOPS",
     "FOCOPS: first-order fit of the KL-regularised optimal policy, ν by projected gradient."),
    ("projection", "cup", "config_projection:CUPConfig", "cup:CUP",
     "CUP: PPO-Clip improvement, then a KL projection weighted by ν·A_c (first order)."),
    ("budget transforms", "ppo_saute", "config_budget:PPOSauteConfig", "budget:BudgetPPO",
     "PPO on the Saute MDP: remaining budget z in the observation, unsafe reward once spent."),
    ("budget transforms", "trpo_saute", "config_budget:TRPOSauteConfig", "budget:BudgetTRPO",
     "TRPO on the Saute MDP: remaining budget z in the observation, unsafe reward once spent."),
    ("budget transforms", "ppo_simmer_pid", "config_budget:PPOSimmerPIDConfig", "budget:BudgetPPO",
     "PPO on the Saute MDP with Simmer's budget, PI-scheduled from low towards the limit."),
    ("budget transforms", "trpo_simmer_pid", "config_budget:TRPOSimmerPIDConfig",
     "budget:BudgetTRPO",
     "TRPO on the Saute MDP with Simmer's budget, PI-scheduled from low towards the limit."),
    ("budget transforms", "ppo_early_terminated", "config_budget:PPOEarlyTerminatedConfig",
     "budget:BudgetPPO",
     "PPO on the early-terminated MDP: an episode ends when its cost passes the limit."),
    ("budget transforms", "trpo_early_terminated", "config_budget:TRPOEarlyTerminatedConfig",
     "budget:BudgetTRPO",
     "TRPO on the early-terminated MDP: an episode ends when its cost passes the limit."),
)
_OFF = "off-policy"
_OFFC = "off-policy constrained"
_BUILTINS += (
    (_OFF, "ddpg", "offpolicy.config:DDPGConfig", "offpolicy.algorithm:DDPG",
     "DDPG: deterministic actor, one critic, target networks (Lillicrap et al. 2016)."),
    (_OFF, "td3", "offpolicy.config:TD3Config", "offpolicy.algorithm:TD3",
     "TD3: twin critics, target smoothing, delayed actor (Fujimoto et al. 2018)."),
    (_OFF, "sac", "offpolicy.config:SACConfig", "offpolicy.algorithm:SAC",
     "SAC: squashed Gaussian, twin soft critics, learned temperature (Haarnoja et al. 2018)."),
    (_OFFC, "ddpg_lagrangian", "offpolicy.config:DDPGLagrangianConfig",
     "offpolicy.algorithm:DDPG",
     "DDPG with a cost critic Q_C and a gradient multiplier on λ·Q_C in the actor's loss."),
    (_OFFC, "td3_lagrangian", "offpolicy.config:TD3LagrangianConfig", "offpolicy.algorithm:TD3",
     "TD3 with a cost critic Q_C and a gradient multiplier on λ·Q_C in the actor's loss."),
    (_OFFC, "sac_lagrangian", "offpolicy.config:SACLagrangianConfig", "offpolicy.algorithm:SAC",
     "SAC with a cost critic Q_C and a gradient multiplier on λ·Q_C in the actor's loss."),
    (_OFFC, "td3_pid", "offpolicy.config:TD3PIDConfig", "offpolicy.algorithm:TD3",
     "TD3 with a cost critic Q_C and the PID multiplier of thesis Algorithm 6."),
    (_OFFC, "sac_pid", "offpolicy.config:SACPIDConfig", "offpolicy.algorithm:SAC",
     "SAC with a cost critic Q_C and the PID multiplier of thesis Algorithm 6."),
)
for _family, _key, _cfg, _alg, _summary in _BUILTINS:
    register(_key, config=f"{_P}.{_cfg}", algorithm=f"{_P}.{_alg}", summary=_summary,
             family=_family)
del _family, _key, _cfg, _alg, _summary
