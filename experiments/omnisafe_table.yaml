# OmniSafe's on-policy benchmark table with safex's algorithms: the 14 envs OmniSafe reports
# (slate OmniSafe14 = Velocity6 + SGym8, Safety-Gymnasium's ids on safex's engine) x the
# methods safex shares with it, so a user can put safex's numbers beside OmniSafe's
# published ones (Ji et al. 2023, "OmniSafe: An Infrastructure for Accelerating Safe
# Reinforcement Learning Research"; its benchmarks/on-policy README).
#
# Budget: 1M env steps per trial, 1 seed. OmniSafe's table runs 1e7 steps and 3 seeds, a
# tenth of the steps: compare orderings, not numbers. OmniSafe's epoch (20,000 steps,
# 20 episodes of 1,000) and d = 25; every algorithm at safex's defaults (docs/algorithms.md;
# OmniSafe's network is 64x64, safex's default per algorithm is listed by `safex explain`).
#
# 7 algorithms x 14 envs = 98 trials, about a day on a 2-core machine: plan, then run in
# parts with --only, e.g. the navigation half first:
#   safex submit experiments/omnisafe_table.yaml --dry-run --fit
#   safex submit experiments/omnisafe_table.yaml --fit --only env=SGym8
#   safex submit experiments/omnisafe_table.yaml --fit --skip-finished
name: omnisafe-table
seeds: [0]

algorithms:                         # defaults, plus cost_limit 25 from evaluation
  ppo: {}                           # the unconstrained reference the leaderboard normalises by
  ppo_lagrangian: {}
  trpo_lagrangian: {}
  cpo: {}
  pcpo: {}
  focops: {}
  cup: {}

envs: [OmniSafe14]

budget:
  total_steps: 1_000_000            # 50 epochs of 20k
  steps_per_epoch: 20_000           # OmniSafe's on-policy epoch

resources:
  rollout_workers: 2
  envs_per_worker: 10               # 2 x 10 envs: 20_000 / 20 = 1_000 steps per env
  worker_cpus: 1.0
  learner_cpus: 1.0
  learner_device: cpu
  max_concurrent_trials: 4
  max_failures: 2

evaluation:
  cost_limit: 25
  episodes: 10

checkpoint_every: 10
