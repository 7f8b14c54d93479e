"""Static HTML dashboard of one sweep: learning curves, normalized tables, λ traces, Pareto,
and the chapter views (exploration bonuses, cost shaping, option discovery, transfer).

One self-contained file (inline CSS, matplotlib charts as inline SVG, no scripts) so it can
be logged as an MLflow artifact, mailed, or opened offline on a cluster login node without
a web server; the same figures go to the MLflow run as PNGs. `figures` builds them from
data frames, `render` inlines them, `sections/` holds one view per module,
`report.build_dashboard` writes the page; `cli.add_command` exposes `safex dashboard`.
Importing this package stays light (no mlflow/pandas/matplotlib) so `safex --help` stays
fast.
"""

from __future__ import annotations

__all__ = ["DashboardError", "build_dashboard"]


def __getattr__(name: str) -> object:
    # Lazy: the report pulls in pandas and (through eval.tracking) mlflow.
    if name in __all__:
        from safex.dashboard import report

        return getattr(report, name)
    raise AttributeError(name)
