# The full constrained slate (all 18 level-1 and level-2 envs, §7.4.1), every baseline.
extends: base/paper_protocol.yaml
name: sg18-sweep

algorithms:
  ppo: {}
  ppo_lagrangian: {}
  trpo: {}
  trpo_lagrangian: {}
  cpo: {}
  pid_lagrangian: {}

envs: [SG18]                        # 6 algorithms x 18 envs x 3 seeds = 324 trials
