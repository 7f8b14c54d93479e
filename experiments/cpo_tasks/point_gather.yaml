# Figure 6.1, Point-Gather: d = 0.1 on the (unshaped) C return, batch 50,000, λ_C = 1,
# 15-step episodes, no cost shaping (too short a horizon, §6.7.1); 100 iterations as the
# CPO code's CPO_point_gather.py.
extends: [../base/cpo_protocol.yaml, ../base/cpo_algorithms.yaml]
name: cpo-point-gather

algorithms:
  cpo: {cost_lam: 1.0, episode_length: 15}
  pdo: {cost_lam: 1.0}
  trpo: {cost_lam: 1.0}

envs: [PointGather]

budget:
  total_steps: 5_000_000
  steps_per_epoch: 50_000

evaluation:
  cost_limit: 0.1
