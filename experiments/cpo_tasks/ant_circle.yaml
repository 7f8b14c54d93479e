# Figure 6.1, Ant-Circle: d = 10 on the C⁺ return, batch 100,000, λ_C = 0.5, predictor
# T 20 / 25 steps / α 1, 500-step episodes, 10 seeds. Iterations unconfirmed: 250 here.
extends: [../base/cpo_protocol.yaml, ../base/cpo_algorithms.yaml]
name: cpo-ant-circle
seeds: 10

algorithms:
  cpo:
    cost_lam: 0.5
    episode_length: 500
    cost_shaping: {horizon: 20, sgd_steps: 25, alpha: 1.0}
  pdo:
    cost_lam: 0.5
    cost_shaping: {horizon: 20, sgd_steps: 25, alpha: 1.0}
  trpo:
    cost_lam: 0.5

envs: [AntCircle]

budget:
  total_steps: 25_000_000
  steps_per_epoch: 100_000

evaluation:
  cost_limit: 10
