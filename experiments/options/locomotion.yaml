# Thesis §4.5 / §4.10 (figures 4.2, 4.6-4.15): VALOR, VIC and DIAYN on reward-free
# HalfCheetah, Swimmer and Ant, K in {8, 16, 32, 64}, uniform contexts and the curriculum.
# §4.8.2: 1000 paths of 250 steps per iteration, 5000 iterations, γ 0.97, Adam 1e-3,
# LSTM(64) -> MLP(32) policy with 32-dim context embeddings, seeds 0, 10, 20.
# 3 algorithms x 8 grid points x 3 envs x 3 seeds = 216 trials: a cluster study.
name: options-locomotion
algorithms:
  valor: {}
  vic: {}
  diayn: {}
envs: [safex/OptionHalfCheetah-v0, safex/OptionSwimmer-v0, safex/OptionAnt-v0]
seeds: [0, 10, 20]
budget: {total_steps: 1_250_000_000, steps_per_epoch: 250_000}
resources: {rollout_workers: 1, envs_per_worker: 10}
evaluation: {episodes: 5, video: false}
checkpoint_every: 50
grid:
  num_contexts: [8, 16, 32, 64]
  curriculum: [false, true]
