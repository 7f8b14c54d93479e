"""Seconds per learner update for every registered algorithm at batch 30,000.

One real batch is sampled from PointGoal1 (10 envs, untrained (256, 256) policy) and timed
as the sampling cost on one core; then a fresh learner of each algorithm updates on that
same batch. Target (issue 3): a PPO-Lagrangian update takes no longer than sampling the
same 30,000 steps.

Off-policy keys are left out (their cost is per gradient step: `offpolicy_update.py`).

Run: `python benchmarks/learner_update.py [--batch 30000] [--algos ppo cpo ...] [--out F]`;
it prints a table and writes JSON (default `results/learner_update.json`) with the command,
commit, date and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import torch

import provenance
from safex.algorithms import registry
from safex.learners import is_off_policy, make_learner
from safex.learners.learner import Learner
from safex.workers.rollout import RolloutWorker


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=30_000)
    parser.add_argument("--env", default="PointGoal1")
    parser.add_argument("--num-envs", type=int, default=10)
    parser.add_argument("--algos", nargs="+", default=None)
    parser.add_argument("--out", type=pathlib.Path,
                        default=pathlib.Path(__file__).parent / "results" / "learner_update.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    record = provenance.header()

    worker = RolloutWorker(args.env, args.num_envs, seed=0)
    worker.set_weights(make_learner("ppo", worker.shape, 0).get_weights())
    start = time.perf_counter()
    shared = worker.sample(args.batch)
    sample_s = time.perf_counter() - start
    print(f"sampling {args.batch} steps of {args.env} ({args.num_envs} envs, 1 core): "
          f"{sample_s:.2f} s ({args.batch / sample_s:.0f} steps/s)")
    print(f"{'algorithm':<22}{'update s':>9}{'policy s':>9}{'fit s':>7}{'/ sampling':>11}")
    updates: dict[str, dict[str, float]] = {}
    for algo in args.algos or [k for k in registry.available() if not is_off_policy(k)]:
        def fresh(algo: str = algo) -> Learner:
            return make_learner(algo, worker.shape, 0, batch_size=args.batch)

        traj = shared
        try:
            fresh().update([traj])  # warm-up: allocator, first-call overheads
        except (RuntimeError, ValueError, KeyError):
            # An algorithm that acts differently (a budget in the observation, a context):
            # a batch sampled with its own rollout spec.
            worker.set_weights(fresh().get_weights())
            traj = worker.sample(args.batch)
            fresh().update([traj])
        learner = fresh()
        start = time.perf_counter()
        learner.update_policy([traj])
        stepped = time.perf_counter()
        learner.fit()
        end = time.perf_counter()
        updates[algo] = {"update_s": round(end - start, 3), "policy_s": round(stepped - start, 3),
                         "fit_s": round(end - stepped, 3),
                         "own_batch": traj is not shared}
        print(f"{algo:<22}{end - start:>9.2f}{stepped - start:>9.2f}{end - stepped:>7.2f}"
              f"{(end - start) / sample_s:>11.2f}", flush=True)
    record.update(problem={"env": args.env, "num_envs": args.num_envs, "batch": args.batch,
                           "policy": "each algorithm's default network, untrained",
                           "torch_threads": 1},
                  sampling_s=round(sample_s, 3), update_s=updates)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(provenance.finish(record), indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
