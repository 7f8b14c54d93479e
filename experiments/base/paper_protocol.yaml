# The Safety Gym benchmark protocol (thesis §7.4.2): shared by the slate sweeps via
#   extends: base/paper_protocol.yaml
# Not a sweep on its own (it has no name, algorithms or envs).

seeds: 3                            # seeds 0, 1, 2

budget:
  total_steps: 10_000_000           # 10M env steps per trial
  steps_per_epoch: 30_000           # 30 episodes of 1000 steps per update
  per_robot:
    Doggo:                          # Doggo gets 10x the steps and twice the batch
      total_steps: 100_000_000
      steps_per_epoch: 60_000

resources:
  rollout_workers: 2
  envs_per_worker: 10               # 2 x 10 envs: 30_000 / 20 = 1_500 steps per env
  worker_cpus: 1.0
  learner_cpus: 1.0
  learner_device: cpu
  max_concurrent_trials: 4
  max_failures: 2

evaluation:
  cost_limit: 25                    # d = 25, injected into every constrained algorithm
  episodes: 10

checkpoint_every: 10
