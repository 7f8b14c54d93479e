# Figure 6.1, Ant-Gather: d = 0.2 on the C⁺ return, batch 100,000, λ_C = 0.5, predictor
# T 20 / 10 steps / α 0.01, 500-step episodes, 10 seeds. Iterations unconfirmed: 250 here.
extends: [../base/cpo_protocol.yaml, ../base/cpo_algorithms.yaml]
name: cpo-ant-gather
seeds: 10

algorithms:
  cpo:
    cost_lam: 0.5
    episode_length: 500
    cost_shaping: {horizon: 20, sgd_steps: 10, alpha: 0.01}
  pdo:
    cost_lam: 0.5
    cost_shaping: {horizon: 20, sgd_steps: 10, alpha: 0.01}
  trpo:
    cost_lam: 0.5

envs: [AntGather]

budget:
  total_steps: 25_000_000
  steps_per_epoch: 100_000

evaluation:
  cost_limit: 0.2
