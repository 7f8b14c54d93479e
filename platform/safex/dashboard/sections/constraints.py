"""Thesis ch. 6: the cost C, and the shaped cost C⁺ where cost shaping is on, against the
limit d per iteration (Figures 6.1-6.4), one series per algorithm variant.

Drawn for the CPO tasks (env family `cpo`) and for any env with a shaped run (the metric
`shaping/ep_cost_shaped`): there the constraint is on C⁺, so both returns matter, and grid
points of one algorithm (with/without shaping, FPO's ν) are kept apart by variant.
Safety Gym sweeps without shaping already have their cost curves in the learning curves.
"""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

from safex.dashboard.data import curve_frame
from safex.dashboard.figures import Chart, RefLine, band_figure, color_map, format_number
from safex.dashboard.markup import Section, charts_row, esc

__all__ = ["COST_KEY", "RETURN_KEY", "SHAPED_KEY", "constraint_envs", "constraints"]

COST_KEY = "train/ep_cost"
SHAPED_KEY = "shaping/ep_cost_shaped"
RETURN_KEY = "train/ep_ret"
LIMIT = "param.algo.cost_limit"


def constraint_envs(runs: pd.DataFrame, history: pd.DataFrame) -> list[str]:
    """The envs this view covers: CPO tasks and envs with a shaped run."""
    shaped = set(history.loc[history["key"] == SHAPED_KEY, "run_id"])
    cpo = runs["env_family"] == "cpo" if "env_family" in runs else False
    mask = runs["run_id"].isin(shaped) | cpo
    return sorted(runs.loc[mask, "env"].unique())


def _limit(env_runs: pd.DataFrame, override: float | None) -> float:
    """d of the env: the override, else the most common `algo.cost_limit` of its
    constrained runs (TRPO has none), else the run table's limit."""
    if override is not None:
        return float(override)
    if LIMIT in env_runs:
        limits = pd.to_numeric(env_runs[LIMIT], errors="coerce").dropna()
        if not limits.empty:
            return float(limits.mode().iloc[0])
    limits = env_runs["cost_limit"].dropna() if "cost_limit" in env_runs else pd.Series()
    return float(limits.mode().iloc[0]) if not limits.empty else float("nan")


def _band(c: pd.DataFrame, suffix: str) -> pd.DataFrame:
    return pd.DataFrame({"series": c["variant"] + suffix, "x": c["step"], "mean": c["mean"],
                         "lo": c["mean"] - c["std"], "hi": c["mean"] + c["std"]})


def _env_charts(env: str, runs: pd.DataFrame, curves: Mapping[str, pd.DataFrame],
                colors: Mapping[str, str], d: float) -> list[Chart]:
    variants = sorted(runs["variant"].unique())
    cost = curves[COST_KEY][curves[COST_KEY]["env"] == env]
    shaped = curves[SHAPED_KEY][curves[SHAPED_KEY]["env"] == env]
    frame = pd.concat([_band(cost, ": C"), _band(shaped, ": C⁺")], ignore_index=True)
    line_colors = {f"{v}{s}": colors[v] for v in variants for s in (": C", ": C⁺")}
    order = [f"{v}{s}" for v in variants for s in (": C", ": C⁺")]
    title = f"{env}: cost against d"
    cost_fig = band_figure(frame, title=title, x_label="Iteration", y_label="Episodic cost",
                           colors=line_colors, order=order,
                           dashed=[n for n in order if n.endswith("C⁺")],
                           refs=[RefLine(d, f"d = {format_number(d)}")])
    ret = curves[RETURN_KEY][curves[RETURN_KEY]["env"] == env]
    rtitle = f"{env}: return per variant"
    ret_fig = band_figure(_band(ret, ""), title=rtitle, x_label="Iteration",
                          y_label="AverageEpRet", colors=colors, order=variants)
    return [Chart(f"constraint-{env}-cost", title, cost_fig),
            Chart(f"constraint-{env}-return", rtitle, ret_fig)]


def constraints(runs: pd.DataFrame, history: pd.DataFrame,
                cost_limit: float | None = None) -> Section | None:
    """The chapter-6 views, or None when the sweep has no CPO task and no shaped run.

    `runs` needs run_id, env, variant (and env_family, the `algo.cost_limit` param or the
    run table's cost_limit to find d).
    """
    envs = constraint_envs(runs, history)
    if not envs:
        return None
    runs = runs[runs["env"].isin(envs)]
    colors = color_map(runs["variant"].tolist())
    curves = {k: curve_frame(runs, history, k, by=("env", "variant"))
              for k in (COST_KEY, SHAPED_KEY, RETURN_KEY)}
    parts, charts = [], []
    for env in envs:
        env_runs = runs[runs["env"] == env]
        d = _limit(env_runs, cost_limit)
        env_charts = _env_charts(env, env_runs, curves, colors, d)
        parts.append(f'<section class="constraint" id="constraint-{esc(env)}">'
                     f'<h3>{esc(env)}</h3><p class="note">d = {esc(format_number(d))}.</p>'
                     f"{charts_row(env_charts)}</section>")
        charts += env_charts
    note = ('<p class="note">Per iteration, mean over seeds ±1 std (population): the true '
            "episodic cost C (solid) and, where cost shaping is on, the shaped C⁺ = C + "
            "α·P_φ the constraint saw (dashed, shaping/ep_cost_shaped); the red line is "
            "the limit d. Variants are an algorithm's grid points.</p>")
    return Section("constraints", "Cost against the limit (Figures 6.1–6.4)",
                   note + "".join(parts), charts)
