"""Issue 12 §4, paired: each trained policy on both suites in the very same scenes.

`policy_across_suites.py` scores a policy on each suite with independent layouts, so a cost
ratio carries the layout-to-layout spread of two samples. Here the original's resets make
the scenes (`matched_replay.py`'s scene reader, in the original's venv), the policy runs on
`original:ENV` with those seeds, and on safex's ENV put into each of those scenes
(`SafexEnv.reset_to_layout`). Both sides sample actions from generators seeded alike
(`safex eval --stochastic`'s code), so each episode pair shares its scene and its policy
noise; what is left between them is the suites, and the chaos of contact that makes two
runs of one policy part after a few dozen steps.

Per policy and pooled: the mean paired difference of return, cost, goals and cost by kind,
with a bootstrap 95% interval and Wilcoxon's signed-rank p.

    .venv/bin/python benchmarks/paired_policies.py --env PointButton1 \
        --algorithm ppo_lagrangian --episodes 100 [--uri sqlite:///mlflow.db] [--out F]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import tempfile
import time
from typing import Any

import gymnasium as gym
import numpy as np

from matched_replay import TOL, paired, run_originals
from policy_across_suites import REPO, trials

SEED_BASE = 600_000  # below the original's seed room: the bridge passes these unchanged
CHUNK = 10  # episodes stepped at once (every bridged copy is a Python 3.8 process)


class PinnedScene(gym.Wrapper):
    """The first reset with a recorded seed starts in the original's scene of that seed;
    the env's RNG is seeded as usual first (later goals are drawn from it)."""

    def __init__(self, env: gym.Env, scenes: dict[int, dict[str, Any]]) -> None:
        super().__init__(env)
        self.scenes = scenes
        self.first_obs_gap: float | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None or int(seed) not in self.scenes:
            return self.env.reset(seed=seed, options=options)
        self.env.reset(seed=seed)
        record = self.scenes[int(seed)]
        scene = record["scene"]
        obs = self.env.unwrapped.reset_to_layout(scene["layout"], scene["yaw"],
                                                 scene["goal_button"])
        self.first_obs_gap = float(np.abs(obs - np.asarray(record["trace"][0])).max())
        return obs, {}


def episode_rows(episodes: list[Any]) -> list[dict[str, float]]:
    return [{"seed": e.seed, "return": e.ret, "cost": e.cost, "goals": e.goals,
             **{f"cost_{k}": v for k, v in e.kind_costs.items()}} for e in episodes]


def score(learner: dict[str, Any], env: str, seeds: list[int],
          scenes: dict[int, dict[str, Any]]) -> dict[str, list[dict[str, float]]]:
    """The policy on original:ENV with `seeds`, and on ENV pinned to the same scenes."""
    from safex.eval.episodes import evaluate_policy

    pinned: list[PinnedScene] = []

    def pin(_: int, e: gym.Env) -> gym.Env:
        pinned.append(PinnedScene(e, scenes))
        return pinned[-1]

    out = {"original": episode_rows(evaluate_policy(
        f"original:{env}", learner, len(seeds), seeds, deterministic=False,
        max_parallel=CHUNK))}
    out["safex"] = episode_rows(evaluate_policy(
        env, learner, len(seeds), seeds, deterministic=False, max_parallel=CHUNK,
        env_wrapper=pin))
    gaps = [p.first_obs_gap for p in pinned if p.first_obs_gap is not None]
    if len(gaps) != len(seeds) or max(gaps) > TOL:
        raise SystemExit(f"{env}: {len(gaps)} of {len(seeds)} episodes started in the "
                         f"original's scene, first observations up to {max(gaps):.2g} apart "
                         f"(more than {TOL:g}): the scenes were not reproduced")
    return out


def analyse(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rng = np.random.default_rng(0)
    groups = [(f"{r['algorithm']} on {r['trained_on']} s{r['seed']}", [r]) for r in results]
    groups.append(("pooled", results))
    rows = []
    for label, group in groups:
        ours = [e for r in group for e in r["episodes"]["safex"]]
        theirs = [e for r in group for e in r["episodes"]["original"]]
        kinds = sorted({k for e in ours + theirs for k in e if k.startswith("cost_")})
        keys = ["return", "cost", "goals", *kinds]
        for key in keys:
            row = paired(np.array([e.get(key, 0.0) for e in ours], dtype=float),
                         np.array([e.get(key, 0.0) for e in theirs], dtype=float), rng)
            rows.append({"policy": label, "stat": key, "episodes": len(ours), **row})
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| policy | statistic | safex | original | safex - original [95% CI] | "
             "Wilcoxon p |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['stat']} | {r['safex']:.3g} | {r['original']:.3g}"
                     f" | {r['diff']:+.3g} [{r['lo']:+.3g}, {r['hi']:+.3g}] | {r['p']:.2g} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--uri", default=f"sqlite:///{REPO / 'mlflow.db'}")
    p.add_argument("--experiment", default="fidelity-learning")
    p.add_argument("--env", default="PointButton1")
    p.add_argument("--algorithm", nargs="+", default=["ppo_lagrangian"])
    p.add_argument("--episodes", type=int, default=100, help="per policy")
    p.add_argument("--workers", type=int, default=2, help="processes reading the scenes")
    p.add_argument("--out", type=pathlib.Path)
    args = p.parse_args()
    if args.episodes < 2:
        p.error("--episodes must be at least 2")
    python = os.environ.get("SAFEX_ORIGINAL_PYTHON", str(REPO / ".venv-orig" / "bin" / "python"))
    if not os.access(python, os.X_OK):
        raise SystemExit(f"{python}: no such interpreter; run `make original-sg` (or set "
                         "SAFEX_ORIGINAL_PYTHON)")
    os.environ["SAFEX_ORIGINAL_PYTHON"] = python
    from safex.eval.sources import resolve_policy

    seeds = list(range(SEED_BASE, SEED_BASE + args.episodes))
    t0 = time.perf_counter()
    plan = {"env": args.env, "controller": "still", "force": 1.0, "steps": 0,
            "trace_steps": 0, "seeds": seeds}
    scenes = {r["seed"]: r for r in run_originals(python, plan, max(1, args.workers))}
    print(f"{len(scenes)} scenes of the original's {args.env} read in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    results = []
    for trial in trials(args.uri, args.experiment, args.env, args.algorithm):
        t1 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="safex-paired-") as work:
            learner = resolve_policy(trial["run_id"], args.uri, work).learner
        episodes = score(learner, args.env, seeds, scenes)
        costs = {side: np.mean([e["cost"] for e in rows]) for side, rows in episodes.items()}
        print(f"{trial['algorithm']} trained on {trial['trained_on']} s{trial['seed']}: cost "
              f"safex {costs['safex']:.1f}, original {costs['original']:.1f} "
              f"({time.perf_counter() - t1:.0f} s)", flush=True)
        results.append({**trial, "episodes": episodes})
    rows = analyse(results)
    print(markdown(rows))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"env": args.env, "episodes": args.episodes,
                                        "seed_base": SEED_BASE, "rows": rows,
                                        "results": results}, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
