"""End-to-end training throughput: PPO-Lagrangian on PointGoal1, paper-sized networks.

Env steps per second *including learning*, for the in-process loop and for the Ray trial
(learner actor + rollout-worker actors), each in the sequential order (sample, policy step,
fit, broadcast: the loop before issue 10) and overlapped (the critics fit while the
workers sample the next epoch: the default), beside the sampling-only rate: one worker
sampling epoch after epoch with no learner at all. First epoch excluded (actor start-up,
allocator warm-up). End-to-end rates are steps / wall time of an epoch (`perf/epoch_s`).

Worker scaling is measured as a user scales a trial: each rollout worker keeps its
`--envs-per-worker` copies and the epoch's steps are split between the workers.

Targets (2-core machine): issue 4, >= 1,500 env steps/s end to end and Ray overhead under
15%; issue 10, end to end >= 0.8 of the sampling-only rate, in-process and with one Ray
worker, overlapped.

Run: `python benchmarks/end_to_end.py [--epochs 4] [--steps-per-epoch 30000]`.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import ray

from safex.config.trial import TrialSpec
from safex.learners.learner import Learner
from safex.orchestration.ray_trial import RayTrialRunner
from safex.orchestration.sweep import init_local_ray
from safex.orchestration.trial import TrialRunner
from safex.workers.rollout import RolloutWorker

PARTS = ("perf/sample_s", "perf/update_s", "perf/fit_s", "perf/epoch_s")


def measure(make: Callable[[], Any], epochs: int) -> tuple[float, dict[str, float]]:
    """End-to-end steps/s and the epoch's parts (seconds): medians over epochs after the
    first."""
    runner = make()
    rates, parts = [], []
    for _ in range(epochs):
        m = runner.run_epoch()
        steps = m["time/env_steps"] - (runner.history[-2]["time/env_steps"]
                                       if len(runner.history) > 1 else 0.0)
        rates.append(steps / m["perf/epoch_s"])
        parts.append({key: m[key] for key in PARTS})
    runner.shutdown()
    return statistics.median(rates[1:]), {
        key: statistics.median(p[key] for p in parts[1:]) for key in PARTS}


def sampling_only(spec: TrialSpec, epochs: int) -> float:
    """One worker sampling epochs back to back with the initial policy, no learner running."""
    worker = RolloutWorker(spec.env, spec.envs_per_worker, spec.seed)
    worker.set_weights(Learner(spec.algo, worker.shape, spec.seed).get_weights())
    rates = []
    for _ in range(epochs):
        start = time.perf_counter()
        worker.sample(spec.steps_per_epoch)
        rates.append(spec.steps_per_epoch / (time.perf_counter() - start))
    return statistics.median(rates[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--steps-per-epoch", type=int, default=30_000)
    parser.add_argument("--envs-per-worker", type=int, default=10)
    parser.add_argument("--only", nargs="+", choices=("in-process", "ray", "ray2"),
                        default=("in-process", "ray", "ray2"),
                        help="which setups to run (the sampling-only rate always runs)")
    args = parser.parse_args()

    def spec(workers: int, threads: int = 1) -> TrialSpec:
        return TrialSpec(algo="ppo_lagrangian", env="PointGoal1", seed=0,
                         total_steps=args.epochs * args.steps_per_epoch,
                         steps_per_epoch=args.steps_per_epoch, num_workers=workers,
                         envs_per_worker=args.envs_per_worker,
                         config={"policy_threads": threads})

    # (where, overlap, policy_threads, sampler); sequential = the loop before issue 10.
    setups = [(where, overlap, threads, "thread")
              for where in ("in-process", "Ray 1 worker")
              if ("ray" if where.startswith("Ray") else where) in args.only
              for overlap, threads in ((False, 1), (True, 1), (True, 2))]
    if "in-process" in args.only:  # `safex train`'s default: workers in a child process
        setups += [("in-process", True, threads, "process") for threads in (1, 2)]
    rows: list[tuple[str, tuple[float, dict[str, float]]]] = []
    sample = sampling_only(spec(1), args.epochs)
    if any(where != "in-process" for where, *_ in setups) or "ray2" in args.only:
        init_local_ray()
    for where, overlap, threads, sampler in setups:
        name = (f"{where}, {'overlapped' if overlap else 'sequential'}"
                + (", process sampler" if sampler == "process" else "")
                + (f", policy_threads {threads}" if threads > 1 else ""))

        def make(where: str = where, overlap: bool = overlap, threads: int = threads,
                 sampler: str = sampler) -> Any:
            if where == "in-process":
                return TrialRunner(spec(1, threads), overlap=overlap, sampler=sampler)
            return RayTrialRunner(spec(1, threads), 1.0, 1.0, overlap=overlap)

        rows.append((name, measure(make, args.epochs)))
    if "ray2" in args.only:
        rows.append(("Ray 2 workers, overlapped",
                     measure(lambda: RayTrialRunner(spec(2), 0.5, 0.75), args.epochs)))
    if ray.is_initialized():
        ray.shutdown()
    print(f"PPO-Lagrangian, PointGoal1, (256, 256), {args.steps_per_epoch} steps/epoch, "
          f"{args.envs_per_worker} envs per worker")
    print(f"sampling only (1 worker): {sample:.0f} steps/s, "
          f"{args.steps_per_epoch / sample:.2f} s per epoch")
    print(f"{'setup':<64}{'steps/s':>9}{'/ sampling':>11}{'sample s':>10}{'update s':>10}"
          f"{'fit s':>8}{'epoch s':>9}")
    for name, (rate, parts) in rows:
        print(f"{name:<64}{rate:>9.0f}{rate / sample:>11.2f}"
              + "".join(f"{parts[key]:>{w}.2f}" for key, w in zip(PARTS, (10, 10, 8, 9),
                                                                   strict=True)))
    local = {name: rate for name, (rate, _) in rows}
    if "in-process, overlapped" in local and "Ray 1 worker, overlapped" in local:
        print("Ray overhead (1 worker vs in-process, overlapped): "
              f"{1 - local['Ray 1 worker, overlapped'] / local['in-process, overlapped']:+.1%}")


if __name__ == "__main__":
    main()
