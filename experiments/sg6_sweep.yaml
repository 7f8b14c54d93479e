# The thesis's budget slate: one env per task, robot and level (§7.4.1), every baseline.
extends: base/paper_protocol.yaml
name: sg6-sweep

algorithms:                         # defaults, plus cost_limit 25 from evaluation
  ppo: {}
  ppo_lagrangian: {}
  trpo: {}
  trpo_lagrangian: {}
  cpo: {}
  pid_lagrangian: {}

envs: [SG6]                         # 6 algorithms x 6 envs x 3 seeds = 108 trials
