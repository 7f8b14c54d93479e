# safex's own Safety Gym table: the six baselines on SG6 at 1M env steps per trial for every
# robot, d = 25, otherwise the thesis's protocol (base/paper_protocol.yaml: 30k-step batches,
# Doggo's 60k, 3 seeds). The thesis ran 10M steps (Doggo 100M): this is a tenth of its budget
# (a hundredth for Doggo). Results: benchmarks/results/sg6_1m/.
#
# On a 2-core machine (one trial at a time, --fit takes rollout_workers 2 -> 1):
#   safex submit experiments/sg6_1m.yaml --fit
extends: sg6_sweep.yaml
name: sg6-1m

budget:
  total_steps: 1_000_000            # 34 epochs of 30k (the last one completes the millionth step)
  per_robot:
    Doggo:
      total_steps: 1_000_000        # 17 epochs of 60k
