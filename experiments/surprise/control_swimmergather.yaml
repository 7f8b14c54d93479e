# Fig. 3.1, SwimmerGather (Duan et al. 2016; safex/SwimmerGather-v0): Table 3.1's batch
# 50,000, rollouts of 500, δ_KL 0.01, sub-sample 0.1 (safex's fvp_fraction); §3.7.4: model
# (64, 64), replay 5,000,000, κ 0.005, |d| 10,000, model sub-sample 0.5, α 1, η₀ 0.0001;
# policy (64, 32). 1,000 iterations, the horizon §3.3.1 compares surprisal with VIME at.
# It sits beside control_mujoco.yaml rather than in it because a sweep file has one
# batch size and one algorithm config for all its envs. Bonuses: §3.3.1 ran only those
# that had worked on sparse Swimmer here; the text names surprisal (learning progress
# "did not inspire sufficient exploration" on Swimmer), so naive vs surprisal.
# 2 bonuses x 10 seeds = 20 trials of 50,000,000 steps.
extends: base.yaml
name: surprise-control-swimmergather
algorithms:
  trpo: {gamma: 0.995, lam: 0.95, max_kl: 0.01, hidden_sizes: [64, 32], normalize_obs: false,
         fvp_fraction: 0.1}
envs: [safex/SwimmerGather-v0]
budget: {total_steps: 50_000_000, steps_per_epoch: 50_000}
grid:
  exploration:
    - null                                   # naive TRPO
    - {bonus: surprisal, eta0: 0.0001, kappa: 0.005, model_batch: 10_000, subsample: 0.5}
