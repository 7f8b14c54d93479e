# Fig. 3.4: Atari RAM, Venture (Table 3.1: batch 50,000, rollouts up to 7,000, δ_KL 0.01,
# sub-sample 0.2; §3.7.4: model (64, 64), replay 1,000,000, κ 0.01, |d| 10,000, model
# sub-sample 0.5, α 0.1, η₀ 0.005). 6 bonuses x 10 seeds = 60 trials of 500 iterations.
extends: base.yaml
name: surprise-atari-venture
algorithms:
  trpo: {gamma: 0.995, lam: 0.95, max_kl: 0.01, hidden_sizes: [64, 32], normalize_obs: false,
         fvp_fraction: 0.2}
envs: [safex/VentureRAM-v0]
budget: {total_steps: 25_000_000, steps_per_epoch: 50_000}
grid:
  exploration:
    - null
    - {bonus: surprisal, kappa: 0.01, l2: 0.1, eta0: 0.005, model_batch: 10_000,
       subsample: 0.5, memory_steps: 1_000_000}
    - {bonus: learning_progress, k: 1, kappa: 0.01, l2: 0.1, eta0: 0.005, model_batch: 10_000,
       subsample: 0.5, memory_steps: 1_000_000}
    - {bonus: learning_progress, k: 10, kappa: 0.01, l2: 0.1, eta0: 0.005,
       model_batch: 10_000, subsample: 0.5, memory_steps: 1_000_000}
    - {bonus: prediction_error, kappa: 0.01, l2: 0.1, eta0: 0.005, model_batch: 10_000,
       subsample: 0.5, memory_steps: 1_000_000}
    - {bonus: random, eta0: 0.005, memory_steps: 1_000_000}
