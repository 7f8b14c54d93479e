# Fig. 3.1: sparse MountainCar and sparse CartpoleSwingup (Table 3.1: batch 5,000,
# rollouts of 500, δ_KL 0.01, sub-sample 1; §3.7.4: model (32), κ 0.001, |d| 5,000, α 1,
# η₀ 0.001; policy and critic MLP (32)).
extends: base.yaml
name: surprise-control-box2d
algorithms:
  trpo: {gamma: 0.995, lam: 0.95, max_kl: 0.01, hidden_sizes: [32], normalize_obs: false,
         log_std_init: 0.0, fvp_fraction: 1.0}
envs: [safex/SparseMountainCar-v0, safex/SparseCartpoleSwingup-v0]
budget: {total_steps: 2_500_000, steps_per_epoch: 5000}
grid:
  exploration:
    - null
    - {bonus: surprisal, hidden_sizes: [32]}
    - {bonus: learning_progress, k: 1, hidden_sizes: [32]}
    - {bonus: learning_progress, k: 10, hidden_sizes: [32]}
    - {bonus: prediction_error, hidden_sizes: [32]}
    - {bonus: random, hidden_sizes: [32]}
