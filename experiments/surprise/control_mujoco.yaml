# Fig. 3.1: sparse HalfCheetah and sparse Swimmer (Table 3.1: batch 5,000, rollouts of
# 500, δ_KL 0.05, sub-sample 1: Fisher products on the whole batch; §3.7.4: model
# (64, 64), κ 0.001, |d| 5,000, α 1, η₀ 0.001).
# 6 bonuses x 2 envs x 10 seeds = 120 trials of 500 iterations.
# SwimmerGather (batch 50,000, δ_KL 0.01, its own model settings) is in
# control_swimmergather.yaml: one sweep file has one batch size and config for its envs.
extends: base.yaml
name: surprise-control-mujoco
algorithms:
  trpo: {gamma: 0.995, lam: 0.95, max_kl: 0.05, hidden_sizes: [64, 32], normalize_obs: false,
         fvp_fraction: 1.0}
envs: [safex/SparseHalfCheetah-v0, safex/SparseSwimmer-v0]
budget: {total_steps: 2_500_000, steps_per_epoch: 5000}
