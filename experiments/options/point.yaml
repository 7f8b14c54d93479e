# Thesis §4.4 (figures 4.16-4.19): the option-discovery algorithms on the 2-D point agent
# (65-step episodes; see safex/envs/options.py for the parts of it we had to choose),
# K_max 64 with and without the curriculum. 1000 paths per iteration.
name: options-point
algorithms:
  valor: {}
  vic: {}
  diayn: {}
envs: [safex/OptionPoint-v0]
seeds: [0, 10, 20]
budget: {total_steps: 325_000_000, steps_per_epoch: 65_000}
resources: {rollout_workers: 1, envs_per_worker: 10}
evaluation: {episodes: 5, video: false}
checkpoint_every: 50
grid:
  curriculum: [false, true]
