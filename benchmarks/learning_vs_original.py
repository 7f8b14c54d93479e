"""Learning fidelity (issue 12 §3): safex's suite against the original Safety Gym, same
algorithms and seeds, as a table of J_r and J_c per suite with the agreement verdict.

Reads a finished (or partly finished) run of `experiments/fidelity_learning.yaml` from its
MLflow store, so the numbers are the leaderboard's (J_r, J_c: means of the last five
epochs) and the verdicts the dashboard's (`safex.eval.suite_comparison`: the suites agree
when their means differ by no more than the larger seed range). With `--submit` it first
runs the sweep (`safex submit FILE`, extra `--set` overrides passed on), which needs the
original's venv: `make original-sg`, then SAFEX_ORIGINAL_PYTHON (set here to
`.venv-orig/bin/python` when unset and present).

Run: `python benchmarks/learning_vs_original.py [--submit] [--set budget.total_steps=200000]
[--uri sqlite:///mlflow.db] [--experiment fidelity-learning] [--out results.json]`.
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


def report(uri: str | None, experiment: str) -> tuple[list[dict], list[dict]]:
    import pandas as pd

    from safex.eval.leaderboard import run_table
    from safex.eval.suite_comparison import compare_suites
    from safex.eval.tracking import experiment_runs

    runs, history = experiment_runs(uri, experiment)
    table = run_table(runs, history, None)
    per_run = table[["env", "algorithm", "seed", "budget_steps", "J_r", "J_c"]].sort_values(
        ["algorithm", "env", "seed"])
    verdicts = compare_suites(table)
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(f"{len(table)} finished runs of {experiment!r}")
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
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write a JSON here")
    args = parser.parse_args()
    if args.submit:
        submit(args.sweep, args.overrides)
    runs, verdicts = report(args.uri, args.experiment)
    if args.out is not None:
        args.out.write_text(json.dumps({"experiment": args.experiment, "runs": runs,
                                        "comparisons": verdicts}, indent=1))


if __name__ == "__main__":
    main()
