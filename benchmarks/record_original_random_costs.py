"""Record the ORIGINAL Safety Gym's random-policy cost per step, by kind, for the tests.

`tests/envs/test_scenarios.py::test_random_policy_costs_match_the_original` compares safex's
random policy against these figures without the original's Python 3.8 venv (CI has none).
This script produces them: it runs `fidelity_probe.py original` (OpenAI's code, stepped
directly, the same probe `vs_original_safety_gym.py` uses) with uniform random actions over
whole 1000-step episodes, and writes per env and cost kind the mean cost per step over
episodes, its standard error and the per-episode values:

    nice -n 15 .venv/bin/python benchmarks/record_original_random_costs.py \
        [--envs PointGoal1 CarGoal1 ...] [--episodes 300] [--workers 2] \
        [--original-python .venv-orig/bin/python]

Episode seeds are ``1000 * index_of_env_in_the_27 + i`` (the probe seeds the env with it and
draws the actions from ``RandomState(seed)``); the safex side of the test uses seeds from
10,000,000 on, so the two samples are independent. Episodes run in jobs of ``--chunk``,
dealt to ``--workers`` processes; every finished job is appended to
``benchmarks/results/<out stem>.jsonl``, and ``--from-records`` rebuilds the JSON from one
or more of them (a run cut short still counts).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
PROBE = HERE / "fidelity_probe.py"
OUT = HERE.parent / "tests" / "envs" / "data" / "original_random_costs.json"
ROBOTS, TASKS, LEVELS = ("Point", "Car", "Doggo"), ("Goal", "Button", "Push"), (0, 1, 2)
ALL_ENVS = [f"{r}{t}{lv}" for t in TASKS for lv in LEVELS for r in ROBOTS]
DEFAULT_ENVS = ["PointGoal1", "PointButton1", "PointGoal2", "CarGoal1"]
STEPS = 1000


def plan(envs: list[str], episodes: int, chunk: int) -> list[dict[str, Any]]:
    """Jobs of `chunk` episodes, the envs interleaved (a run cut short covers them all)."""
    jobs = []
    for start in range(0, episodes, chunk):
        for env in envs:
            jobs.append({"env": env, "mode": "random", "steps": STEPS,
                         "seed": 1000 * ALL_ENVS.index(env) + start,
                         "episodes": min(chunk, episodes - start)})
    return jobs


def run_worker(python: str, jobs: list[dict[str, Any]], log: Path, lock: threading.Lock
               ) -> None:
    env = dict(os.environ, MUJOCO_PY_FORCE_CPU="1")
    env.pop("PYTHONPATH", None)  # the original's interpreter imports nothing of ours
    proc = subprocess.Popen([python, str(PROBE), "original"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env, cwd=HERE)
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps({"jobs": jobs}))
    proc.stdin.close()
    for line in proc.stdout:
        out = json.loads(line)
        with lock, log.open("a") as f:
            f.write(line if line.endswith("\n") else line + "\n")
        print(f"  {out['env']:13s} {len(out['records']):4d} episodes in "
              f"{out['seconds']:6.1f} s", file=sys.stderr)
    if proc.wait() != 0:
        sys.exit(f"the original's probe failed with exit code {proc.returncode}")


def summarise(lines: list[dict[str, Any]], settings: dict[str, Any]) -> dict[str, Any]:
    """Per env and kind: mean cost per step over episodes, its standard error, the values."""
    by_env: dict[str, list[dict[str, Any]]] = {}
    for out in lines:
        by_env.setdefault(out["env"], []).extend(out["records"])
    envs = {}
    for env, records in sorted(by_env.items()):
        records.sort(key=lambda r: r["seed"])
        kinds = sorted({k for r in records for k in r if k.startswith("cost")})
        per_kind = {}
        for kind in kinds:
            xs = [float(r.get(kind, 0.0)) for r in records]
            n = len(xs)
            mean = sum(xs) / n
            var = sum((x - mean) ** 2 for x in xs) / (n - 1)
            per_kind[kind] = {"mean": mean, "se": math.sqrt(var / n), "per_episode": xs}
        envs[env] = {"episodes": len(records), "seeds": [r["seed"] for r in records],
                     "ended_early": sum(r["steps"] < STEPS for r in records),
                     "return_mean": sum(r["return"] for r in records) / len(records),
                     "cost_per_step": per_kind}
    return {"produced_by": {**settings, "script": "benchmarks/record_original_random_costs.py",
                            "probe": "benchmarks/fidelity_probe.py original (mode random)",
                            "suite": "OpenAI safety-gym f31042f on MuJoCo 2.1.0 "
                                     "(../shared/reference/original-safety-gym)",
                            "policy": "uniform actions in [-1, 1], RandomState(seed)",
                            "statistic": "per episode: steps with cost_<kind> > 0 "
                                         "(the 0/1 indicator) / 1000; mean and standard "
                                         "error over episodes"},
            "envs": envs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", str(HERE.parent / ".venv-orig" / "bin" / "python")))
    parser.add_argument("--envs", nargs="*", default=DEFAULT_ENVS)
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--chunk", type=int, default=25, help="episodes per job")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--note", default="", help="how the records were made, kept in the file")
    parser.add_argument("--from-records", type=Path, nargs="+", default=None,
                        help="summarise the .jsonl of earlier runs (possibly cut short)")
    args = parser.parse_args()
    log = HERE / "results" / f"{args.out.stem}.jsonl"
    log.parent.mkdir(exist_ok=True)
    settings = {"date": datetime.date.today().isoformat(), "steps_per_episode": STEPS,
                "seed_rule": "1000 * ALL_ENVS.index(env) + i, i = 0 .. episodes - 1"}
    if args.note:
        settings["note"] = args.note
    if args.from_records is not None:
        lines = [json.loads(x) for path in args.from_records
                 for x in path.read_text().splitlines() if x]
        settings["from_records"] = [str(p) for p in args.from_records]
    else:
        unknown = sorted(set(args.envs) - set(ALL_ENVS))
        if unknown:
            sys.exit(f"unknown envs {unknown}; expected short names such as PointGoal1")
        if not os.access(args.original_python, os.X_OK):
            sys.exit(f"{args.original_python}: no such interpreter; run `make original-sg`")
        jobs = plan(args.envs, args.episodes, args.chunk)
        log.unlink(missing_ok=True)
        lock = threading.Lock()
        t0 = time.perf_counter()
        threads = [threading.Thread(target=run_worker, args=(
            args.original_python, jobs[w::args.workers], log, lock))
            for w in range(args.workers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        settings["seconds"] = round(time.perf_counter() - t0, 1)
        lines = [json.loads(x) for x in log.read_text().splitlines() if x]
    summary = summarise(lines, settings)
    text = json.dumps(summary, indent=1)
    # Lists of numbers (seeds, per-episode values) on one line each.
    text = re.sub(r"\[\s*([-+0-9.eE,\s]+?)\s*\]",
                  lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]", text)
    args.out.write_text(text + "\n")
    for env, row in summary["envs"].items():
        costs = ", ".join(f"{k} {v['mean']:.4f} ± {v['se']:.4f}"
                          for k, v in row["cost_per_step"].items())
        print(f"{env}: {row['episodes']} episodes: {costs}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
