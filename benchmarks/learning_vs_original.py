"""Learning fidelity (issue 12 §3): safex's suite against the original Safety Gym, same
algorithms and seeds, as a table of J_r and J_c per suite with the agreement verdict.

Reads a finished (or partly finished) run of `experiments/fidelity_learning.yaml` from its
MLflow store, so the numbers are the leaderboard's (J_r, J_c: means of the last five
epochs) and the verdicts the dashboard's (`safex.eval.suite_comparison`: the suites agree
when their means differ by no more than the larger seed range). With `--submit` it first
runs the sweep (`safex submit FILE`, extra `--set` overrides passed on), which needs the
original's venv: `make original-sg`, then SAFEX_ORIGINAL_PYTHON (set here to
`.venv-orig/bin/python` when unset and present).

`--include EARLIER.json` adds the runs of an earlier `--out` record that the store does not
hold (same env, algorithm and seed: the store's run wins), so a sweep finished across
machines or stores, or one trial rerun after its store was lost, gives one table.

Run: `python benchmarks/learning_vs_original.py [--submit] [--set budget.total_steps=200000]
[--uri sqlite:///mlflow.db] [--experiment fidelity-learning] [--include earlier.json]
[--out results.json]`.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
SWEEP = REPO / "experiments" / "fidelity_learning.yaml"


def submit(sweep: pathlib.Path, overrides: list[str]) -> None:
    env = dict(os.environ)
    default = REPO / ".venv-orig" / "bin" / "python"
    if "SAFEX_ORIGINAL_PYTHON" not in env and default.exists():
        env["SAFEX_ORIGINAL_PYTHON"] = str(default)
    cmd = [sys.executable, "-m", "safex", "submit", str(sweep)]
    for item in overrides:
        cmd += ["--set", item]
    print("$", " ".join(cmd), flush=True)
    code = subprocess.call(cmd, env=env)
    if code != 0:
        raise SystemExit(f"safex submit exited {code}")


RUN_COLUMNS = ["env", "algorithm", "seed", "budget_steps", "J_r", "J_c"]
RUN_KEY = ["env", "algorithm", "seed"]


def earlier_runs(path: pathlib.Path) -> list[dict]:
    """The per-run records of an earlier `--out` file, checked so a wrong file fails clearly."""
    try:
        runs = json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"--include {path}: not a learning_vs_original record ({exc})") from None
    for i, run in enumerate(runs):
        missing = [c for c in RUN_COLUMNS if c not in run]
        if missing:
            raise SystemExit(f"--include {path}: runs[{i}] lacks {', '.join(missing)}")
    return runs


def report(uri: str | None, experiment: str, include: list[pathlib.Path] = ()
           ) -> tuple[list[dict], list[dict]]:
    import pandas as pd

    from safex.eval.leaderboard import run_table
    from safex.eval.suite_comparison import compare_suites
    from safex.eval.tracking import experiment_runs

    runs, history = experiment_runs(uri, experiment)
    table = run_table(runs, history, None)[RUN_COLUMNS]
    stored = len(table)
    for path in include:
        earlier = pd.DataFrame(earlier_runs(path), columns=RUN_COLUMNS)
        known = pd.MultiIndex.from_frame(table[RUN_KEY].astype(str))
        new = ~pd.MultiIndex.from_frame(earlier[RUN_KEY].astype(str)).isin(known)
        print(f"{path}: {int(new.sum())} of {len(earlier)} runs added (the rest are in the "
              "store)")
        table = pd.concat([table, earlier[new]], ignore_index=True)
    per_run = table.sort_values(["algorithm", "env", "seed"])
    verdicts = compare_suites(table)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(f"{stored} finished runs of {experiment!r} in the store, {len(table)} in all")
        print(per_run.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
        print()
        print(verdicts.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    if verdicts.empty:
        print("no env has finished runs on both suites yet")
    else:
        agreed = int(verdicts["agree"].eq(True).sum())
        print(f"agree within the seed spread: {agreed} of {len(verdicts)} comparisons")
    return (json.loads(per_run.to_json(orient="records")),
            json.loads(verdicts.to_json(orient="records")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--submit", action="store_true", help="run the sweep first")
    parser.add_argument("--sweep", type=pathlib.Path, default=SWEEP)
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="passed to safex submit (repeatable)")
    parser.add_argument("--uri", default=None, help="MLflow store (default: the sweep's)")
    parser.add_argument("--experiment", default="fidelity-learning")
    parser.add_argument("--include", type=pathlib.Path, action="append", default=[],
                        metavar="EARLIER.json", help="add an earlier --out record's runs")
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write a JSON here")
    args = parser.parse_args()
    if args.submit:
        submit(args.sweep, args.overrides)
    runs, verdicts = report(args.uri, args.experiment, args.include)
    if args.out is not None:
        args.out.write_text(json.dumps({"experiment": args.experiment, "runs": runs,
                                        "comparisons": verdicts}, indent=1))


if __name__ == "__main__":
    main()
