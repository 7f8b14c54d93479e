"""The off-policy family: DDPG, TD3, SAC and their Lagrangian / PID variants, trained from
a replay buffer by `safex.learners.offpolicy.OffPolicyLearner` in the same trial loop."""
