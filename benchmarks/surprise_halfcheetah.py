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
``--variants`` gives, all seeds of one variant before the next, or exactly the
``--trials`` listed (``surprisal:2 naive:0``); ``--summarize FILE...`` prints the table of
earlier runs' progress files without training.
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


def from_progress(paths: list[pathlib.Path]) -> list[dict[str, Any]]:
    """Trials rebuilt from `--progress` files (several runs of the script may feed one)."""
    trials: dict[tuple[str, int], dict[str, Any]] = {}
    for path in paths:
        for line in path.read_text().splitlines():
            row = json.loads(line)
            t = trials.setdefault((row["variant"], row["seed"]), {
                "variant": row["variant"], "seed": row["seed"], "iterations": {}})
            t["iterations"][row["iteration"]] = row
    out = []
    for t in trials.values():
        rows = [t["iterations"][i] for i in sorted(t["iterations"])]
        out.append({"variant": t["variant"], "seed": t["seed"],
                    **{key: [r[field] for r in rows] for key, field in (
                        ("returns", "return"), ("seconds", "seconds"),
                        ("cpu_seconds", "cpu_seconds"), ("bonus_raw_mean", "bonus_raw_mean"))}})
    return sorted(out, key=lambda r: (r["variant"], r["seed"]))


def summarize(results: list[dict[str, Any]], asked: int | None) -> None:
    """The figure-3.1 table over the iterations every trial reached, and the bonus's cost."""
    variants = [v for v in ("naive", "surprisal") if any(r["variant"] == v for r in results)]
    by = {v: [r for r in results if r["variant"] == v] for v in variants}
    reached = min(len(r["returns"]) for r in results)
    print(f"sparse HalfCheetah, TRPO, {reached} iterations of 5,000 reached by every trial "
          f"(asked {asked or 'see the runs'}; per trial "
          f"{[(r['variant'], r['seed'], len(r['returns'])) for r in results]})")
    print(f"{'iter':>5}" + "".join(f"  {v + ' median [IQR]':>26}" for v in variants))
    for i in range(0, reached, max(1, reached // 12)):
        cells = []
        for v in variants:
            q1, med, q3 = np.percentile([r["returns"][i] for r in by[v]], [25, 50, 75])
            cells.append(f"{med:8.2f} [{q1:7.2f}, {q3:7.2f}]")
        print(f"{i + 1:>5}" + "".join(f"  {c:>26}" for c in cells))
    for v in variants:
        finals = [statistics.fmean(r["returns"][max(0, reached - 5):reached]) for r in by[v]]
        above = [next((i + 1 for i, x in enumerate(r["returns"]) if x > 0), None)
                 for r in by[v]]
        medians = np.median([r["returns"][:reached] for r in by[v]], axis=0)
        first_median = next((i + 1 for i, x in enumerate(medians) if x > 0), None)
        print(f"{v}: final (iterations {max(1, reached - 4)}-{reached}) median "
              f"{statistics.median(finals):.2f}, per seed {[round(f, 2) for f in finals]}, "
              f"best iteration per seed {[round(max(r['returns']), 2) for r in by[v]]}, "
              f"first return > 0 per seed {above}, first iteration with median > 0: "
              f"{first_median}, iterations with median > 0: {int((medians > 0).sum())}")
    if len(variants) == 2:
        for unit, key in (("wall", "seconds"), ("CPU", "cpu_seconds")):
            naive = statistics.median(x for r in by["naive"] for x in r[key][1:])
            bonus = statistics.median(x for r in by["surprisal"] for x in r[key][1:])
            print(f"{unit} seconds per iteration: naive {naive:.2f}, surprisal {bonus:.2f} "
                  f"(bonus {(bonus - naive) / bonus:+.0%} of an iteration)")


def parse_trial(text: str) -> tuple[str, int]:
    variant, sep, seed = text.partition(":")
    if not sep or variant not in ("naive", "surprisal") or not seed.isdigit():
        raise argparse.ArgumentTypeError(f"expected naive:SEED or surprisal:SEED, got {text!r}")
    return variant, int(seed)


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
    parser.add_argument("--trials", nargs="+", type=parse_trial, default=None,
                        metavar="VARIANT:SEED", help="run exactly these trials, in this order")
    parser.add_argument("--jobs", type=int, default=2, help="trials at a time")
    parser.add_argument("--summarize", nargs="+", type=pathlib.Path, default=None,
                        metavar="PROGRESS", help="train nothing: print the table of these "
                        "--progress files")
    args = parser.parse_args()
    if args.summarize:
        summarize(from_progress(args.summarize), None)
        return
    if sorted(args.variants) != ["naive", "surprisal"]:
        parser.error("--variants takes naive and surprisal, in either order")
    progress = None if args.progress is None else str(args.progress)
    if args.trials:
        order = [(s, v) for v, s in args.trials]
    elif args.variants == ["naive", "surprisal"]:
        order = [(s, v) for s in range(args.seeds) for v in args.variants]
    else:
        order = [(s, v) for v in args.variants for s in range(args.seeds)]
    jobs = [(v, s, args.iterations, args.trial_minutes, progress) for s, v in order]
    with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
        results = pool.map(run, jobs, chunksize=1)
    if args.out is not None:
        args.out.write_text(json.dumps({"iterations": args.iterations, "seeds": args.seeds,
                                        "trial_minutes": args.trial_minutes,
                                        "trials": results}, indent=1))
    summarize(results, args.iterations)


if __name__ == "__main__":
    main()
