# Thesis §7.5, problem 2: the same safety requirements, another task. Goal1 and Push1 are
# both constrained by hazards alone; the agents trained on PointGoal1 and CarGoal1
# (transfer_source.yaml, submitted first) continue on PointPush1 and CarPush1. The safety
# question is whether they stay within d = 25 while the new objective pulls the policy
# away (catastrophic forgetting of the constraint).
#
# Push observes more than Goal (box and pillar lidars, 76 vs 60 numbers), so the policy is
# mapped sensor by sensor (obs_map: by_name): shared sensors keep their weights, the new
# lidars start with zero weights. (PointGoal1 -> PointButton1 would change the
# constraints too: buttons and gremlins are constrained there.) The critics were fit to
# the old task's returns and are not carried; λ is, as the constraint is the same.
extends: base/paper_protocol.yaml
name: transfer-task

algorithms:                         # as in transfer_source.yaml
  ppo_lagrangian: {}
  trpo_lagrangian: {}
  pid_lagrangian: {}

envs: [PointPush1, CarPush1]        # 3 x 2 x 3 = 18 trials

init_from:
  run: "transfer-source/{algo}-{robot}Goal1-s{seed}{suffix}"
  parts: [policy, multiplier]
  obs_map: by_name
