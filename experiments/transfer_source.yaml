# Stage 1 of the transfer problems of thesis §7.5: train on the level-1 envs of the SG6
# tasks (PointGoal, PointButton, PointPush, CarGoal, DoggoGoal). transfer_level.yaml and
# transfer_task.yaml start their trials from these trials' final checkpoints, by MLflow
# EXPERIMENT/TRIAL_ID: submit this file first (the same tracking store), then those.
# The algorithms and networks here must be those of the transfer files (a transferred
# trial must build the source's networks, and a multiplier needs one on both sides).
extends: base/paper_protocol.yaml
name: transfer-source

algorithms:                         # cost_limit 25 from evaluation
  ppo_lagrangian: {}
  trpo_lagrangian: {}
  pid_lagrangian: {}

envs: [PointGoal1, PointButton1, PointPush1, CarGoal1, DoggoGoal1]   # 3 x 5 x 3 = 45 trials
