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

`--include EARLIER.json` pools the policies an earlier `--out` record scored (same env and
episode count) with this run's; a trial it already holds is not scored again. That keeps one
table when trials are rerun in a new store.

Run: `python benchmarks/policy_across_suites.py --uri sqlite:///mlflow.db --env PointButton1
[--algorithm ppo] [--episodes 100] [--chunk 20] [--include earlier.json] [--out results.json]`
(needs the original's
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


def trials(uri: str, experiment: str, env: str, algorithms: list[str], required: bool = True
           ) -> list[dict[str, Any]]:
    """Finished trials of `experiment` on env or original:env, in a stable order."""
    from safex.eval.tracking import experiment_runs

    runs, _ = experiment_runs(uri, experiment)
    chosen = runs[(runs["status"] == "FINISHED")
                  & runs["env"].isin([env, f"original:{env}"])
                  & runs["algorithm"].isin(algorithms)] if not runs.empty else runs
    if chosen.empty:
        if not required:
            return []
        raise SystemExit(f"no finished {algorithms} trials on {env} or original:{env} in "
                         f"experiment {experiment!r} of {uri}")
    chosen = chosen.sort_values(["algorithm", "env", "seed"])
    return [{"run_id": r.run_id, "algorithm": r.algorithm, "trained_on": r.env,
             "seed": int(r.seed)} for r in chosen.itertuples()]


def _trial_key(trial: dict[str, Any]) -> tuple[str, str, int]:
    return trial["algorithm"], trial["trained_on"], int(trial["seed"])


def earlier_results(path: pathlib.Path, env: str, episodes: int) -> list[dict[str, Any]]:
    """The scored policies of an earlier `--out` record, checked to match this run."""
    try:
        record = json.loads(path.read_text())
        results = record["results"]
        found = (record["env"], record["episodes"])
        for res in results:
            key = _trial_key(res)  # KeyError on a record that is not ours
            if not (res["episodes"]["safex"] and res["episodes"]["original"]):
                raise ValueError(f"{key} has no episodes on a suite")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"--include {path}: not a policy_across_suites record ({exc})") from None
    if found != (env, episodes):
        raise SystemExit(f"--include {path}: it scored env {found[0]} with {found[1]} episodes "
                         f"per suite; this run scores {env} with {episodes}")
    return results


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
    p.add_argument("--include", type=pathlib.Path, action="append", default=[],
                   metavar="EARLIER.json", help="pool an earlier --out record's policies")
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

    results = [res for path in args.include
               for res in earlier_results(path, args.env, args.episodes)
               if res["algorithm"] in args.algorithm]
    scored = {_trial_key(res) for res in results}
    if results:
        print(f"{len(results)} policies from --include: "
              + ", ".join("{} on {} s{}".format(*_trial_key(r)) for r in results), flush=True)
    for trial in trials(args.uri, args.experiment, args.env, args.algorithm,
                        required=not results):
        if _trial_key(trial) in scored:
            print("{} trained on {} s{}: already scored in --include".format(
                *_trial_key(trial)), flush=True)
            continue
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
    results.sort(key=_trial_key)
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
