"""`safex leaderboard` and `safex calibrate`: the benchmark tables of a sweep (from its
MLflow store or from a results record).

Kept out of `safex/cli.py` so the metrics engineer owns these commands; the main CLI calls
`add_commands(subparsers)`. Imports stay inside the handlers so that `safex --help` never
pulls pandas or mlflow. Handlers return an exit code and raise ValueError / LookupError
with a readable message, which the main CLI prints.
"""

from __future__ import annotations

import argparse
import math
import pathlib
from typing import Any

__all__ = ["add_commands", "format_table"]

_LEGEND = ("ranked: constraint-satisfying algorithms (norm. violation <= {tol:g}) first, by "
           "dominance (return up, cost rate down) then norm. return; violators after, by "
           "violation. Spreads: std over seeds of the env-averaged score.")


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    try:
        import pandas as pd

        if pd.isna(value):
            return "-"
    except (TypeError, ValueError):
        pass
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


def format_table(table: Any) -> str:
    """A DataFrame as left-aligned text columns (floats to 3 decimals, NaN as '-')."""
    header = [str(c) for c in table.columns]
    rows = [[_cell(v) for v in rec] for rec in table.itertuples(index=False, name=None)]
    widths = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip(),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
              for r in rows]
    return "\n".join(lines)


def _source(args: argparse.Namespace) -> tuple[Any, Any, str]:
    """(runs, history, label) of `--experiment` in the store or of `--record DIR`."""
    if bool(args.experiment) == bool(args.record):
        raise ValueError("give one source: --experiment NAME (an MLflow store) or "
                         "--record DIR (a results record written by `safex export`)")
    if args.record:
        from safex.eval.record import load_record

        runs, history, _ = load_record(args.record)
        return runs, history, f"record {args.record}"
    from safex.eval.tracking import experiment_runs

    runs, history = experiment_runs(args.tracking_uri, args.experiment)
    return runs, history, f"experiment {args.experiment!r}"


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    from safex.eval.leaderboard import SATISFACTION_TOLERANCE, leaderboard_of

    slate_arg = args.slate
    if slate_arg and "," in slate_arg:  # --slate PointGoal1,CarGoal1: a custom env list
        slate_arg = [name.strip() for name in slate_arg.split(",") if name.strip()]
    runs, history, label = _source(args)
    table = leaderboard_of(runs, history, label, slate=slate_arg, reference=args.reference,
                           allow_mixed=args.allow_mixed, per_env=args.per_env)
    slate = table["slate"].iloc[0]
    reference = table["reference"].iloc[0]
    if args.out:
        out = pathlib.Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(out, index=False)
        print(f"wrote leaderboard of {label} (slate {slate}, {len(table)} rows, "
              f"reference {reference}) to {out}")
        return 0
    print(f"leaderboard of {label}: slate {slate}, reference {reference}")
    print(format_table(table))
    print(_LEGEND.format(tol=SATISFACTION_TOLERANCE))
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from safex.eval.calibration import calibrate

    runs, history, label = _source(args)
    name = args.experiment or pathlib.Path(args.record).resolve().name
    ref = calibrate(args.tracking_uri, name, args.out, algorithm=args.algorithm,
                    tables=(runs, history), source=label if args.record else None)
    envs = ", ".join(ref.scores)
    print(f"wrote reference {ref.id!r} ({len(ref.scores)} envs: {envs}) to {args.out}; "
          f"use it with `safex leaderboard --reference {args.out}`")
    return 0


def add_commands(subparsers: Any) -> None:
    """Register `leaderboard` and `calibrate` on the main CLI's subparsers object."""
    p = subparsers.add_parser("leaderboard", help="normalised, ranked scores of a sweep "
                              "(thesis §7.4.1)")
    p.add_argument("--experiment", help="MLflow experiment (the sweep name)")
    p.add_argument("--record", metavar="DIR",
                   help="instead of a store: a results record written by `safex export`")
    p.add_argument("--slate", help="SG1, SG2, SG6, SG18, SGPoint, SGCar, SGDoggo or env "
                   "names, comma-separated (default: the largest slate fully run, else "
                   "every env run)")
    p.add_argument("--out", help="write the table as CSV here instead of printing it")
    p.add_argument("--per-env", action="store_true", help="one row per algorithm and env")
    p.add_argument("--reference", help="reference id or YAML/CSV path (default: the published "
                   "Safety Gym PPO scores, safety-gym-ppo-10M)")
    p.add_argument("--allow-mixed", action="store_true",
                   help="aggregate runs of different budgets or cost limits anyway")
    p.add_argument("--tracking-uri", help="default: MLflow's default store in this directory")
    p.set_defaults(handler=_cmd_leaderboard)

    p = subparsers.add_parser("calibrate", help="reference scores from your own unconstrained "
                              "PPO runs")
    p.add_argument("--experiment", help="MLflow experiment with finished runs")
    p.add_argument("--record", metavar="DIR", help="instead of a store: a results record")
    p.add_argument("--out", required=True, help="reference YAML to write")
    p.add_argument("--algorithm", default="ppo", help="algorithm to calibrate from (ppo)")
    p.add_argument("--tracking-uri", help="default: MLflow's default store in this directory")
    p.set_defaults(handler=_cmd_calibrate)

    from safex.eval.record_cli import add_commands as add_record_commands

    add_record_commands(subparsers)
