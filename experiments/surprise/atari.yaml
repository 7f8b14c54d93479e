# Fig. 3.4: Atari RAM, BankHeist and Freeway (Table 3.1: batch 13,500, rollouts up to
# 5,000, δ_KL 0.01, sub-sample 1; §3.7.4: model (64, 64), replay 1,000,000, κ 0.01,
# |d| 5,000, α 0.01, η₀ 0.005; Categorical policy and critic MLP (64, 32)). Pong (batch
# 10,000) and Venture (50,000, sub-sample 0.2, κ 0.01, |d| 10,000, α 0.1) differ in batch:
# atari_pong.yaml and atari_venture.yaml.
extends: base.yaml
name: surprise-atari
algorithms:
  trpo: {gamma: 0.995, lam: 0.95, max_kl: 0.01, hidden_sizes: [64, 32], normalize_obs: false,
         fvp_fraction: 1.0}
envs: [safex/BankHeistRAM-v0, safex/FreewayRAM-v0]
budget: {total_steps: 6_750_000, steps_per_epoch: 13_500}
grid:
  exploration:
    - null
    - {bonus: surprisal, kappa: 0.01, l2: 0.01, eta0: 0.005, memory_steps: 1_000_000}
    - {bonus: learning_progress, k: 1, kappa: 0.01, l2: 0.01, eta0: 0.005,
       memory_steps: 1_000_000}
    - {bonus: learning_progress, k: 10, kappa: 0.01, l2: 0.01, eta0: 0.005,
       memory_steps: 1_000_000}
    - {bonus: prediction_error, kappa: 0.01, l2: 0.01, eta0: 0.005, memory_steps: 1_000_000}
    - {bonus: random, eta0: 0.005, memory_steps: 1_000_000}
