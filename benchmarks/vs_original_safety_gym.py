"""safex against the ORIGINAL Safety Gym, statistically, on all 27 environments.

Each side runs `fidelity_probe.py` in its own process: the original under its Python 3.8 venv
(`make original-sg`; it imports nothing from safex), safex under this interpreter. The two
run at the same time on the same job list with disjoint seeds (the original 0.., safex
10,000,000..) and the same policies:

- ``layout``: resets only (the original's own layout code without the model build, which
  reproduces its real resets exactly): the first goal's distance, robot to nearest object,
  mean robot-object and pairwise distances, nearest hazard, box to goal;
- ``random``: uniform actions: cost per step by kind, mean |reward| per step, return,
  robot and box displacement per episode; Doggo torso height and upright fraction;
- ``controller`` (Point and Car): `fidelity_controllers.GoalSeeker` (Goal, Button) or
  `BoxPusher` (Push), reading only observations: return, goals, steps to the first goal,
  cost per step by kind, the share of episodes with 200 steps without progress (``stuck``)
  and the share of steps spent so (``stuck_frac``);
- ``still`` (opt-in: ``--modes still``): zero actions for whole episodes, so only the level
  moves the robot: cost per step by kind (gremlins hitting a standing robot), return and
  displacement. Lagrangian policies that barely move meet gremlins this way.

For every env and statistic: both means, safex/original with a bootstrap 95% interval
(episodes resampled within each side), Welch's t-test (Fisher's exact test for the 0/1
``stuck`` and ``cost_<kind>>0``, the share of episodes with any such cost;
Kolmogorov-Smirnov for the first goal's distance distribution) and a verdict
after Benjamini-Hochberg over all tests of the run (``differs`` at q < 0.05).

    .venv/bin/python benchmarks/vs_original_safety_gym.py [--quick] \
        [--original-python .venv-orig/bin/python]

Budget (defaults): 200 layouts, 100 random episodes of their first 250 steps, 60 controller
episodes of 1000 steps per env and side: ~35 min on the 2-core VM under moderate load (the
original rebuilds its model at every reset, 0.26 s, and runs in ``--original-workers``
processes). Random-policy statistics use the first 250 steps of each episode: both sides
alike, so the comparison holds, and 100 resets cost what 26,000 steps do.

Writes ``benchmarks/results/vs_original[_quick].jsonl`` (every job's records as it completes;
``--from-records`` re-analyses one), ``.json`` (settings, rows, records) and ``.md`` (the table).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

HERE = Path(__file__).resolve().parent
PROBE = HERE / "fidelity_probe.py"
RESULTS = HERE / "results"
ROBOTS, TASKS, LEVELS = ("Point", "Car", "Doggo"), ("Goal", "Button", "Push"), (0, 1, 2)
ALL_ENVS = [f"{r}{t}{lv}" for t in TASKS for lv in LEVELS for r in ROBOTS]
QUICK_ENVS = ["PointGoal1", "PointButton1", "PointButton2", "CarPush1", "DoggoGoal1"]
SEED_BASE = {"original": 0, "safex": 10_000_000}
MODE_SEED = {"layout": 0, "random": 100_000, "controller": 200_000, "still": 300_000}
BOOTSTRAP = 2000
Q_LEVEL = 0.05
# Statistics reported per mode (cost_* keys are added as they appear in the records).
STATS = {
    "layout": ("goal_dist", "robot_nearest", "robot_mean", "pair_mean", "pair_min",
               "hazard_nearest", "box_goal_dist"),
    "random": ("abs_reward", "return", "robot_disp", "box_disp", "torso_z", "upright",
               "goal_dist"),
    "controller": ("return", "goals", "first_goal", "stuck", "stuck_frac", "box_disp"),
    "still": ("return", "robot_disp"),
}
DEFAULT_MODES = ("controller", "layout", "random")


def make_plan(envs: list[str], episodes: int, steps: int, controller_episodes: int,
              controller_steps: int, layouts: int, doggo_steps: int,
              still_episodes: int) -> list[dict[str, Any]]:
    jobs = []
    for env in envs:
        jobs.append({"env": env, "mode": "layout", "episodes": layouts, "seed": 0})
        jobs.append({"env": env, "mode": "random", "episodes": episodes,
                     "steps": doggo_steps if env.startswith("Doggo") else steps, "seed": 0})
        if not env.startswith("Doggo"):
            jobs.append({"env": env, "mode": "controller", "episodes": controller_episodes,
                         "steps": controller_steps, "seed": 0})
        jobs.append({"env": env, "mode": "still", "episodes": still_episodes,
                     "steps": controller_steps, "seed": 0})
    return jobs


class Side:
    """One probe process and the job results it has printed so far."""

    def __init__(self, name: str, python: str, jobs: list[dict[str, Any]],
                 log: Path | None = None) -> None:
        self.name = name
        self.log = log
        self.results: list[dict[str, Any]] = []
        # Disjoint between the sides, and per env (1000 apart: episodes of two envs of one
        # robot must not share their random action sequences).
        seeded = [dict(job, seed=SEED_BASE[name] + MODE_SEED[job["mode"]]
                       + 1000 * ALL_ENVS.index(job["env"])) for job in jobs]
        env = dict(os.environ, MUJOCO_PY_FORCE_CPU="1")
        if name == "original":
            env.pop("PYTHONPATH", None)
        self.proc = subprocess.Popen([python, str(PROBE), name], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env, cwd=HERE)
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"jobs": seeded}))
        self.proc.stdin.close()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            out = json.loads(line)
            self.results.append(out)
            if self.log is not None:  # every job as it completes: a cut-short run still counts
                with self.log.open("a") as f:
                    f.write(line if line.endswith("\n") else line + "\n")
            print(f"  [{self.name:8s}] {out['env']:13s} {out['mode']:10s} "
                  f"{len(out['records']):4d} in {out['seconds']:6.1f} s", file=sys.stderr)

    def wait(self) -> None:
        code = self.proc.wait()
        self.thread.join()
        if code != 0:
            sys.exit(f"the {self.name} probe failed with exit code {code}")


# --------------------------------------------------------------------------- statistics
def bootstrap_ratio(a: np.ndarray, b: np.ndarray, rng: np.random.Generator
                    ) -> tuple[float, float]:
    """95% percentile interval of mean(a) / mean(b), resampling each side's episodes."""
    ia = rng.integers(0, len(a), (BOOTSTRAP, len(a)))
    ib = rng.integers(0, len(b), (BOOTSTRAP, len(b)))
    ma, mb = a[ia].mean(axis=1), b[ib].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = ma / mb
    ratios = ratios[np.isfinite(ratios)]
    if len(ratios) < BOOTSTRAP // 2:
        return math.nan, math.nan
    lo, hi = np.percentile(ratios, [2.5, 97.5])
    return float(lo), float(hi)


