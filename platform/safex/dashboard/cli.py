"""`safex dashboard`: the sweep's static HTML report, as a subcommand of the main CLI.

Kept separate from `safex/cli.py` so the dashboard owns its flags; the main CLI only calls
`add_command(subparsers)`. Heavy imports (pandas, mlflow) happen inside the handler so
`safex --help` and the import-hygiene test stay light.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_command", "run"]


def run(args: argparse.Namespace) -> int:
    """Build the report; errors (missing experiment, no finished runs) propagate as
    LookupError/ValueError, which the main CLI prints without a traceback.

    The newest submission's parent run (tag safex.role=sweep), when there is one, gets a
    copy of the page and every chart as a PNG, so the MLflow UI shows the same figures.
    """
    from safex.dashboard.report import FIGURES_DIR, build_dashboard
    from safex.eval.tracking import find_tagged_run

    parent = find_tagged_run(args.tracking_uri, args.experiment, {"safex.role": "sweep"})
    path = build_dashboard(args.tracking_uri, args.experiment, args.out,
                           reference=args.reference, cost_limit=args.cost_limit,
                           log_run_id=parent)
    print(f"dashboard written to {path}")
    if parent is not None:
        print(f"  also logged to parent run {parent} (artifact report/{path.name}, "
              f"figures under {FIGURES_DIR}/)")
    return 0


def add_command(subparsers: Any) -> argparse.ArgumentParser:
    """Register `dashboard` on the main parser's subparsers; returns the new parser."""
    p = subparsers.add_parser(
        "dashboard", help="static HTML report of a sweep (curves, tables, λ, Pareto)",
        description="Write one self-contained HTML file (matplotlib charts as inline SVG, "
                    "no scripts) with the learning curves, normalized slate tables, λ "
                    "traces and the return vs C_FOM plot of an experiment's finished runs, "
                    "plus exploration, cost-shaping, option-discovery and transfer views "
                    "where the sweep has such runs; the charts also go to the sweep's "
                    "parent run in MLflow.")
    p.add_argument("--experiment", required=True, help="MLflow experiment (the sweep name)")
    p.add_argument("--out", default="report.html", help="output HTML path (default: %(default)s)")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: MLflow's default store)")
    p.add_argument("--reference", default=None, metavar="PATH_OR_ID",
                   help="characteristic scores to normalize by: a bundled id or a YAML/CSV "
                        "(default: the Safety Gym PPO reference)")
    p.add_argument("--cost-limit", type=float, default=None,
                   help="override each run's cost limit d (default: the run's algo.cost_limit)")
    p.set_defaults(handler=run)
    return p
