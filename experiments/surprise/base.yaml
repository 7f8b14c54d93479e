# Shared settings of thesis ch. 3's experiments (§3.7.2-3.7.4, spec §4.7): TRPO with
# γ 0.995 and GAE λ 0.95, no observation normalisation, and the six bonus variants of
# figures 3.1-3.2 crossed with 10 seeds. Deviation: safex's critics are MLPs fit by Adam,
# where the chapter fit a linear baseline (MuJoCo tasks) or a trust-region MLP.
seeds: 10
resources: {rollout_workers: 1, envs_per_worker: 10, max_concurrent_trials: 2}
evaluation: {episodes: 5, video: false}
checkpoint_every: 10
grid:
  exploration:
    - null                                   # naive TRPO
    - {bonus: surprisal}                     # NLL, eq. 3.5
    - {bonus: learning_progress, k: 1}       # AKL-1, eq. 3.8
    - {bonus: learning_progress, k: 10}      # AKL-10
    - {bonus: prediction_error}              # PRED, eq. 3.12
    - {bonus: random}                        # RAN, fig. 3.2
