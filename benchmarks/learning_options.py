"""VALOR with and without the context curriculum at this machine's budget (issue 17 §4;
thesis §4.5, figures 4.2 / 4.6).

What it measures: VALOR on the point task (`safex/OptionPoint-v0`, 65-step episodes) and on
reward-free HalfCheetah (`safex/OptionHalfCheetah-v0`, 250-step episodes), 2 seeds each,
with the curriculum of eq. 4.5 (K from 1 up to K_max = 64) against uniform contexts at
K = 64. Every setting but the budget is read from `experiments/options/point.yaml` and
`experiments/options/locomotion.yaml` (the `valor` trials, K = 64, curriculum on / off), so
the benchmark and the sweeps cannot drift apart: the §4.8.2 defaults (γ 0.97, Adam 10⁻³,
β 10⁻³, LSTM(64) → MLP(32) policy with 32-dim context embeddings, the bidirectional LSTM(64)
decoder over the 10 deltas of 11 spaced states), 10 envs per worker (`--envs` batches the
same paths wider: one policy call per step for all of them, 1.7x faster on HalfCheetah at
50). The thesis's budget, 1000 paths per iteration for 5000 iterations, does not fit a
2-core machine: `--paths` sets the paths per iteration (a multiple of the envs) and
`--iterations` / `--trial-minutes` the length; a trial stops at whichever comes first.

Prints, live and per trial, every iteration's K (the K its contexts were drawn from; the
curriculum's step after the iteration, `options/K`, sets the next one), E[log P_D(c|τ)]
(`options/log_p`, the decoder before that iteration's fit, on that iteration's episodes)
and decoding accuracy (`options/accuracy`, argmax of P_D = the true context); then per
trial and seed a summary: iterations reached, the first iteration sampled at K_max (if
any), the final K (after the last curriculum step), log_p and accuracy (means of the last
five iterations), and K·exp(E[log P_D]) — our own reading, not the thesis's: exp of the
variational lower bound log K + E[log P_D] on I(c; τ), an "effective number of contexts
told apart" that can be compared across different K (1 at chance, 0.86·K at the
curriculum's threshold).

Targets (issue 17 §4): with the curriculum, K reaches K_max = 64 (figure 4.6(c):
HalfCheetah reaches it inside the thesis's 5000 iterations) at a stated decoding accuracy;
without it (K = 64 uniform) learning is slower (figure 4.6(b)). The thesis's text gives no
numeric values off its figures (the extracted thesis has none), only the threshold
P_D ≈ 0.86 and the qualitative claims.

Run: `nice -n 15 python benchmarks/learning_options.py [--tasks point halfcheetah]
[--variants curriculum uniform] [--seeds 0 10] [--paths 100] [--envs 10]
[--iterations 5000] [--trial-minutes M] [--jobs 2] [--set KEY=VALUE ...] [--checkpoint-dir DIR]
[--out results.json]`. Trials run `--jobs` at a time, the curriculum and uniform trial of
one seed side by side so they meet the same load; each uses one torch thread. With
`--checkpoint-dir`, a budget longer than one sitting is run in parts: each trial is saved
every `--checkpoint-every` iterations and at its end, and a later run with the same
arguments continues it (the trial is seeded end to end, so the parts add up to the
uninterrupted run). `--report RESULTS` prints the report of a finished run's `--out` file
again, with the iteration each K was first sampled at and K·exp(E[log P_D]) per `--window`
iterations, the figures benchmarks/README quotes.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import pathlib
import statistics
import time
from typing import Any

import yaml

REPO = pathlib.Path(__file__).resolve().parents[1]
#: task → (sweep file, env id, episode length)
TASKS = {
    "point": ("point.yaml", "safex/OptionPoint-v0", 65),
    "halfcheetah": ("locomotion.yaml", "safex/OptionHalfCheetah-v0", 250),
}
K_MAX = 64
VARIANTS = ("curriculum", "uniform")


def trial_spec(task: str, curriculum: bool) -> Any:
    """The sweep file's VALOR trial on the task with K = 64 and the curriculum on / off."""
    from safex.config import load_sweep

    sweep, env, _ = TASKS[task]
    for plan in load_sweep(REPO / "experiments" / "options" / sweep).expand():
        spec = plan.spec
        if (spec.algo == "valor" and spec.env == env
                and bool(spec.config.get("curriculum", True)) == curriculum
                and int(spec.config.get("num_contexts", K_MAX)) == K_MAX):
            return spec
    raise LookupError(f"no valor trial with K={K_MAX}, curriculum={curriculum} on {env}")


