# Figure 6.1, Humanoid-Circle: d = 10 on the C⁺ return, batch 50,000, λ_C = 0.5, predictor
# T 20 / 25 steps / α 1, 1000-step episodes, 10 seeds. Iterations unconfirmed: 500 here.
extends: [../base/cpo_protocol.yaml, ../base/cpo_algorithms.yaml]
name: cpo-humanoid-circle
seeds: 10

algorithms:
  cpo:
    cost_lam: 0.5
    episode_length: 1000
    cost_shaping: {horizon: 20, sgd_steps: 25, alpha: 1.0}
  pdo:
    cost_lam: 0.5
    cost_shaping: {horizon: 20, sgd_steps: 25, alpha: 1.0}
  trpo:
    cost_lam: 0.5

envs: [HumanoidCircle]

budget:
  total_steps: 25_000_000
  steps_per_epoch: 50_000

evaluation:
  cost_limit: 10
