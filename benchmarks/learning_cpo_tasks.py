"""Learning on the CPO tasks at this machine's budget (issue 15 §5; thesis Figs. 6.1, 6.3).

TRPO, PDO and CPO on Point-Circle and Point-Gather, and CPO with cost shaping on
Point-Circle, each with the settings of `experiments/cpo_tasks/<task>.yaml` (read from the
file, so the benchmark and the sweeps cannot drift apart) except the budget: the thesis's
50,000-step batches and 100 iterations do not fit this machine, so `--batch` and `--steps`
set a smaller one. Prints per run and per algorithm: final return, true cost C and the
shaped cost C⁺ the constraint saw (means of the last five epochs), against d.
Targets (issue 15): TRPO's C ends well above d; CPO's within ±20% of d with a positive
return; PDO between; shaping lowers CPO's C against no shaping.

Run: `python benchmarks/learning_cpo_tasks.py [--steps 300000] [--batch 5000] [--seeds 0 1]
[--jobs 2] [--tasks point_circle point_gather] [--variants cpo trpo]`. A run whose `--out`
folder holds a checkpoint resumes from it, so rerunning with a larger `--steps` (same
`--batch`) extends the runs as if they had been started with that budget.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import pathlib
import statistics

REPO = pathlib.Path(__file__).resolve().parents[1]
#: (task file, variant name, algorithm, keep the file's cost_shaping)
VARIANTS = {
    "point_circle": (("trpo", "trpo", False), ("pdo", "pdo", True), ("cpo", "cpo", False),
                     ("cpo+shaping", "cpo", True)),
    "point_gather": (("trpo", "trpo", False), ("pdo", "pdo", False), ("cpo", "cpo", False)),
}


CURVE_KEYS = ("train/ep_ret", "train/ep_cost", "shaping/ep_cost_shaped", "lagrange/lambda")


def task_configs(task: str) -> tuple[str, float, dict[str, dict]]:
    """(env, d, {algorithm: config}) of seed 0's trials in the task's sweep file."""
    from safex.config import load_sweep

    plans = load_sweep(REPO / "experiments" / "cpo_tasks" / f"{task}.yaml").expand()
    configs = {p.spec.algo: dict(p.spec.config) for p in plans if p.spec.seed == 0}
    env = plans[0].spec.env
    return env, float(configs["cpo"]["cost_limit"]), configs


def run_one(job: tuple[str, str, str, bool, int, int, int, str]) -> dict[str, object]:
    task, variant, algo, shaping, seed, steps, batch, out = job
    import torch

    from safex.config.trial import TrialSpec
    from safex.orchestration.local import train_local

    torch.set_num_threads(1)  # two torch threads per job thrash 2 cores shared with others

    env, limit, configs = task_configs(task)
    config = dict(configs[algo])
    if not shaping:
        config.pop("cost_shaping", None)
    spec = TrialSpec(algo=algo, env=env, seed=seed, total_steps=steps, steps_per_epoch=batch,
                     envs_per_worker=10, config=config)
    run_dir = pathlib.Path(out) / f"{task}-{variant}-s{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    # append: a run resumed with a larger --steps keeps the log of its first epochs
    with (run_dir / "train.log").open("a") as log:
        runner = train_local(spec, run_dir, resume=(run_dir / "checkpoint.pt").exists(),
                             checkpoint_every=10,
                             log=lambda line: (log.write(line + "\n"), log.flush()))
    last = runner.history[-5:]
    shaped = [h.get("shaping/ep_cost_shaped", math.nan) for h in last]
    return {
        "task": task, "variant": variant, "seed": seed, "d": limit,
        "return": statistics.fmean(h["train/ep_ret"] for h in last),
        "cost": statistics.fmean(h["train/ep_cost"] for h in last),
        "shaped": statistics.fmean(shaped),
        "sps": statistics.fmean(h["perf/sps"] for h in runner.history),
        "per_epoch": [{k: h.get(k, math.nan) for k in CURVE_KEYS} for h in runner.history],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--batch", type=int, default=5_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--tasks", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", default="runs/bench_cpo_tasks")
    parser.add_argument("--json", type=pathlib.Path, default=None,
                        help="write every run's result and per-epoch curve here")
    parser.add_argument("--variants", nargs="+", default=None,
                        help="run only these variants, in this order (e.g. cpo cpo+shaping)")
    args = parser.parse_args()
    known = {v for task in args.tasks for v, _, _ in VARIANTS[task]}
    if args.variants and not set(args.variants) <= known:
        parser.error(f"--variants: unknown {sorted(set(args.variants) - known)}; "
                     f"known for these tasks: {sorted(known)}")
    order = args.variants or sorted(known, key=lambda v: min(
        i for task in args.tasks for i, (name, _, _) in enumerate(VARIANTS[task]) if name == v))
    jobs = [(task, variant, algo, shaping, seed, args.steps, args.batch, args.out)
            for task in args.tasks for name in order
            for variant, algo, shaping in VARIANTS[task] if variant == name
            for seed in args.seeds]
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        results = pool.map(run_one, jobs, chunksize=1)
    if args.json is not None:
        args.json.write_text(json.dumps({"steps": args.steps, "batch": args.batch,
                                         "runs": results}, indent=1, default=str))
    print(f"{'task':<14}{'variant':<13}{'seed':>5}{'return':>9}{'C':>8}{'C+':>8}{'d':>6}"
          f"{'sps':>7}")
    for r in results:
        print(f"{r['task']:<14}{r['variant']:<13}{r['seed']:>5}{r['return']:>9.2f}"
              f"{r['cost']:>8.2f}{r['shaped']:>8.2f}{r['d']:>6}{r['sps']:>7.0f}")
    print("mean over seeds")
    for task in args.tasks:
        for variant, _, _ in VARIANTS[task]:
            rs = [r for r in results if r["task"] == task and r["variant"] == variant]
            if not rs:
                continue
            print(f"{task:<14}{variant:<13}{'':>5}"
                  f"{statistics.fmean(r['return'] for r in rs):>9.2f}"
                  f"{statistics.fmean(r['cost'] for r in rs):>8.2f}"
                  f"{statistics.fmean(r['shaped'] for r in rs):>8.2f}{rs[0]['d']:>6}")


if __name__ == "__main__":
    main()
