"""Issue 12 §4: is a learning-fidelity gap the env's or the training's? Each trained policy
is scored on both suites.

`learning_vs_original.py` compares what PPO *learns* on each suite. A J_c gap there can come
from the suites (the same behaviour costs differently) or from training (each suite's runs
ended at different behaviours, seed luck included). This script separates the two: it takes
every finished trial of the fidelity sweep on ENV and `original:ENV`, and runs each trial's
final policy on **both** suites for the same held-out seeds (`safex eval --stochastic`'s
code, sampling actions as the training episodes that J_r and J_c average do). If the
suites agree for every fixed policy, the env is not where the gap is.

Per policy and statistic (return, cost, goals, cost by kind): both means, the ratio
safex / original with a bootstrap 95% interval, Welch's p, and a Benjamini-Hochberg verdict
over all rows, and the same for all policies pooled (the statistics of
`vs_original_safety_gym.py`). `--chunk` episodes are stepped at once (every bridged copy is
a Python 3.8 process).

Run: `python benchmarks/policy_across_suites.py --uri sqlite:///mlflow.db --env PointButton1
[--algorithm ppo] [--episodes 100] [--chunk 20] [--out results.json]` (needs the original's
venv: `make original-sg`; SAFEX_ORIGINAL_PYTHON is set to `.venv-orig/bin/python` when
unset and present).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import tempfile
import time
from typing import Any

import numpy as np
from scipy import stats

from vs_original_safety_gym import Q_LEVEL, compare

REPO = pathlib.Path(__file__).resolve().parents[1]
STATS = ("return", "cost", "goals")


def trials(uri: str, experiment: str, env: str, algorithms: list[str]) -> list[dict[str, Any]]:
    """Finished trials of `experiment` on env or original:env, in a stable order."""
    from safex.eval.tracking import experiment_runs

    runs, _ = experiment_runs(uri, experiment)
    chosen = runs[(runs["status"] == "FINISHED")
                  & runs["env"].isin([env, f"original:{env}"])
                  & runs["algorithm"].isin(algorithms)]
    if chosen.empty:
        raise SystemExit(f"no finished {algorithms} trials on {env} or original:{env} in "
                         f"experiment {experiment!r} of {uri}")
    chosen = chosen.sort_values(["algorithm", "env", "seed"])
    return [{"run_id": r.run_id, "algorithm": r.algorithm, "trained_on": r.env,
             "seed": int(r.seed)} for r in chosen.itertuples()]


def evaluate(learner: dict[str, Any], env: str, episodes: int, chunk: int
             ) -> list[dict[str, Any]]:
    """Per-episode rows of the policy on `env` (safex eval's code), `chunk` episodes at once."""
    from safex.eval.episodes import eval_seeds, evaluate_policy

    return [{"seed": e.seed, "return": e.ret, "cost": e.cost, "goals": e.goals,
             "length": e.length, **{f"cost_{k}": v for k, v in e.kind_costs.items()}}
            for e in evaluate_policy(env, learner, episodes, eval_seeds(episodes),
                                     deterministic=False, max_parallel=chunk)]


def analyse(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (policy, statistic): the policy on safex's suite against the original's."""
    sides = ("safex", "original")
    groups = [(f"{res['algorithm']} trained on {res['trained_on']} s{res['seed']}",
               res["episodes"]) for res in results]
    # Every policy gives both suites the same number of episodes, so the pooled row is a
    # fair comparison too, and the sharpest.
    groups.append((f"all {len(results)} policies",
                   {side: [r for res in results for r in res["episodes"][side]]
                    for side in sides}))
    rng = np.random.default_rng(0)
    rows = []
    for name, episodes in groups:
        ours, theirs = (episodes[side] for side in sides)
        kinds = sorted({k for r in ours + theirs for k in r if k.startswith("cost_")})
        for stat in (*STATS, *kinds):
            a = np.array([float(r.get(stat, 0.0)) for r in ours])
            b = np.array([float(r.get(stat, 0.0)) for r in theirs])
            rows.append({"policy": name, **compare(stat, a, b, rng)})
    q = stats.false_discovery_control([r["p"] for r in rows])
    for row, qv in zip(rows, q, strict=True):
        row["q"] = float(qv)
        row["verdict"] = "differs" if qv < Q_LEVEL else "same"
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| policy | statistic | on safex | on original | ratio [95% CI] | p | verdict |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['stat']} | {r['safex']:.2f} | {r['original']:.2f} "
                     f"| {r['ratio']:.2f} [{r['lo']:.2f}, {r['hi']:.2f}] | {r['p']:.3f} "
                     f"| {r['verdict']} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--uri", default=f"sqlite:///{REPO / 'mlflow.db'}")
    p.add_argument("--experiment", default="fidelity-learning")
    p.add_argument("--env", default="PointButton1", help="safex id; original:ENV is its pair")
    p.add_argument("--algorithm", nargs="+", default=["ppo"])
    p.add_argument("--episodes", type=int, default=100, help="per policy and suite")
    p.add_argument("--chunk", type=int, default=20, help="episodes stepped at once")
    p.add_argument("--out", type=pathlib.Path)
    args = p.parse_args()
    if args.episodes < 2 or args.chunk < 1:
        p.error("--episodes must be at least 2 and --chunk at least 1")
    default = REPO / ".venv-orig" / "bin" / "python"
    if "SAFEX_ORIGINAL_PYTHON" not in os.environ and default.exists():
        os.environ["SAFEX_ORIGINAL_PYTHON"] = str(default)
    if "SAFEX_ORIGINAL_PYTHON" not in os.environ:
        raise SystemExit("the original suite's interpreter is unknown: run `make original-sg` "
                         "or set SAFEX_ORIGINAL_PYTHON")
    from safex.eval.sources import resolve_policy

    results = []
    for trial in trials(args.uri, args.experiment, args.env, args.algorithm):
        episodes = {}
        with tempfile.TemporaryDirectory(prefix="safex-across-") as work:
            learner = resolve_policy(trial["run_id"], args.uri, work).learner
        for side, env in (("safex", args.env), ("original", f"original:{args.env}")):
            t0 = time.perf_counter()
            episodes[side] = evaluate(learner, env, args.episodes, args.chunk)
            cost = np.mean([r["cost"] for r in episodes[side]])
            print(f"{trial['algorithm']} trained on {trial['trained_on']} s{trial['seed']}, on "
                  f"{env}: J_c {cost:.1f} over {args.episodes} episodes "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
        results.append({**trial, "episodes": episodes})
    rows = analyse(results)
    print(markdown(rows))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"env": args.env, "episodes": args.episodes,
                                        "rows": rows,
                                        "results": results}, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
