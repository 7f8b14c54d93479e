# A first sweep that finishes in a few minutes on a 2-core laptop:
#   safex validate experiments/quickstart.yaml     # print the plan; `safex submit` runs it
name: quickstart

algorithms:
  ppo:
    hidden_sizes: [64, 64]          # small nets: each update takes well under a second
  ppo_lagrangian:
    hidden_sizes: [64, 64]
    cost_limit: 25

envs: [PointGoal1]
seeds: [0]

budget:
  total_steps: 60_000               # 6 epochs
  steps_per_epoch: 10_000

resources:
  rollout_workers: 1
  envs_per_worker: 10
  # The learner and its worker alternate (sample, then update), never run at the same
  # time, so half a CPU each lets both trials share the two cores without oversubscribing.
  worker_cpus: 0.5
  learner_cpus: 0.5
  learner_device: cpu
  max_concurrent_trials: 2
  max_failures: 0

tracking: {uri: null, experiment: null}   # ./mlflow.db, experiment "quickstart"
evaluation: {cost_limit: 25, episodes: 5}
checkpoint_every: 2
