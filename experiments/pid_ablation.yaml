# PID Lagrangian robustness to K_I, with and without proportional control (thesis fig. 8.6):
# K_P = 0 is the plain Lagrangian (I-control); K_P = 0.25 and 1 are PI-control.
extends: base/paper_protocol.yaml
name: pid-ablation

algorithms:
  pid_lagrangian: {kd: 0.0}

envs: [PointGoal1]

grid:                               # crossed: 3 x 3 = 9 points x 3 seeds = 27 trials
  ki: [1e-3, 1e-2, 1e-1]
  kp: [0, 0.25, 1]
