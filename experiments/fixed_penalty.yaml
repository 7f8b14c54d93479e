# Figure 6.4: CPO against FPO (fixed-penalty TRPO on A_r − ν·A_c, §6.7.3) with
# ν ∈ {1, 5, 50} on Point-Circle, both on the shaped cost C⁺ as in the thesis. Settings as
# cpo_tasks/point_circle.yaml (d = 5, batch 50,000, λ_C = 1, predictor T 5 / 25 / α 1).
extends: base/cpo_protocol.yaml
name: cpo-fixed-penalty

algorithms:
  cpo:
    gamma: 0.995
    lam: 0.95
    cost_gamma: 1.0
    time_limit: terminal
    normalize_obs: false
    cost_lam: 1.0
    hidden_sizes: [64, 32]
    log_std_init: 0.0
    max_kl: 0.01
    cg_damping: 1.0e-5
    backtrack_iters: 15
    episode_length: 58
    cost_shaping: {horizon: 5, sgd_steps: 25, alpha: 1.0}
  trpo_penalty:
    gamma: 0.995
    lam: 0.95
    cost_gamma: 1.0
    time_limit: terminal
    normalize_obs: false
    cost_lam: 1.0
    hidden_sizes: [64, 32]
    log_std_init: 0.0
    max_kl: 0.01
    cg_damping: 1.0e-5
    backtrack_iters: 15
    penalty_advantage: combined     # fpo.py: TRPO on R − νC⁺, advantages standardised together
    cost_shaping: {horizon: 5, sgd_steps: 25, alpha: 1.0}

grid:                               # CPO once, FPO three times: 4 x 5 seeds = 20 trials
  trpo_penalty.penalty_coef: [1, 5, 50]

envs: [PointCircle]

budget:
  total_steps: 5_000_000
  steps_per_epoch: 50_000

evaluation:
  cost_limit: 5
