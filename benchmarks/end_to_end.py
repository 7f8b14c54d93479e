"""End-to-end training throughput: PPO-Lagrangian on PointGoal1, paper-sized networks.

Env steps per second *including learning* for the in-process loop and for the Ray trial
(learner actor + rollout-worker actors) with 1 and 2 workers, plus the sampling-only rate,
so that Ray's overhead and the worker scaling can be read off. First epoch excluded
(actor start-up, allocator warm-up).

Worker scaling is measured as a user scales a trial: each rollout worker keeps its
`--envs-per-worker` copies and the epoch's steps are split between the workers. The row
"2 workers, envs split" keeps the total number of envs instead (half per worker), which
also halves the batch of every policy forward pass; it is printed for comparison.

Targets (issue 4, 2-core machine): >= 1,500 env steps/s end to end; Ray overhead against
the in-process loop under 15%; 2 workers sample >= 1.6x faster than 1.

Run: `python benchmarks/end_to_end.py [--epochs 4] [--steps-per-epoch 30000]`.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable
from typing import Any

import ray

from safex.config.trial import TrialSpec
from safex.orchestration.ray_trial import RayTrialRunner
from safex.orchestration.sweep import init_local_ray
from safex.orchestration.trial import TrialRunner


def measure(make: Callable[[], Any], epochs: int) -> tuple[float, float]:
    """(end-to-end steps/s, sampling steps/s), medians over epochs after the first."""
    runner = make()
    totals, samples = [], []
    for _ in range(epochs):
        m = runner.run_epoch()
        steps = m["time/env_steps"] - (runner.history[-2]["time/env_steps"]
                                       if len(runner.history) > 1 else 0.0)
        totals.append(steps / (m["perf/sample_s"] + m["perf/update_s"]))
        samples.append(steps / m["perf/sample_s"])
    if hasattr(runner, "shutdown"):
        runner.shutdown()
    return statistics.median(totals[1:]), statistics.median(samples[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--steps-per-epoch", type=int, default=30_000)
    parser.add_argument("--envs-per-worker", type=int, default=10)
    args = parser.parse_args()

    def spec(workers: int, envs_per_worker: int) -> TrialSpec:
        return TrialSpec(algo="ppo_lagrangian", env="PointGoal1", seed=0,
                         total_steps=args.epochs * args.steps_per_epoch,
                         steps_per_epoch=args.steps_per_epoch, num_workers=workers,
                         envs_per_worker=envs_per_worker)

    per_worker = args.envs_per_worker
    local, local_sample = measure(lambda: TrialRunner(spec(1, per_worker)), args.epochs)
    init_local_ray()
    one, one_sample = measure(lambda: RayTrialRunner(spec(1, per_worker), 1.0, 1.0),
                              args.epochs)
    two, two_sample = measure(lambda: RayTrialRunner(spec(2, per_worker), 0.5, 0.75),
                              args.epochs)
    split, split_sample = measure(
        lambda: RayTrialRunner(spec(2, max(1, per_worker // 2)), 0.5, 0.75), args.epochs)
    ray.shutdown()
    print(f"PPO-Lagrangian, PointGoal1, (256, 256), {args.steps_per_epoch} steps/epoch, "
          f"{per_worker} envs per worker")
    print(f"{'setup':<28}{'end-to-end sps':>16}{'sampling sps':>14}")
    for name, total, sample in (("in-process loop", local, local_sample),
                                ("Ray, 1 worker", one, one_sample),
                                ("Ray, 2 workers", two, two_sample),
                                ("Ray, 2 workers, envs split", split, split_sample)):
        print(f"{name:<28}{total:>16.0f}{sample:>14.0f}")
    print(f"Ray overhead (1 worker vs in-process): {1 - one / local:+.1%}")
    print(f"sampling speed-up, 2 workers vs 1: {two_sample / one_sample:.2f}x "
          f"(envs split: {split_sample / one_sample:.2f}x)")


if __name__ == "__main__":
    main()
