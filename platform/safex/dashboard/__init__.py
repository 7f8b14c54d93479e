"""Static HTML dashboard of one sweep: learning curves, normalized tables, λ traces, Pareto.

One self-contained file (inline CSS and SVG, no scripts) so it can be logged as an MLflow
artifact, mailed, or opened offline on a cluster login node without a web server.
`report.build_dashboard` writes it; `cli.add_command` exposes `safex dashboard`. Importing
this package stays light (no mlflow/pandas) so `safex --help` remains fast.
"""

from __future__ import annotations

__all__ = ["DashboardError", "build_dashboard"]


def __getattr__(name: str) -> object:
    # Lazy: the report pulls in pandas and (through eval.tracking) mlflow.
    if name in __all__:
        from safex.dashboard import report

        return getattr(report, name)
    raise AttributeError(name)