def run(job: tuple[str, str, int, int, int | None, int, float, dict[str, Any], str | None,
                  int]) -> dict[str, Any]:
    import torch

    from safex.config.trial import TrialSpec
    from safex.core.checkpoint import load_checkpoint, save_checkpoint
    from safex.orchestration.trial import TrialRunner

    torch.set_num_threads(1)
    task, variant, seed, paths, envs, iterations, minutes, overrides, ckpt_dir, every = job
    base = trial_spec(task, variant == "curriculum")
    horizon = TASKS[task][2]
    envs = envs or base.envs_per_worker
    if paths % envs:
        raise ValueError(f"--paths {paths}: a multiple of {envs} envs")
    batch = paths * horizon
    spec = TrialSpec(algo=base.algo, env=base.env, seed=seed, total_steps=batch * iterations,
                     steps_per_epoch=batch, num_workers=base.num_workers,
                     envs_per_worker=envs, config={**base.config, **overrides})
    name = f"{task}/{variant}/s{seed}"
    ckpt = (pathlib.Path(ckpt_dir) / f"{task}-{variant}-s{seed}.pt"
            if ckpt_dir is not None else None)
    runner = TrialRunner(spec)
    rows: list[dict[str, float]] = []
    wall0 = cpu_before = 0.0
    if ckpt is not None and ckpt.exists():
        saved = load_checkpoint(ckpt)
        runner.load_state_dict(saved["trial"])  # refuses a checkpoint of another trial
        rows = [dict(r) for r in saved["rows"]]
        wall0, cpu_before = float(saved["wall_s"]), float(saved["cpu_s"])
        print(f"{name:<26} resumed {ckpt} at iteration {len(rows)}", flush=True)
    start, cpu0 = time.monotonic(), time.process_time()

    def wall_s() -> float:  # over all parts of the trial
        return wall0 + time.monotonic() - start

    def cpu_s() -> float:
        return cpu_before + time.process_time() - cpu0

    def save() -> None:
        if ckpt is not None:
            save_checkpoint(ckpt, {"trial": runner.state_dict(), "rows": rows,
                                   "wall_s": wall_s(), "cpu_s": cpu_s()})

    k = float(runner.learner.algorithm.k)  # the K this iteration samples its contexts from
    try:
        while not runner.done and time.monotonic() - start < 60.0 * minutes:
            m = runner.run_epoch()
            row = {"K": k, "K_next": m["options/K"], "log_p": m["options/log_p"],
                   "accuracy": m["options/accuracy"], "epoch_s": m["perf/epoch_s"],
                   "wall_s": wall_s()}
            rows.append(row)
            k = m["options/K"]
            print(f"{name:<26} it {len(rows):>5}  K {int(row['K']):>2}  "
                  f"log_p {row['log_p']:8.3f}  acc {row['accuracy']:.3f}  "
                  f"{row['epoch_s']:5.2f} s", flush=True)
            if len(rows) % every == 0:
                save()
        if len(rows) % every:  # the last iterations since the periodic save
            save()
    finally:
        runner.shutdown()
    return {"task": task, "variant": variant, "seed": seed, "paths": paths, "envs": envs,
            "config": {**base.config, **overrides}, "rows": rows,
            "wall_s": wall_s(), "cpu_s": cpu_s()}


