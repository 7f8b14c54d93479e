"""Figure 8.5: final return against C_FOM, one point per algorithm × env (seed mean)."""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

from safex.dashboard.figures import Chart, scatter_figure
from safex.dashboard.markup import Section, charts_row

__all__ = ["pareto"]

TITLE = "Return vs cost figure of merit (Fig. 8.5)"


def pareto(run_df: pd.DataFrame, colors: Mapping[str, str]) -> Section:
    """Up and to the left is better: high return at little summed violation."""
    means = run_df.groupby(["algorithm", "env"], sort=True)[["J_r", "c_fom"]].mean()
    frame = pd.DataFrame([{"x": float(r.c_fom), "y": float(r.J_r), "label": str(env),
                           "group": str(algo)} for (algo, env), r in means.iterrows()],
                         columns=["x", "y", "label", "group"])
    fig = scatter_figure(frame, title=TITLE, x_label="C_FOM = Σ_k (J_c(π_k) − d)+",
                         y_label="Final return J_r", colors=colors)
    chart = Chart("pareto", TITLE, fig, kind="scatter")
    note = ('<p class="note">One point per algorithm × env, averaged over seeds; up and to '
            "the left is better.</p>")
    return Section("pareto", "Return vs C_FOM (Figure 8.5)", note + charts_row([chart]),
                   [chart])
