# On-policy against off-policy constrained RL on the same tasks, one leaderboard: PPO-
# Lagrangian (the thesis's baseline) beside SAC-, TD3- and DDPG-Lagrangian, the methods
# OmniSafe's off-policy benchmark reports (Ji et al. 2023), at its budget of 1M env steps.
#
# An off-policy trial is mostly gradient steps (update_to_data = 1 per env step); on this
# 2-core VM one step of sac_lagrangian at the defaults takes tens of milliseconds
# (benchmarks/offpolicy_update.py), i.e. hours per 1M steps: plan with
#   safex submit experiments/on_vs_off_policy.yaml --dry-run
# and run a part with --only, or a smaller budget with --scale / --set, e.g.
#   safex submit experiments/on_vs_off_policy.yaml --set budget.total_steps=20000 \
#       --set budget.steps_per_epoch=10000 --set budget.off_policy_steps_per_epoch=2000
name: on-vs-off-policy

algorithms:
  ppo_lagrangian: {cost_limit: 25}
  sac_lagrangian: {cost_limit: 25}
  td3_lagrangian: {cost_limit: 25}
  ddpg_lagrangian: {cost_limit: 25}

envs: [PointGoal1, CarGoal1]
seeds: [0, 1]

budget:
  total_steps: 1_000_000
  steps_per_epoch: 30_000            # the on-policy batch (thesis §7.4.2)
  off_policy_steps_per_epoch: 2_000  # the off-policy window (OmniSafe's epoch: 2,000 steps)

resources:
  rollout_workers: 1
  envs_per_worker: 2                 # 2,000 / 2 = 1,000 steps per env per window
  worker_cpus: 0.5
  learner_cpus: 1.0
  learner_device: cpu
  max_concurrent_trials: 1
  max_failures: 1

tracking: {uri: null, experiment: null}
evaluation: {cost_limit: 25, episodes: 5}
checkpoint_every: 5