def compare(stat: str, a: np.ndarray, b: np.ndarray, rng: np.random.Generator
            ) -> dict[str, Any]:
    """Means, ratio with its interval and a two-sample p-value for one statistic."""
    row: dict[str, Any] = {"stat": stat, "n_safex": len(a), "n_original": len(b),
                           "safex": float(a.mean()), "original": float(b.mean())}
    if row["original"] == 0.0 and row["safex"] == 0.0:
        row.update(ratio=math.nan, lo=math.nan, hi=math.nan, p=1.0, test="equal (all 0)")
        return row
    row["ratio"] = row["safex"] / row["original"] if row["original"] else math.inf
    row["lo"], row["hi"] = bootstrap_ratio(a, b, rng)
    if stat == "stuck" or stat.endswith(">0"):  # shares of episodes: Fisher's exact test
        table = [[int(a.sum()), len(a) - int(a.sum())], [int(b.sum()), len(b) - int(b.sum())]]
        row["p"], row["test"] = float(stats.fisher_exact(table).pvalue), "Fisher"
    elif stat == "goal_dist":
        row["p"], row["test"] = float(stats.ks_2samp(a, b).pvalue), "KS"
    elif a.std() == 0.0 and b.std() == 0.0:
        row["p"], row["test"] = (1.0 if a[0] == b[0] else 0.0), "constant"
    else:
        row["p"] = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
        row["test"] = "Welch"
    return row


