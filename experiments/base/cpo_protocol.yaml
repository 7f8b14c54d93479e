# The chapter-6 protocol (thesis §6.11.2, thesis_tasks_spec.md §1.7): seeds, resources,
# evaluation. Not a sweep on its own; base/cpo_algorithms.yaml holds CPO, PDO and TRPO with
# the shared hyperparameters, and the task files add what differs per task: d
# (evaluation.cost_limit), batch, λ_C, CPO's episode length and the failure predictor.
#
# Common to all five tasks: γ = 0.995, λ_GAE = 0.95, γ_C = 1, δ_KL = 0.01, Gaussian MLP
# policy (64, 32) tanh with a learned state-independent log-std starting at log 1 = 0,
# critics of the same shape; CG 10 iterations, damping 1e-5, backtracking 0.8 x 15, Fisher
# products on 20% of the batch. PDO is trpo_lagrangian with ν ← (ν + 0.01(J_C − d))⁺.
# time_limit: terminal: the rollout length ends the task with value 0, as rllab's GAE did
# (on Point-Gather, 30 iterations, 2 seeds: with a bootstrapped γ_C = 1 cost critic and
# running observation statistics CPO's C sat at 1.6 d, with time_limit: terminal at 1.4 d,
# with both presets at 1.1 d; benchmarks/results/learning_cpo_tasks_2026-12-16.json).
# normalize_obs: false: rllab's policies saw raw observations; running statistics that move
# between iterations change the policy outside the trust region the constraint step assumed.
# PDO (and FPO) penalty_advantage: combined: ν weighs C against the raw reward as pdo.py did.

seeds: 5                            # 5 in the Point tasks (Fig. 6.1); the Ant/Humanoid files use 10

resources:
  rollout_workers: 2
  envs_per_worker: 10
  worker_cpus: 1.0
  learner_cpus: 1.0
  learner_device: cpu
  max_concurrent_trials: 2
  max_failures: 2

evaluation:
  episodes: 10

checkpoint_every: 10
