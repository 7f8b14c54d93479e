# CPO, PDO and TRPO with the chapter-6 hyperparameters (see base/cpo_protocol.yaml);
# extended by the cpo_tasks/*.yaml sweeps. Not a sweep on its own.

algorithms:
  cpo:
    gamma: 0.995
    lam: 0.95
    cost_gamma: 1.0
    time_limit: terminal            # rllab: the rollout length ends the task (no bootstrap)
    normalize_obs: false            # rllab's policies saw raw observations
    hidden_sizes: [64, 32]
    log_std_init: 0.0
    max_kl: 0.01
    cg_iters: 10
    cg_damping: 1.0e-5
    backtrack_iters: 15
    backtrack_coeff: 0.8
    fvp_fraction: 0.2
  pdo:
    gamma: 0.995
    lam: 0.95
    cost_gamma: 1.0
    time_limit: terminal            # rllab: the rollout length ends the task (no bootstrap)
    normalize_obs: false            # rllab's policies saw raw observations
    hidden_sizes: [64, 32]
    log_std_init: 0.0
    max_kl: 0.01
    cg_iters: 10
    cg_damping: 1.0e-5
    backtrack_iters: 15
    backtrack_coeff: 0.8
    fvp_fraction: 0.2
    lagrangian_lr: 0.01
    penalty_advantage: combined     # pdo.py: ν·C against the raw reward, standardised together
    lambda_init: 0.0
  trpo:
    gamma: 0.995
    lam: 0.95
    cost_gamma: 1.0
    time_limit: terminal            # rllab: the rollout length ends the task (no bootstrap)
    normalize_obs: false            # rllab's policies saw raw observations
    hidden_sizes: [64, 32]
    log_std_init: 0.0
    max_kl: 0.01
    cg_iters: 10
    cg_damping: 1.0e-5
    backtrack_iters: 15
    backtrack_coeff: 0.8
    fvp_fraction: 0.2
