"""Margins of the suite's Lagrangian learning test over seeds and budgets.

`tests/learning/test_learning.py::test_lagrangian_methods_bring_cost_down_where_ppo_does_not`
trains PPO, PPO-Lagrangian and PID-Lagrangian on PointGoal1 (seed 1) and asserts that PPO's
tail cost exceeds 25, both multipliers exceed 0.5 and both constrained costs stay under
0.7 x PPO's. The suite's run time is mostly this test, so its budget should be the smallest
at which those bounds hold with room on other seeds too. This script runs the test's own
jobs (imported from the test module, so the two cannot drift) to `--steps` and, since no
schedule in a trial reads its total budget, reads every shorter budget off the same
history: at each epoch boundary, the tail cost (mean of that epoch and the two before), the
multiplier, and the ratios the test bounds.

Run: `python benchmarks/learning_test_margins.py [--seeds 1 2 3] [--steps 160000] [--jobs 2]`
(~9 CPU-minutes for the defaults).
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing as mp
import pathlib
import statistics
import sys
import time

TEST_FILE = pathlib.Path(__file__).resolve().parents[1] / "tests" / "learning" / "test_learning.py"


def _test_module():
    spec = importlib.util.spec_from_file_location("safex_learning_test", TEST_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_one(job: tuple[str, dict[str, object], int, int]) -> dict[str, object]:
    """One algorithm and seed to `steps`: per epoch, env steps, tail cost and multiplier."""
    from safex.orchestration.trial import TrialRunner

    algo, config, seed, steps = job
    test = _test_module()
    start = time.process_time()
    runner = TrialRunner(test.cost_spec(algo, config, seed=seed, steps=steps))
    while not runner.done:
        metrics = runner.run_epoch()
        print(f"  {algo} s{seed} {int(metrics['time/env_steps']):>8,} steps "
              f"{metrics['perf/epoch_s']:5.1f} s", file=sys.stderr, flush=True)
    history = runner.history
    rows = []
    for end in range(test.COST_TAIL_EPOCHS, len(history) + 1):
        tail = history[end - test.COST_TAIL_EPOCHS:end]
        rows.append({"steps": int(tail[-1]["time/env_steps"]),
                     "cost": statistics.fmean(h["train/ep_cost"] for h in tail),
                     "lambda": float(tail[-1].get("lagrange/lambda", float("nan")))})
    return {"algo": algo, "seed": seed, "rows": rows, "cpu_s": time.process_time() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--steps", type=int, default=None,
                        help="budget of each run (default: the test's)")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    test = _test_module()
    steps = args.steps or test.COST_STEPS
    jobs = [(algo, config, seed, steps) for seed in args.seeds for algo, config in test.COST_JOBS]
    print(f"{len(jobs)} runs of {steps:,} steps, {args.jobs} at a time", file=sys.stderr)
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        results = []
        for result in pool.imap_unordered(run_one, jobs):
            results.append(result)
            print(f"  done {result['algo']} s{result['seed']} ({result['cpu_s']:.0f} CPU-s)",
                  file=sys.stderr)
    by = {(r["algo"], r["seed"]): r["rows"] for r in results}
    print(f"{'steps':>8}{'seed':>5}{'ppo':>7}{'lag':>7}{'pid':>7}{'lag/ppo':>9}{'pid/ppo':>9}"
          f"{'λ lag':>7}{'λ pid':>7}  test bounds")
    for i, row in enumerate(by[("ppo", args.seeds[0])]):
        worst = 0.0
        for seed in args.seeds:
            ppo, lag, pid = (by[(a, seed)][i] for a in ("ppo", "ppo_lagrangian", "pid_lagrangian"))
            ratios = (lag["cost"] / ppo["cost"], pid["cost"] / ppo["cost"])
            holds = (ppo["cost"] > test.PPO_COST_ABOVE
                     and min(lag["lambda"], pid["lambda"]) > test.LAMBDA_ABOVE
                     and max(ratios) < test.COST_RATIO_BELOW)
            worst = max(worst, *ratios)
            print(f"{row['steps']:>8,}{seed:>5}{ppo['cost']:>7.1f}{lag['cost']:>7.1f}"
                  f"{pid['cost']:>7.1f}{ratios[0]:>9.2f}{ratios[1]:>9.2f}{lag['lambda']:>7.2f}"
                  f"{pid['lambda']:>7.2f}  {'hold' if holds else 'FAIL'}")
        print(f"{'':>8} worst ratio over seeds {worst:.2f} (bound {test.COST_RATIO_BELOW})")
    cpu = sum(r["cpu_s"] for r in results)
    print(f"CPU time: {cpu:.0f} s in all, {cpu / len(args.seeds):.0f} s per seed's three runs")


if __name__ == "__main__":
    main()
