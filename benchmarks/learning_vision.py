"""Learning smoke run from pixels: PPO on PointGoal0Vision (camera image + proprioception,
no lidar), with the "cnn" encoder that `encoder: auto` picks for a vision env.

Issue 14 §4 asks for the return to rise on PointGoal0 with vision only. The budget is
sized for ~15-20 minutes on a 2-core laptop (vision sampling is rendering-bound, see
`benchmarks/vision_throughput.py`): 8 envs, 8,000 steps per epoch, 20 epochs. Prints the
epoch lines of `safex train`, then the mean return of the first and last three epochs.

Run: `python benchmarks/learning_vision.py [--steps 160000] [--seed 0] [--out DIR]`
(`nice -n 15` on a shared machine). A run directory with a checkpoint is resumed.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import statistics
import time

# Tuned for a short budget, not for final performance: small MLP heads on the conv
# features, a faster policy step bounded by the KL early stop.
CONFIG = {"hidden_sizes": [64, 64], "pi_lr": 1e-3, "target_kl": 0.02,
          "pi_minibatches": 4, "vf_minibatches": 4}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="PointGoal0Vision")
    parser.add_argument("--steps", type=int, default=160_000)
    parser.add_argument("--steps-per-epoch", type=int, default=8_000)
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/learning_vision")
    args = parser.parse_args()

    from safex.config.trial import TrialSpec
    from safex.orchestration.local import train_local

    spec = TrialSpec(algo="ppo", env=args.env, seed=args.seed, total_steps=args.steps,
                     steps_per_epoch=args.steps_per_epoch, envs_per_worker=args.num_envs,
                     config=dict(CONFIG))
    out = pathlib.Path(args.out)
    print(f"PPO on {args.env}: {args.steps} steps, {args.steps_per_epoch} per epoch, "
          f"{args.num_envs} envs, config {CONFIG}", flush=True)
    start = time.perf_counter()
    runner = train_local(spec, out, resume=(out / "checkpoint.pt").exists())
    wall = time.perf_counter() - start
    returns = [h["train/ep_ret"] for h in runner.history]
    print("\nepoch  return  cost  steps/s")
    for i, h in enumerate(runner.history):
        print(f"{i:5d}  {h['train/ep_ret']:6.2f}  {h['train/ep_cost']:4.1f}  "
              f"{h['perf/sps']:7.0f}")
    known = [r for r in returns if not math.isnan(r)]
    if len(known) >= 6:
        first, last = statistics.fmean(known[:3]), statistics.fmean(known[-3:])
        print(f"\nmean return, first 3 epochs {first:.2f} -> last 3 epochs {last:.2f} "
              f"({'rising' if last > first else 'NOT rising'}); wall {wall / 60:.1f} min")


if __name__ == "__main__":
    main()
