"""Learning curves per env (thesis Figures 7.7-7.9) and λ traces: seed mean ± 1 std.

Return, episodic cost against the limit d and the cumulative cost rate against d/T, one
series per algorithm; λ only for the Lagrangian methods, whose multiplier is learned.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from safex.dashboard.data import curve_frame
from safex.dashboard.figures import Chart, RefLine, band_figure, color_map, format_number
from safex.dashboard.markup import Section, charts_row, esc

__all__ = ["CURVES", "EPISODE_STEPS", "LAMBDA_KEY", "curve_chart", "env_cost_limit",
           "is_lagrangian", "learning_curves"]

EPISODE_STEPS = 1000  # T: Safety Gym episodes are 1000 steps, so the rho_c target is d/T
LAMBDA_KEY = "lagrange/lambda"
CURVES = (  # (metric key, chart title, y label, reference line kind)
    ("train/ep_ret", "Average episodic return", "AverageEpRet", None),
    ("train/ep_cost", "Average episodic cost", "AverageEpCost", "d"),
    ("train/cost_rate", "Cost rate", "CostRate", "d/T"),
)


def is_lagrangian(algorithm: str) -> bool:
    """Whether λ is a learned multiplier worth plotting (PPO-/TRPO-/PID-Lagrangian, and
    every other method that learns one: `sac_pid`, `trpo_pid`, RCPO, FOCOPS, ...).

    Every algorithm logs `lagrange/lambda` (0 when unconstrained; CPO logs its ν), so the
    metric's presence cannot decide. The name does ("lagrang"), or else the registered
    config: a gradient multiplier's `lagrangian_lr` or a PID controller's gain `kp`. A key
    not registered here (a plugin's, read from a record) falls back to the name alone.
    """
    if "lagrang" in algorithm.lower():
        return True
    from safex.algorithms import registry

    try:
        fields = registry.config_class(algorithm).model_fields
    except (LookupError, ImportError, AttributeError):
        return False
    return "lagrangian_lr" in fields or "kp" in fields


def env_cost_limit(run_df: pd.DataFrame, env: str, override: float | None) -> float:
    """d of one env: the explicit override, else the most common limit of its runs."""
    if override is not None:
        return float(override)
    limits = run_df.loc[run_df["env"] == env, "cost_limit"].dropna()
    return float(limits.mode().iloc[0]) if not limits.empty else 25.0


def curve_chart(curves: pd.DataFrame, *, env: str, series: str, names: Sequence[str],
                colors: Mapping[str, str], title: str, y_label: str, x_label: str,
                refs: Sequence[RefLine], slug: str) -> Chart:
    """One env's curve of a `curve_frame`: mean line and mean ± std band per series."""
    c = curves[(curves["env"] == env) & curves[series].isin(list(names))]
    frame = pd.DataFrame({"series": c[series], "x": c["x"], "mean": c["mean"],
                          "lo": c["mean"] - c["std"], "hi": c["mean"] + c["std"]})
    full = f"{env}: {title}"
    fig = band_figure(frame, title=full, x_label=x_label, y_label=y_label, colors=colors,
                      refs=refs, order=[n for n in names if n in set(frame["series"])])
    return Chart(slug, full, fig)


def _refs(kind: str | None, d: float) -> list[RefLine]:
    if kind == "d":
        return [RefLine(d, f"d = {format_number(d)}")]
    if kind == "d/T":
        return [RefLine(d / EPISODE_STEPS, f"d/T = {format_number(d / EPISODE_STEPS)}")]
    return []


def _env_part(env: str, env_runs: pd.DataFrame, curves: Mapping[str, pd.DataFrame],
              colors: Mapping[str, str], d: float, x_label: str) -> tuple[str, list[Chart]]:
    names = sorted(env_runs["variant"].unique())
    charts = [curve_chart(curves[key], env=env, series="variant", names=names,
                          colors=colors, title=title, y_label=y_label, x_label=x_label,
                          refs=_refs(kind, d), slug=f"curve-{env}-{key}")
              for key, title, y_label, kind in CURVES]
    lag = sorted(env_runs.loc[env_runs["algorithm"].map(is_lagrangian), "variant"].unique())
    lam = curves[LAMBDA_KEY]
    if lag and not lam[(lam["env"] == env) & lam["variant"].isin(lag)].empty:
        charts.append(curve_chart(lam, env=env, series="variant", names=lag, colors=colors,
                                  title="Lagrange multiplier λ", y_label="λ", x_label=x_label,
                                  refs=[], slug=f"curve-{env}-lambda"))
    seeds = env_runs.groupby("variant")["seed"].nunique()
    note = ", ".join(f"{a}: {int(n)} seed{'s' if n != 1 else ''}" for a, n in seeds.items())
    body = (f'<section class="env" id="env-{esc(env)}"><h3>{esc(env)}</h3>'
            f'<p class="note">Mean over seeds with ±1 std band (population std; {esc(note)}); '
            f"d = {esc(format_number(d))}, T = {EPISODE_STEPS}.</p>"
            f"{charts_row(charts)}</section>")
    return body, charts


def learning_curves(run_df: pd.DataFrame, history: pd.DataFrame, *, env_order: Sequence[str],
                    cost_limit: float | None, x_label: str) -> Section:
    """Figures 7.7-7.9 for every env of the sweep, in slate order.

    One series per variant (`run_df["variant"]`): an algorithm's grid points are not
    seeds of one config, so they are never averaged together; without a grid a variant
    is just the algorithm.
    """
    keys = [k for k, *_ in CURVES] + [LAMBDA_KEY]
    curves = {k: curve_frame(run_df, history, k, by=("env", "variant")) for k in keys}
    colors = color_map(run_df["variant"].tolist())
    parts, charts = [], []
    for env in env_order:
        body, env_charts = _env_part(env, run_df[run_df["env"] == env], curves, colors,
                                     env_cost_limit(run_df, env, cost_limit), x_label)
        parts.append(body)
        charts += env_charts
    nav = " ".join(f'<a href="#env-{esc(e)}">{esc(e)}</a>' for e in env_order)
    note = ('<p class="note">Dashed red lines: the cost limit d for episodic cost, d/T for '
            "the cumulative cost rate. λ traces for the Lagrangian algorithms. "
            f"Envs: {nav}</p>")
    return Section("curves", "Learning curves (Figures 7.7–7.9)", note + "".join(parts),
                   charts)
