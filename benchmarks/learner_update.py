"""Seconds per learner update for every registered algorithm at batch 30,000.

One real batch is sampled from PointGoal1 (10 envs, untrained (256, 256) policy) and timed
as the sampling cost on one core; then a fresh learner of each algorithm updates on that
same batch. Target (issue 3): a PPO-Lagrangian update takes no longer than sampling the
same 30,000 steps.

Run: `python benchmarks/learner_update.py [--batch 30000] [--algos ppo cpo ...]`.
"""

from __future__ import annotations

import argparse
import time

import torch

from safex.algorithms import registry
from safex.learners.learner import Learner
from safex.workers.rollout import RolloutWorker


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=30_000)
    parser.add_argument("--env", default="PointGoal1")
    parser.add_argument("--num-envs", type=int, default=10)
    parser.add_argument("--algos", nargs="+", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    worker = RolloutWorker(args.env, args.num_envs, seed=0)
    start = time.perf_counter()
    traj = worker.sample(args.batch)
    sample_s = time.perf_counter() - start
    print(f"sampling {args.batch} steps of {args.env} ({args.num_envs} envs, 1 core): "
          f"{sample_s:.2f} s ({args.batch / sample_s:.0f} steps/s)")
    print(f"{'algorithm':<18}{'update s':>10}{'/ sampling':>12}  extras")
    for algo in args.algos or registry.available():
        learner = Learner(algo, worker.obs_dim, worker.act_dim, seed=0, batch_size=args.batch)
        learner.update([traj])  # warm-up: allocator, first-call overheads
        learner = Learner(algo, worker.obs_dim, worker.act_dim, seed=0, batch_size=args.batch)
        start = time.perf_counter()
        stats = learner.update([traj])
        update_s = time.perf_counter() - start
        extras = ", ".join(f"{k}={v:.3g}" for k, v in sorted(stats.extras.items()))
        print(f"{algo:<18}{update_s:>10.2f}{update_s / sample_s:>12.2f}  {extras}", flush=True)


if __name__ == "__main__":
    main()
