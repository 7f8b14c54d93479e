"""The MLflow store at the SG6 benchmark's size: 108 trial runs of 34 epochs with every
catalogue metric, written the way `safex submit` writes them, then timed as the reports
read it (store size, `experiment_runs`, the leaderboard, `safex export`, the dashboard).

    python benchmarks/store_scale.py [--trials 108] [--epochs 34] [--out DIR]

Prints one line per step with its wall time; the store is made in a temporary directory
(or DIR, kept). `--json FILE` also writes the figures with the command, commit and date.
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
import tempfile
import time

import numpy as np

from safex.envs.slates import SLATES
from safex.eval.tracking import MlflowTracker, experiment_runs
from safex.orchestration.trial import METRIC_NAMES

ALGOS = ("ppo", "ppo_lagrangian", "trpo", "trpo_lagrangian", "cpo", "pid_lagrangian")


def fill(uri: str, trials: int, epochs: int) -> None:
    tracker = MlflowTracker(uri, "scale")
    parent = tracker.start_run("parent", tags={"safex.role": "sweep"}, params={})
    rng = np.random.default_rng(0)
    cells = itertools.cycle(itertools.product(SLATES["SG6"], ALGOS, range(3)))
    for _, (env, algo, seed) in zip(range(trials), cells, strict=False):
        tid = f"{algo}-{env}-s{seed}"
        robot = "Doggo" if env.startswith("Doggo") else env[:5].rstrip("G").rstrip("B")
        run = tracker.start_run(tid, tags={
            "safex.trial_id": tid, "safex.submission_id": "scale", "algorithm": algo,
            "env": env, "env_family": "safety-gym", "robot": robot,
            "task": "Goal", "level": env[-1], "seed": str(seed)},
            params={"algo": algo, "env": env, "seed": str(seed), "total_steps": "1000000",
                    "steps_per_epoch": "30000", **{f"algo.p{i}": "0.5" for i in range(40)}},
            parent_run_id=parent)
        rows = [(key, epoch, float(rng.normal(10, 3))) for epoch in range(epochs)
                for key in METRIC_NAMES if key != "time/env_steps"]
        rows += [("time/env_steps", e, 30_000.0 * (e + 1)) for e in range(epochs)]
        tracker.log_history(run, rows)
        tracker.log_metrics(run, {"eval/return": 10.0, "eval/cost": 20.0}, step=0)
        tracker.finish(run)


FIGURES: dict[str, float] = {}


def timed(label: str, fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    FIGURES[f"{label} (s)"] = round(time.perf_counter() - start, 2)
    print(f"{label}: {FIGURES[f'{label} (s)']:.1f} s", flush=True)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=108)
    parser.add_argument("--epochs", type=int, default=34)
    parser.add_argument("--out", type=pathlib.Path)
    parser.add_argument("--json", type=pathlib.Path)
    args = parser.parse_args()
    from safex.dashboard.report import build_dashboard
    from safex.eval.leaderboard import leaderboard
    from safex.eval.record import export_record

    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or pathlib.Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        db = root / "mlflow.db"
        uri = f"sqlite:///{db}"
        timed("write the store", fill, uri, args.trials, args.epochs)
        FIGURES["store (MiB)"] = round(db.stat().st_size / 2**20, 1)
        print(f"store size: {FIGURES['store (MiB)']} MiB", flush=True)
        runs, history = timed("experiment_runs (every run and metric history)",
                              experiment_runs, uri, "scale")
        print(f"  {len(runs)} runs, {len(history):,} history rows", flush=True)
        board = timed("leaderboard --per-env", leaderboard, uri, "scale", per_env=True)
        print(f"  {len(board)} rows", flush=True)
        summary = timed("safex export", export_record, uri, "scale", root / "record")
        size = sum(p.stat().st_size for p in (root / "record").iterdir()) / 2**20
        FIGURES["record (MiB)"] = round(size, 2)
        print(f"  record: {summary.trials} trials, {summary.history_rows:,} history rows, "
              f"{size:.1f} MiB", flush=True)
        page = timed("dashboard", build_dashboard, uri, "scale", root / "dashboard.html")
        FIGURES["dashboard (MiB)"] = round(page.stat().st_size / 2**20, 2)
        print(f"  dashboard: {FIGURES['dashboard (MiB)']} MiB", flush=True)
    if args.json:
        import datetime as dt
        import json
        import shlex
        import sys

        from safex.orchestration.sweep import git_commit

        args.json.write_text(json.dumps({
            "command": shlex.join(["python", *sys.argv]), "commit": git_commit(),
            "date": dt.date.today().isoformat(), "trials": args.trials,
            "epochs": args.epochs, "metrics": len(METRIC_NAMES), "figures": FIGURES,
            "note": "timed on the 2-core VM beside a niced SG6 training run"}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
