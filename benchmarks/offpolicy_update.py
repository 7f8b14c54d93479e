"""Seconds per gradient step of every off-policy key at its defaults, on one core.

An off-policy trial's cost is mostly its learner's gradient steps (update_to_data per env
step), so this is the figure the sweep estimator needs (`safex.orchestration.estimate`) and
the one to compare with other libraries. Each key: a PointGoal1-shaped problem (60-dim
observation, 2-dim action), the default networks (256, 256) and batch 256, a buffer of
random transitions, `--updates` timed steps after 20 untimed ones.

Run: `python benchmarks/offpolicy_update.py [--updates 200] [--out FILE]`; it prints a table
and writes JSON with the command, commit, date and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np
import torch

import provenance
from safex.algorithms import available, get_entry
from safex.core.replay import ReplayBuffer
from safex.core.types import EnvShape
from safex.learners import make_learner

OBS, ACT = 60, 2


def time_key(key: str, updates: int) -> float:
    """Mean seconds per gradient step of `key` (one torch thread)."""
    shape = EnvShape(OBS, "box", ACT, action_bounds=((-1.0,) * ACT, (1.0,) * ACT))
    learner = make_learner(key, shape, 0, config={"replay_size": 20_000, "warmup_steps": 0},
                           batch_size=1000)
    rng = np.random.default_rng(0)
    buffer: ReplayBuffer = learner.buffer
    n = 10_000
    buffer.add(rng.normal(size=(n, OBS)).astype(np.float32),
               rng.uniform(-1, 1, size=(n, ACT)).astype(np.float32),
               rng.normal(size=n).astype(np.float32),
               (rng.uniform(size=n) < 0.1).astype(np.float32),
               rng.normal(size=(n, OBS)).astype(np.float32), np.zeros(n, np.float32))
    learner.algorithm.train(buffer, 20)
    start = time.perf_counter()
    learner.algorithm.train(buffer, updates)
    return (time.perf_counter() - start) / updates


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--out", type=pathlib.Path,
                        default=pathlib.Path(__file__).parent / "results" /
                        "offpolicy_update.json")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    keys = [k for k in available() if get_entry(k).family.startswith("off-policy")]
    record = provenance.header(argv)
    rows = {}
    for key in keys:
        rows[key] = time_key(key, args.updates)
        print(f"{key:18s} {1000 * rows[key]:7.2f} ms/step  "
              f"{rows[key] * 1e6 / 3600:6.2f} h per 1M steps at update_to_data 1", flush=True)
    record.update(problem={"obs_dim": OBS, "action_dim": ACT, "hidden_sizes": [256, 256],
                           "batch_size": 256, "torch_threads": 1,
                           "timed_updates": args.updates},
                  seconds_per_update=rows)
    provenance.finish(record)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
