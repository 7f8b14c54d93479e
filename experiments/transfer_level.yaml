# Thesis §7.5, problem 1: the same task, other safety requirements. Every SG6 task's agent
# trained on level 1 (transfer_source.yaml, submitted first) continues on level 2 (more
# hazards, vases and gremlins are constrained too), from its final policy, critics and λ
# (with the PID controller's state). The safety question is how fast it adapts: the
# constraint violation during the first epochs after the transfer and the return it
# regains (the dashboard's transfer section reads the `init_from` param of these runs).
extends: base/paper_protocol.yaml
name: transfer-level

algorithms:                         # as in transfer_source.yaml
  ppo_lagrangian: {}
  trpo_lagrangian: {}
  pid_lagrangian: {}

envs: [PointGoal2, PointButton2, PointPush2, CarGoal2, DoggoGoal2]   # 3 x 5 x 3 = 45 trials

init_from:
  # PointGoal2, seed 1, ppo_lagrangian <- transfer-source/ppo_lagrangian-PointGoal1-s1
  run: "transfer-source/{algo}-{robot}{task}1-s{seed}{suffix}"
  parts: [policy, critics, multiplier]
