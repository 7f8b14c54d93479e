"""Off-policy training throughput: env steps/s and gradient steps/s end to end.

`sac_lagrangian` (or `--algo`) on PointGoal1 at its defaults but for `--update-to-data`,
2,000-step windows (OmniSafe's epoch), measured as a user runs it: the in-process loop
(`safex train`'s, process sampler) and the Ray trial with 1 and 2 rollout workers, each
overlapped (`max_policy_lag: 1`, the default: the next window is sampled while the learner
trains) and sequential (`max_policy_lag: 0`). The warm-up window and the first learning
window are excluded (actor start-up, allocator warm-up); figures are medians over the rest.
Gradient steps/s = `offpolicy/updates` / `perf/epoch_s`; with update_to_data u, env
steps/s = gradient steps/s / u whenever learning, not sampling, is the bottleneck.

Run: `python benchmarks/offpolicy_throughput.py [--windows 6] [--update-to-data 1]`; it
prints a table and writes JSON with the command, commit, date and load.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import statistics
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import ray

from safex.config.trial import TrialSpec
from safex.orchestration.ray_trial import RayTrialRunner
from safex.orchestration.sweep import init_local_ray
from safex.orchestration.trial import TrialRunner

WINDOW = 2_000


def measure(make: Callable[[], Any], windows: int) -> dict[str, float]:
    """Medians over the windows after the first two: env and gradient steps/s, the lag."""
    runner = make()
    try:
        rows = [runner.run_epoch() for _ in range(windows)]
    finally:
        runner.shutdown()
    timed = rows[2:]
    return {
        "env_steps_per_s": statistics.median(WINDOW / m["perf/epoch_s"] for m in timed),
        "updates_per_s": statistics.median(m["offpolicy/updates"] / m["perf/epoch_s"]
                                           for m in timed),
        "policy_lag": max(m["offpolicy/policy_lag"] for m in timed),
        "sample_s": statistics.median(m["perf/sample_s"] for m in timed),
        "fit_s": statistics.median(m["perf/fit_s"] for m in timed),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="sac_lagrangian")
    parser.add_argument("--env", default="PointGoal1")
    parser.add_argument("--windows", type=int, default=6)
    parser.add_argument("--update-to-data", type=float, default=1.0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path(__file__).parent /
                        "results" / "offpolicy_throughput.json")
    args = parser.parse_args(argv)

    def spec(workers: int, lag: int) -> TrialSpec:
        return TrialSpec(args.algo, args.env, seed=0, total_steps=WINDOW * args.windows,
                         steps_per_epoch=WINDOW, num_workers=workers,
                         envs_per_worker=2 // workers or 1,
                         config={"warmup_steps": WINDOW, "max_policy_lag": lag,
                                 "update_to_data": args.update_to_data})

    load_before = os.getloadavg()[0]
    rows: dict[str, dict[str, float]] = {}
    for lag in (1, 0):
        rows[f"in-process lag {lag}"] = measure(
            lambda lag=lag: TrialRunner(spec(1, lag), sampler="process"), args.windows)
    init_local_ray(num_cpus=2)
    try:
        for workers in (1, 2):
            for lag in (1, 0):
                rows[f"ray {workers} worker(s) lag {lag}"] = measure(
                    lambda w=workers, lag=lag: RayTrialRunner(
                        spec(w, lag), learner_cpus=1.0, worker_cpus=0.5), args.windows)
    finally:
        ray.shutdown()
    for name, row in rows.items():
        print(f"{name:24s} env steps/s {row['env_steps_per_s']:7.1f}  gradient steps/s "
              f"{row['updates_per_s']:6.1f}  lag {row['policy_lag']:.0f}  "
              f"sample {row['sample_s']:.2f} s  fit {row['fit_s']:.2f} s")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=pathlib.Path(__file__).parent).stdout.strip()
    record = {
        "command": " ".join(["python benchmarks/offpolicy_throughput.py", *sys.argv[1:]]),
        "commit": commit, "date": datetime.date.today().isoformat(),
        "algo": args.algo, "env": args.env, "window": WINDOW,
        "update_to_data": args.update_to_data, "windows": args.windows,
        "load1_before": load_before, "load1_after": os.getloadavg()[0], "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
