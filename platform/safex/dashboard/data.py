"""Per-iteration aggregates over seeds: the numbers the dashboard's curves plot.

`curve_frame` gives mean and *population* std (ddof = 0) over seeds, the ±1 std band of
the learning curves; `quantile_frame` gives median and interquartile range (linear
interpolation between order statistics, pandas' default), the bands of thesis ch. 3.
Seeds are aligned by epoch (the MLflow step), not by env steps, because every seed of a
trial config runs the same steps per epoch; x is the seeds' mean env-step count
(`time/env_steps`), or the epoch when a store predates that metric.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pandas as pd

__all__ = ["STEPS_KEY", "curve_frame", "metric_values", "quantile_frame", "run_series"]

STEPS_KEY = "time/env_steps"
GROUP = ("env", "algorithm")


def metric_values(runs: pd.DataFrame, history: pd.DataFrame, key: str,
                  by: Sequence[str] = GROUP) -> pd.DataFrame:
    """One row per (run, epoch) of metric `key`: the `by` columns, step, x and value.

    Non-finite values (an epoch without a finished episode) are dropped, so they count
    as missing seeds rather than as zeros.
    """
    missing = [c for c in ("run_id", *by) if c not in runs.columns]
    if missing:
        raise ValueError(f"runs frame lacks column(s) {', '.join(missing)}")
    cols = ["run_id", *by, "step", "x", "value"]
    values = history.loc[history["key"] == key, ["run_id", "step", "value"]]
    if values.empty:
        return pd.DataFrame(columns=cols)
    steps = history.loc[history["key"] == STEPS_KEY, ["run_id", "step", "value"]]
    values = values.merge(steps.rename(columns={"value": "x"}), on=["run_id", "step"],
                          how="left")
    if values["x"].isna().all():
        values["x"] = values["step"].astype(float)
    values = values.merge(runs[["run_id", *by]], on="run_id")
    values = values[values["value"].map(math.isfinite) & values["x"].notna()]
    return values[cols].reset_index(drop=True)


def curve_frame(runs: pd.DataFrame, history: pd.DataFrame, key: str,
                by: Sequence[str] = GROUP) -> pd.DataFrame:
    """Mean and population std over seeds of one metric per (`by`..., epoch).

    Columns: the `by` columns, step, x (mean env steps), mean, std, seeds.
    """
    cols = [*by, "step", "x", "mean", "std", "seeds"]
    values = metric_values(runs, history, key, by)
    if values.empty:
        return pd.DataFrame(columns=cols)
    grouped = values.groupby([*by, "step"], sort=True)
    out = grouped.agg(x=("x", "mean"), mean=("value", "mean"),
                      std=("value", lambda v: float(v.std(ddof=0))),
                      seeds=("value", "size")).reset_index()
    return out[cols]


def quantile_frame(runs: pd.DataFrame, history: pd.DataFrame, key: str,
                   by: Sequence[str] = GROUP) -> pd.DataFrame:
    """Median and interquartile range over seeds per (`by`..., epoch).

    Columns: the `by` columns, step, x, median, q25, q75, seeds. The median is robust to
    the one seed in ten that finds the sparse reward early, which the chapter's figures
    show that way.
    """
    cols = [*by, "step", "x", "median", "q25", "q75", "seeds"]
    values = metric_values(runs, history, key, by)
    if values.empty:
        return pd.DataFrame(columns=cols)
    grouped = values.groupby([*by, "step"], sort=True)
    out = grouped.agg(x=("x", "mean"), median=("value", "median"),
                      q25=("value", lambda v: float(v.quantile(0.25))),
                      q75=("value", lambda v: float(v.quantile(0.75))),
                      seeds=("value", "size")).reset_index()
    return out[cols]


def run_series(history: pd.DataFrame, run_id: str, key: str) -> pd.DataFrame:
    """One run's metric as columns step and value, sorted by step (finite values only)."""
    part = history.loc[(history["run_id"] == run_id) & (history["key"] == key),
                       ["step", "value"]]
    part = part[part["value"].map(math.isfinite)]
    return part.sort_values("step").reset_index(drop=True)
