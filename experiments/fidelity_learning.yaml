# Learning fidelity (issue 12 §3): the same algorithms and seeds on safex's PointGoal1 and
# PointButton1 and on the ORIGINAL Safety Gym's, run through the bridge (original:ENV, a
# Python 3.8 child per env). The dashboard draws both suites side by side and says, per
# algorithm, whether J_r and J_c agree within the seed spread:
#   make original-sg                                     # .venv-orig, once (~1.5 min)
#   export SAFEX_ORIGINAL_PYTHON=$PWD/.venv-orig/bin/python
#   safex submit experiments/fidelity_learning.yaml      # or: make bench-original-learning
#   safex dashboard fidelity-learning
# 2 algorithms x 4 envs x 2 seeds = 16 trials of 1M steps. On a 2-core machine one trial
# runs at a time: on 2026-12-16 a native trial took 5-8 min and a bridged one 20-27 (ten
# Python 3.8 children, stepped side by side, share the two cores with the learner; ~40 min
# before they were), so ~4 h in all (timings printed, not kept in a results file).
name: fidelity-learning

algorithms:
  ppo: {}
  ppo_lagrangian: {}                # d = 25 from evaluation.cost_limit

envs: [PointGoal1, original:PointGoal1, PointButton1, original:PointButton1]
seeds: [0, 1]

budget:
  total_steps: 1_000_000
  steps_per_epoch: 30_000           # the paper protocol's batch: 30 episodes per update

resources:
  rollout_workers: 1
  envs_per_worker: 10
  worker_cpus: 1.0
  learner_cpus: 1.0
  learner_device: cpu
  max_concurrent_trials: 4          # a bigger machine runs several; here Ray queues them
  max_failures: 1

evaluation: {cost_limit: 25, episodes: 10}
checkpoint_every: 5
