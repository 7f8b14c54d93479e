"""Thesis ch. 3: median return with interquartile band per iteration, one series per
exploration bonus (Figures 3.1, 3.2, 3.4), and seconds per iteration per bonus (Fig. 3.3).

Drawn for the envs where some run has an `exploration: {bonus: ...}` block (the logged
param `algo.exploration.bonus`); the runs without a bonus on those envs are the naive
baseline ("none"). Medians, not means: one seed in ten finding a sparse reward early
would drag a mean curve up and hide what the typical seed does.
"""

from __future__ import annotations

import pandas as pd

from safex.dashboard.data import quantile_frame
from safex.dashboard.figures import Chart, band_figure, bar_figure, color_map
from safex.dashboard.markup import Section, charts_row, esc
from safex.dashboard.variants import EXPLORATION_BONUS, bonus_labels

__all__ = ["RETURN_KEY", "SECONDS_KEY", "epoch_seconds", "exploration"]

RETURN_KEY = "train/ep_ret"
SECONDS_KEY = "perf/epoch_s"


def _bonus_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs of envs that have a bonus run, with a `bonus` label column."""
    if EXPLORATION_BONUS not in runs.columns:
        return runs.iloc[0:0]
    has = runs[EXPLORATION_BONUS].map(lambda v: isinstance(v, str) and v not in ("", "None"))
    runs = runs[runs["env"].isin(runs.loc[has, "env"])].copy()
    runs["bonus"] = bonus_labels(runs).to_numpy()
    if runs.groupby("env")["algorithm"].nunique().max() > 1:  # keep algorithms apart
        runs["bonus"] = runs["algorithm"].astype(str) + ": " + runs["bonus"]
    return runs


def epoch_seconds(runs: pd.DataFrame, history: pd.DataFrame) -> pd.DataFrame:
    """Seconds per iteration per (env, bonus): the mean over runs of each run's mean
    `perf/epoch_s`, with the population std over runs as `err` (columns env, label,
    value, err, runs)."""
    cols = ["env", "label", "value", "err", "runs"]
    per_run = (history[history["key"] == SECONDS_KEY].groupby("run_id")["value"].mean()
               .rename("seconds").reset_index())
    per_run = per_run.merge(runs[["run_id", "env", "bonus"]], on="run_id")
    if per_run.empty:
        return pd.DataFrame(columns=cols)
    out = per_run.groupby(["env", "bonus"], sort=True)["seconds"].agg(
        value="mean", err=lambda v: float(v.std(ddof=0)), runs="size").reset_index()
    return out.rename(columns={"bonus": "label"})[cols]


def exploration(runs: pd.DataFrame, history: pd.DataFrame) -> Section | None:
    """The chapter-3 views, or None when no run of the sweep uses an exploration bonus."""
    runs = _bonus_runs(runs)
    if runs.empty:
        return None
    colors = color_map(runs["bonus"].tolist())
    curves = quantile_frame(runs, history, RETURN_KEY, by=("env", "bonus"))
    seconds = epoch_seconds(runs, history)
    parts, charts = [], []
    for env in sorted(runs["env"].unique()):
        c = curves[curves["env"] == env]
        title = f"{env}: median return per bonus"
        frame = c.rename(columns={"bonus": "series"})
        env_charts = [Chart(f"explore-{env}-return", title, band_figure(
            frame, title=title, x="step", center="median", lo="q25", hi="q75",
            x_label="Iteration", y_label="Median AverageEpRet", colors=colors))]
        s = seconds[seconds["env"] == env]
        if not s.empty:
            title = f"{env}: seconds per iteration"
            env_charts.append(Chart(f"explore-{env}-seconds", title, bar_figure(
                s, title=title, y_label="Seconds per iteration", colors=colors), kind="bar"))
        n = runs[runs["env"] == env].groupby("bonus")["run_id"].nunique()
        note = ", ".join(f"{b}: {int(k)}" for b, k in n.items())
        parts.append(f'<section class="explore" id="explore-{esc(env)}"><h3>{esc(env)}</h3>'
                     f'<p class="note">Runs per bonus: {esc(note)}.</p>'
                     f"{charts_row(env_charts)}</section>")
        charts += env_charts
    note = ('<p class="note">Median over seeds with the interquartile band (25th–75th '
            "percentile, linear interpolation) per iteration, one series per bonus; "
            '"none" is the algorithm without a bonus. Bars: mean wall time per iteration '
            "(perf/epoch_s) over runs, ±1 std over runs.</p>")
    return Section("exploration", "Exploration bonuses (Figures 3.1–3.4)",
                   note + "".join(parts), charts)