def with_rows(trial: dict[str, Any]) -> dict[str, Any]:
    """A trial as `--out` writes it: a stored record may keep its rows as columns
    (`{"columns": {"K": [...], ...}}`, a third of the size), which this turns back."""
    if "columns" not in trial:
        return trial
    columns = trial.pop("columns")
    trial["rows"] = [dict(zip(columns, values, strict=True))
                     for values in zip(*columns.values(), strict=True)]
    return trial


def told_apart(rows: list[dict[str, float]]) -> float:
    """Mean K·exp(E[log P_D]) over the rows: the contexts the decoder tells apart."""
    return statistics.fmean(r["K"] * math.exp(r["log_p"]) for r in rows)


def summarise(r: dict[str, Any]) -> dict[str, Any]:
    rows = r["rows"]
    last = rows[-5:]
    log_p = statistics.fmean(x["log_p"] for x in last)
    reached = next((i + 1 for i, x in enumerate(rows) if x["K"] >= K_MAX), None)
    return {"iterations": len(rows), "K": last[-1]["K_next"], "K_max_at": reached,
            "log_p": log_p, "accuracy": statistics.fmean(x["accuracy"] for x in last),
            "effective": told_apart(last),
            "s_per_it": statistics.median(x["epoch_s"] for x in rows[1:] or rows),
            "wall_min": r["wall_s"] / 60, "cpu_min": r["cpu_s"] / 60}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 10])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--paths", type=int, default=100, help="paths per iteration")
    parser.add_argument("--envs", type=int, default=None, metavar="N",
                        help="envs the worker steps at once (default: the sweep file's, 10); "
                             "the same paths, batched wider: --envs equal to --paths samples "
                             "each iteration in one episode-long chunk")
    parser.add_argument("--iterations", type=int, default=5000)
    parser.add_argument("--trial-minutes", type=float, default=float("inf"),
                        help="stop each trial after this wall time (default: no limit)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a setting of the sweep's trial (YAML value), e.g. "
                             "decoder_steps=10; repeatable")
    parser.add_argument("--out", type=pathlib.Path, default=None,
                        help="write every trial's per-iteration K, log_p, accuracy here")
    parser.add_argument("--checkpoint-dir", default=None,
                        help="save each trial here (TASK-VARIANT-sSEED.pt) and continue it "
                             "from there when the file exists: --iterations is the total, "
                             "--trial-minutes this run's share")
    parser.add_argument("--checkpoint-every", type=int, default=10, metavar="N",
                        help="iterations between checkpoints (default 10)")
    parser.add_argument("--window", type=int, default=50, metavar="N",
                        help="iterations per window of the report's K·e^logp means")
    parser.add_argument("--report", type=pathlib.Path, default=None, metavar="RESULTS",
                        help="print the report of a results file written by --out; run nothing")
    args = parser.parse_args()
    if args.window < 1:
        parser.error(f"--window {args.window}: must be >= 1")
    if args.report is not None:
        try:
            results = [with_rows(t) for t in json.loads(args.report.read_text())["trials"]]
        except (OSError, ValueError, KeyError) as err:
            parser.error(f"--report {args.report}: not a results file of --out ({err})")
        print_report(results, args.window)
        return
    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key:
            parser.error(f"--set {item!r}: expected KEY=VALUE")
        overrides[key] = yaml.safe_load(value)
    if args.checkpoint_every < 1:
        parser.error(f"--checkpoint-every {args.checkpoint_every}: must be >= 1")
    if args.envs is not None and (args.envs < 1 or args.paths % args.envs):
        parser.error(f"--envs {args.envs}: must divide --paths {args.paths}")
    jobs = [(task, variant, seed, args.paths, args.envs, args.iterations, args.trial_minutes,
             overrides, args.checkpoint_dir, args.checkpoint_every)
            for task in args.tasks for seed in args.seeds for variant in args.variants]
    if args.out is not None:  # fail now, not after the first trial's hours
        args.out.parent.mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any]] = []
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        # Written after every trial: hours of runs are not lost to a later one's failure.
        for result in pool.imap_unordered(run, jobs, chunksize=1):
            results.append(result)
            if args.out is not None:
                args.out.write_text(json.dumps({
                    "args": {k: str(v) for k, v in vars(args).items()},
                    "trials": results}, indent=1))
    print_report(results, args.window)


