# Reward-scale invariance (thesis §8.7, §8.11, figures 8.16-8.17): PointGoal1's reward
# multiplied by rho in {0.1, 1, 10}, crossed with the integral gain K_I and the three
# objective balancings beta = 1 (none), beta-grad (grad) and beta-KL (kl), I-control
# (K_P = K_D = 0) as in figure 8.16; 3 x 3 x 3 = 27 points x 3 seeds = 81 trials.
# Figure 8.17 (PI-control, K_I = 0.001):
#   safex submit experiments/reward_scale.yaml --set 'grid.ki=[0.001]' \
#       --set algorithms.pid_lagrangian.kp=0.25
#
# reward_advantage: center. safex standardises reward advantages in every policy step,
# which alone makes the step blind to rho (only the reward critic's targets would scale);
# the thesis's experiment needs the reward term's scale to meet lambda * A_C, so A_R is
# only centred here. train/ep_ret is the env's own (unscaled) return, comparable across
# rho; reward/ep_ret_scaled is rho * J_r, what the learner optimised.
extends: base/paper_protocol.yaml
name: reward-scale

algorithms:
  pid_lagrangian: {kp: 0.0, kd: 0.0, reward_advantage: center}

envs: [PointGoal1]

grid:
  reward_scale: [0.1, 1.0, 10.0]
  ki: [1e-3, 1e-2, 1e-1]
  balance: [none, grad, kl]