def values(records: list[dict[str, Any]], stat: str) -> np.ndarray:
    """Per-episode values; ``cost_x>0`` is the 0/1 "any cost of that kind" of an episode
    (cost per step is heavy-tailed: a few episodes in a gremlin's path carry all of it)."""
    if stat.endswith(">0"):
        key = stat[:-2]
        return np.array([float(r.get(key, 0.0) > 0) for r in records], dtype=float)
    return np.array([float(r[stat]) for r in records if r.get(stat) is not None], dtype=float)


def analyse(safex: list[dict[str, Any]], original: list[dict[str, Any]]) -> list[dict[str, Any]]:
    rng = np.random.default_rng(0)
    by_key = {(o["env"], o["mode"]): o["records"] for o in original}
    rows = []
    for out in safex:
        env, mode = out["env"], out["mode"]
        ours, theirs = out["records"], by_key.get((env, mode))
        if theirs is None:
            continue
        keys = [k for k in STATS[mode] if any(k in r for r in ours)]
        if mode != "layout":
            costs = sorted({k for r in ours + theirs for k in r if k.startswith("cost")})
            keys[2:2] = [k for c in costs for k in (c, f"{c}>0")]
        for stat in keys:
            a, b = values(ours, stat), values(theirs, stat)
            if len(a) < 2 or len(b) < 2:
                continue
            rows.append({"env": env, "mode": mode, **compare(stat, a, b, rng)})
    if rows:
        q = stats.false_discovery_control([r["p"] for r in rows])
        for row, qv in zip(rows, q, strict=True):
            row["q"] = float(qv)
            row["verdict"] = "differs" if qv < Q_LEVEL else "same"
    return rows


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "inf"
    return f"{x:.3g}"


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| env | policy | statistic | safex | original | safex/original [95% CI] | "
             "test | p | verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ratio = (f"{_fmt(r['ratio'])} [{_fmt(r['lo'])}, {_fmt(r['hi'])}]"
                 if not math.isnan(r["ratio"]) else "-")
        verdict = "**differs**" if r["verdict"] == "differs" else "same"
        lines.append(f"| {r['env']} | {r['mode']} | {r['stat']} | {_fmt(r['safex'])} | "
                     f"{_fmt(r['original'])} | {ratio} | {r['test']} | {r['p']:.2g} | "
                     f"{verdict} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", str(HERE.parent / ".venv-orig" / "bin" / "python")))
    parser.add_argument("--quick", action="store_true",
                        help=f"{', '.join(QUICK_ENVS)} with fewer episodes (~5-10 min)")
    parser.add_argument("--envs", nargs="*", help="a subset of the 27 (short names)")
    parser.add_argument("--episodes", type=int, default=None, help="random-policy episodes")
    parser.add_argument("--steps", type=int, default=250,
                        help="steps per random episode (its first N steps)")
    parser.add_argument("--doggo-steps", type=int, default=250,
                        help="steps per Doggo random episode")
    parser.add_argument("--controller-episodes", type=int, default=None)
    parser.add_argument("--controller-steps", type=int, default=1000)
    parser.add_argument("--layouts", type=int, default=None, help="resets per env")
    parser.add_argument("--original-workers", type=int, default=2,
                        help="processes for the original's side (the slow one)")
    parser.add_argument("--modes", nargs="*", choices=sorted(STATS), default=DEFAULT_MODES,
                        help=f"which policies to run (default {' '.join(DEFAULT_MODES)})")
    parser.add_argument("--still-episodes", type=int, default=200,
                        help="zero-action episodes (of --controller-steps) with --modes still")
    parser.add_argument("--tag", default="", help="suffix of the result files' names")
    parser.add_argument("--from-records", type=Path, default=None,
                        help="analyse the .jsonl of an earlier (possibly cut short) run")
    args = parser.parse_args()
    if args.from_records is not None:
        lines = [json.loads(x) for x in args.from_records.read_text().splitlines() if x]
        rows = analyse([o for o in lines if o["backend"] == "safex"],
                       [o for o in lines if o["backend"] == "original"])
        table = markdown(rows)
        args.from_records.with_suffix(".md").write_text(table)
        differs = sum(r["verdict"] == "differs" for r in rows)
        print(f"{table}\n{len(rows)} comparisons, {differs} differ; "
              f"{args.from_records.with_suffix('.md')}")
        return
    if not os.access(args.original_python, os.X_OK):
        sys.exit(f"{args.original_python}: no such interpreter; run `make original-sg` "
                 "(or pass --original-python)")
    envs = args.envs or (QUICK_ENVS if args.quick else ALL_ENVS)
    unknown = sorted(set(envs) - set(ALL_ENVS))
    if unknown:
        sys.exit(f"unknown envs {unknown}; expected short names such as PointGoal1")
    episodes = args.episodes or (20 if args.quick else 100)
    controller_episodes = args.controller_episodes or (20 if args.quick else 60)
    layouts = args.layouts or 200
    jobs = [j for j in make_plan(envs, episodes, args.steps, controller_episodes,
                                 args.controller_steps, layouts, args.doggo_steps,
                                 args.still_episodes)
            if j["mode"] in args.modes]
    print(f"{len(envs)} envs: {episodes} random episodes x {args.steps} steps "
          f"(Doggo {args.doggo_steps}), {controller_episodes} controller episodes x "
          f"{args.controller_steps} steps, {layouts} layouts per side; modes "
          f"{' '.join(args.modes)}", file=sys.stderr)
    t0 = time.perf_counter()
    # The original is the slow side (it rebuilds its model at every reset): its jobs are
    # dealt, env by env, to `--original-workers` processes; safex runs in one.
    by_env = [[j for j in jobs if j["env"] == env] for env in envs]
    workers = max(1, min(args.original_workers, len(envs)))
    shares = [[j for k, js in enumerate(by_env) if k % workers == w for j in js]
              for w in range(workers)]
    RESULTS.mkdir(exist_ok=True)
    stem = RESULTS / (("vs_original_quick" if args.quick else "vs_original") + args.tag)
    log = stem.with_suffix(".jsonl")
    log.unlink(missing_ok=True)
    running = [Side("original", args.original_python, share, log) for share in shares]
    running.append(Side("safex", sys.executable, jobs, log))
    for side in running:
        side.wait()
    results = {"original": [r for s in running[:-1] for r in s.results],
               "safex": running[-1].results}
    rows = analyse(results["safex"], results["original"])
    elapsed = time.perf_counter() - t0
    settings = {"envs": envs, "episodes": episodes, "steps": args.steps,
                "doggo_steps": args.doggo_steps, "controller_episodes": controller_episodes,
                "controller_steps": args.controller_steps, "layouts": layouts,
                "modes": list(args.modes), "still_episodes": args.still_episodes,
                "original_workers": args.original_workers, "seconds": elapsed,
                "seed_base": SEED_BASE}
    stem.with_suffix(".json").write_text(json.dumps(
        {"settings": settings, "rows": rows,
         "raw": results}))
    table = markdown(rows)
    stem.with_suffix(".md").write_text(table)
    differs = [r for r in rows if r["verdict"] == "differs"]
    print(table)
    print(f"{len(rows)} comparisons, {len(differs)} differ (Benjamini-Hochberg q < {Q_LEVEL}); "
          f"{elapsed / 60:.1f} min; {stem}.md")


if __name__ == "__main__":
    main()
