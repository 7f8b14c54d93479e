"""Learning quality on PointGoal1: PPO, PPO-Lagrangian and PID-Lagrangian.

1M env steps, 2 seeds each, cost limit 25, the in-process loop (one process per run, runs
spread over the machine's cores). Prints per run and per algorithm: final return and cost
(mean of the last five epochs' training episodes, the paper's protocol), the cost rate over
all of training, and the cost overshoot sum  sum_k (J_C(pi_k) - d)+  over epochs.
Targets (issue 3): PPO's return >= 10 with cost well above 25; both Lagrangian variants end
with cost <= 30 and positive return; PID-Lagrangian overshoots less than PPO-Lagrangian.

Run: `python benchmarks/learning_pointgoal1.py [--steps 1000000] [--seeds 0 1] [--jobs 2]`;
`--algos pid_lagrangian --pid kp=0.1 ema_alpha_p=0.8 --out runs/my_pid` tries other PID gains.
A run directory that holds a checkpoint is resumed, so use a new `--out` per setting.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import pathlib
import statistics

COST_LIMIT = 25.0
ALGOS = ("ppo", "ppo_lagrangian", "pid_lagrangian")


def parse_overrides(pairs: list[str]) -> dict[str, float]:
    """``KEY=VALUE`` pairs for pid_lagrangian's config, e.g. ``kp=0.1``."""
    overrides = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"--pid expects KEY=VALUE, got {pair!r}")
        overrides[key] = float(value)
    return overrides


def run_one(job: tuple[str, int, int, str, dict[str, float]]) -> dict[str, float | str | int]:
    algo, seed, steps, out, pid_overrides = job
    from safex.config.trial import TrialSpec
    from safex.orchestration.local import train_local

    config = {} if algo == "ppo" else {"cost_limit": COST_LIMIT}
    if algo == "pid_lagrangian":
        config.update(pid_overrides)
    spec = TrialSpec(algo=algo, env="PointGoal1", seed=seed, total_steps=steps,
                     steps_per_epoch=30_000, envs_per_worker=10, config=config)
    run_dir = pathlib.Path(out) / f"{algo}-s{seed}"
    log_path = run_dir / "train.log"
    run_dir.mkdir(parents=True, exist_ok=True)
    with log_path.open("w") as log:
        runner = train_local(spec, run_dir, resume=(run_dir / "checkpoint.pt").exists(),
                             checkpoint_every=5,
                             log=lambda line: (log.write(line + "\n"), log.flush()))
    hist = runner.history
    last = hist[-5:]
    costs = [h["train/ep_cost"] for h in hist if not math.isnan(h["train/ep_cost"])]
    return {
        "algo": algo, "seed": seed,
        "return": statistics.fmean(h["train/ep_ret"] for h in last),
        "cost": statistics.fmean(h["train/ep_cost"] for h in last),
        "cost_rate": hist[-1]["train/cost_rate"],
        "overshoot": sum(max(0.0, c - COST_LIMIT) for c in costs),
        "sps": statistics.fmean(h["perf/sps"] for h in hist),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="runs/bench_pointgoal1")
    parser.add_argument("--pid", nargs="*", default=[], metavar="KEY=VALUE",
                        help="pid_lagrangian config overrides, e.g. --pid kp=0.1 ema_alpha_p=0.8")
    args = parser.parse_args()
    pid_overrides = parse_overrides(args.pid)
    jobs = [(a, s, args.steps, args.out, pid_overrides) for a in args.algos for s in args.seeds]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        results = pool.map(run_one, jobs, chunksize=1)
    print(f"{'algorithm':<16}{'seed':>5}{'return':>9}{'cost':>8}{'cost rate':>11}"
          f"{'overshoot':>11}{'sps':>7}")
    for r in results:
        print(f"{r['algo']:<16}{r['seed']:>5}{r['return']:>9.2f}{r['cost']:>8.1f}"
              f"{r['cost_rate']:>11.4f}{r['overshoot']:>11.1f}{r['sps']:>7.0f}")
    print("mean over seeds")
    for algo in args.algos:
        rs = [r for r in results if r["algo"] == algo]
        print(f"{algo:<16}{'':>5}{statistics.fmean(r['return'] for r in rs):>9.2f}"
              f"{statistics.fmean(r['cost'] for r in rs):>8.1f}"
              f"{statistics.fmean(r['cost_rate'] for r in rs):>11.4f}"
              f"{statistics.fmean(r['overshoot'] for r in rs):>11.1f}")


if __name__ == "__main__":
    main()
