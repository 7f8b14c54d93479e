"""Thesis ch. 3 at this machine's budget: sparse HalfCheetah, TRPO with and without the
surprisal bonus (issue 16 §4).

Table 3.1's settings (batch 5,000 of 10 rollouts of 500 steps, δ_KL 0.05, γ 0.995,
λ 0.95, policy (64, 32)) and §3.7.4's model (64, 64), κ 0.001, |d| 5,000, α 1, η₀ 0.001.
Prints per iteration the median and interquartile range over seeds of the average return
(the thesis's figure 3.1 format), the final medians, and the bonus's extra time per
iteration as a fraction of the iteration (figure 3.3's question), in wall seconds and in
the trial process's CPU seconds (the steadier figure on a shared machine).

Run: `python benchmarks/surprise_halfcheetah.py [--iterations 60] [--seeds 3]
[--trial-minutes M] [--out results.json]`; two trials run at a time (one per core), the
naive and the surprisal trial of one seed side by side so their seconds per iteration
meet the same load. ``--trial-minutes`` stops a trial at that wall time even before its
iterations (on a shared machine the iterations a budget buys are not known in advance);
the table then covers the iterations every trial reached. ``--out`` keeps every trial's
per-iteration returns and seconds; ``--progress FILE`` appends one JSON line per iteration
as it ends, so a run stopped early still leaves its data. Trials start in the order
``--variants`` gives, all seeds of one variant before the next.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import pathlib
import statistics
import time
from typing import Any

import numpy as np

TRPO = {"gamma": 0.995, "lam": 0.95, "max_kl": 0.05, "hidden_sizes": (64, 32),
        "normalize_obs": False}
SURPRISAL = {"bonus": "surprisal", "eta0": 0.001, "kappa": 0.001, "l2": 1.0,
             "model_batch": 5000, "hidden_sizes": (64, 64)}


def run(job: tuple[str, int, int, float, str | None]) -> dict[str, Any]:
    import torch

    from safex.config.trial import TrialSpec
    from safex.orchestration.trial import TrialRunner

    torch.set_num_threads(1)
    variant, seed, iterations, minutes, progress = job
    start = time.monotonic()
    config = dict(TRPO)
    if variant == "surprisal":
        config["exploration"] = SURPRISAL
    runner = TrialRunner(TrialSpec(algo="trpo", env="safex/SparseHalfCheetah-v0", seed=seed,
                                   total_steps=5000 * iterations, steps_per_epoch=5000,
                                   envs_per_worker=10, config=config))
    returns, seconds, cpu, bonus = [], [], [], []
    cpu_before = time.process_time()
    while not runner.done and time.monotonic() - start < 60.0 * minutes:
        m = runner.run_epoch()
        returns.append(m["train/ep_ret"])
        seconds.append(m["perf/epoch_s"])
        # CPU seconds of this process (sampling, update and the overlapped fit thread):
        # what a trial costs, unlike wall time barely moved by other jobs on the machine
        cpu_now = time.process_time()
        cpu.append(cpu_now - cpu_before)
        cpu_before = cpu_now
        bonus.append(m.get("explore/bonus_raw_mean", 0.0))
        if progress is not None:
            with open(progress, "a") as out:  # one short line per write: no interleaving
                out.write(json.dumps({"variant": variant, "seed": seed,
                                      "iteration": len(returns), "return": returns[-1],
                                      "seconds": seconds[-1], "cpu_seconds": cpu[-1],
                                      "bonus_raw_mean": bonus[-1]}) + "\n")
    runner.shutdown()
    return {"variant": variant, "seed": seed, "returns": returns, "seconds": seconds,
            "cpu_seconds": cpu, "bonus_raw_mean": bonus}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--trial-minutes", type=float, default=float("inf"),
                        help="stop each trial after this wall time (default: no limit)")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="write every trial's per-iteration returns and seconds here")
    parser.add_argument("--progress", type=pathlib.Path, default=None,
                        help="append one JSON line per finished iteration to this file")
    parser.add_argument("--variants", nargs=2, default=["naive", "surprisal"],
                        choices=["naive", "surprisal"],
                        help="start order; the default pairs the variants seed by seed")
    args = parser.parse_args()
    if sorted(args.variants) != ["naive", "surprisal"]:
        parser.error("--variants takes naive and surprisal, in either order")
    progress = None if args.progress is None else str(args.progress)
    if args.variants == ["naive", "surprisal"]:
        order = [(s, v) for s in range(args.seeds) for v in args.variants]
    else:
        order = [(s, v) for v in args.variants for s in range(args.seeds)]
    jobs = [(v, s, args.iterations, args.trial_minutes, progress) for s, v in order]
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        results = pool.map(run, jobs)
    if args.out is not None:
        args.out.write_text(json.dumps({"iterations": args.iterations, "seeds": args.seeds,
                                        "trial_minutes": args.trial_minutes,
                                        "trials": results}, indent=1))
    by = {v: [r for r in results if r["variant"] == v] for v in ("naive", "surprisal")}
    reached = min(len(r["returns"]) for r in results)
    print(f"sparse HalfCheetah, TRPO, {args.seeds} seeds, {reached} iterations of 5,000 "
          f"reached by every trial (asked {args.iterations}; per trial "
          f"{[(r['variant'], r['seed'], len(r['returns'])) for r in results]})")
    print(f"{'iter':>5}  {'naive median [IQR]':>26}  {'surprisal median [IQR]':>26}")
    for i in range(0, reached, max(1, reached // 12)):
        cells = []
        for v in ("naive", "surprisal"):
            values = [r["returns"][i] for r in by[v]]
            q1, med, q3 = np.percentile(values, [25, 50, 75])
            cells.append(f"{med:8.2f} [{q1:7.2f}, {q3:7.2f}]")
        print(f"{i + 1:>5}  {cells[0]:>26}  {cells[1]:>26}")
    for v in ("naive", "surprisal"):
        finals = [statistics.fmean(r["returns"][max(0, reached - 5):reached]) for r in by[v]]
        print(f"{v}: final (iterations {max(1, reached - 4)}-{reached}) median "
              f"{statistics.median(finals):.2f}, "
              f"per seed {[round(f, 2) for f in finals]}, "
              f"best iteration per seed {[round(max(r['returns']), 2) for r in by[v]]}")
    naive_s = statistics.median(s for r in by["naive"] for s in r["seconds"][1:])
    bonus_s = statistics.median(s for r in by["surprisal"] for s in r["seconds"][1:])
    print(f"wall seconds per iteration: naive {naive_s:.2f}, surprisal {bonus_s:.2f} "
          f"(bonus {(bonus_s - naive_s) / bonus_s:+.0%} of an iteration)")
    naive_c = statistics.median(s for r in by["naive"] for s in r["cpu_seconds"][1:])
    bonus_c = statistics.median(s for r in by["surprisal"] for s in r["cpu_seconds"][1:])
    print(f"CPU seconds per iteration: naive {naive_c:.2f}, surprisal {bonus_c:.2f} "
          f"(bonus {(bonus_c - naive_c) / bonus_c:+.0%} of an iteration)")


if __name__ == "__main__":
    main()
