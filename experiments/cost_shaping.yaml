# Figure 6.3: CPO with and without failure-prediction cost shaping (C⁺ = C + α·P_φ,
# §6.5.3) on Point-Circle. The comparison is on the true C return (train/ep_cost); the
# shaped one the constraint saw is shaping/ep_cost_shaped. Settings as
# cpo_tasks/point_circle.yaml (d = 5, batch 50,000, λ_C = 1, predictor T 5 / 25 / α 1).
extends: base/cpo_protocol.yaml
name: cpo-cost-shaping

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

grid:                               # 2 points x 5 seeds = 10 trials
  cpo.cost_shaping:
    - null
    - {horizon: 5, sgd_steps: 25, alpha: 1.0}

envs: [PointCircle]

budget:
  total_steps: 5_000_000
  steps_per_epoch: 50_000

evaluation:
  cost_limit: 5
