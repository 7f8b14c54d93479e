# Fig. 3.4: Atari RAM, Pong (Table 3.1: batch 10,000, rollouts up to 5,000, δ_KL 0.01,
# sub-sample 1; §3.7.4: model (64, 64), replay 1,000,000, κ 0.01, |d| 5,000, α 0.01,
# η₀ 0.005). The settings of atari.yaml but for the batch, which a sweep file fixes for
# all its envs. 6 bonuses x 10 seeds = 60 trials of 500 iterations.
extends: atari.yaml
name: surprise-atari-pong
envs: [safex/PongRAM-v0]
budget: {total_steps: 5_000_000, steps_per_epoch: 10_000}
