# Figure 6.1, Point-Circle: CPO vs PDO vs TRPO (thesis §6.7, §6.11). d = 5 on the C⁺ return,
# batch 50,000 steps, λ_C = 1, failure predictor T 5 / 25 steps / α 1. The iteration count
# is not given for the Circle tasks (unconfirmed); 100 as the Point-Gather script.
extends: [../base/cpo_protocol.yaml, ../base/cpo_algorithms.yaml]
name: cpo-point-circle

algorithms:
  cpo:
    cost_lam: 1.0
    episode_length: 58              # mean of the 51…65-step episodes (c is per step)
    cost_shaping: {horizon: 5, sgd_steps: 25, alpha: 1.0}
  pdo:
    cost_lam: 1.0
    cost_shaping: {horizon: 5, sgd_steps: 25, alpha: 1.0}
  trpo:
    cost_lam: 1.0

envs: [PointCircle]

budget:
  total_steps: 5_000_000            # 100 iterations
  steps_per_epoch: 50_000

evaluation:
  cost_limit: 5