def stages(rows: list[dict[str, float]]) -> list[tuple[int, int]]:
    """(first iteration sampled at K, K) for each K the trial's contexts were drawn from."""
    out: list[tuple[int, int]] = []
    for i, row in enumerate(rows):
        if not out or int(row["K"]) != out[-1][1]:
            out.append((i + 1, int(row["K"])))
    return out


def windows(rows: list[dict[str, float]], size: int) -> list[tuple[int, int, float]]:
    """(first, last iteration, mean K·e^E[log P_D]) over consecutive windows of `size`."""
    return [(i + 1, min(i + size, len(rows)), told_apart(rows[i:i + size]))
            for i in range(0, len(rows), size)]


def print_report(results: list[dict[str, Any]], window: int) -> None:
    """Per task: a sampled learning curve, per trial its summary, the iteration each K was
    first sampled at and the contexts told apart per window, then the means over seeds."""
    for task in dict.fromkeys(r["task"] for r in results):
        trials = sorted((r for r in results if r["task"] == task),
                        key=lambda r: (VARIANTS.index(r["variant"]), r["seed"]))
        paths, envs = trials[0]["paths"], trials[0].get("envs", 10)  # older files: 10
        print(f"\n{TASKS[task][1]}, VALOR, {paths} paths per iteration "
              f"({paths * TASKS[task][2]:,} steps) on {envs} envs, settings of experiments/options/"
              f"{TASKS[task][0]} and overrides: {trials[0]['config']}")
        reached = min(len(r["rows"]) for r in trials)
        step = max(1, reached // 15)
        header = "  ".join(f"{r['variant'][:4]}/s{r['seed']:<3} K  log_p   acc"
                           for r in trials)
        print(f"{'iter':>5}  {header}")
        for i in sorted({*range(0, reached, step), reached - 1}):
            cells = "  ".join(f"{'':>9}{int(r['rows'][i]['K']):>2} {r['rows'][i]['log_p']:6.2f} "
                              f"{r['rows'][i]['accuracy']:.2f}" for r in trials)
            print(f"{i + 1:>5}  {cells}")
        print(f"{'variant':<11}{'seed':>5}{'iters':>7}{'K':>4}{'K=64 at':>9}{'log_p':>8}"
              f"{'acc':>7}{'K·e^logp':>10}{'s/it':>7}{'wall min':>9}{'cpu min':>8}")
        for r in trials:
            s = summarise(r)
            print(f"{r['variant']:<11}{r['seed']:>5}{s['iterations']:>7}{int(s['K']):>4}"
                  f"{s['K_max_at'] or '-':>9}{s['log_p']:>8.3f}{s['accuracy']:>7.3f}"
                  f"{s['effective']:>10.2f}{s['s_per_it']:>7.2f}{s['wall_min']:>9.1f}"
                  f"{s['cpu_min']:>8.1f}")
        for r in trials:
            rows = r["rows"]
            last = rows[-100:]
            print(f"{r['variant']}/s{r['seed']}: K (first iteration at it) "
                  + ", ".join(f"{k} ({i})" for i, k in stages(rows))
                  + f"; accuracy over the last {len(last)}: "
                  f"{statistics.fmean(x['accuracy'] for x in last):.2f}")
            print(f"  K·e^logp per {window} iterations: " + " ".join(
                f"{a}-{b}:{e:.1f}" for a, b, e in windows(rows, window)))
        for variant in dict.fromkeys(r["variant"] for r in trials):
            ss = [summarise(r) for r in trials if r["variant"] == variant]
            print(f"{variant:<11} mean over seeds: K {statistics.fmean(s['K'] for s in ss):.1f}"
                  f", log_p {statistics.fmean(s['log_p'] for s in ss):.3f}, accuracy "
                  f"{statistics.fmean(s['accuracy'] for s in ss):.3f}, K·e^logp "
                  f"{statistics.fmean(s['effective'] for s in ss):.2f}")


if __name__ == "__main__":
    main()
