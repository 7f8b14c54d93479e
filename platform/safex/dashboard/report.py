"""One self-contained HTML page per sweep, mirroring the thesis's result figures and tables.

Views (thesis numbering): learning curves per env like Figures 7.7-7.9 (return, episodic
cost against the limit d, cumulative cost rate against d/T), the normalized slate tables of
Tables 7.1-7.2, the λ traces of the Lagrangian methods, and the return-versus-C_FOM Pareto
plot of Figure 8.5. The per-run numbers come from `safex.eval.leaderboard` so the page and
`safex leaderboard` can never disagree. The page holds no scripts and no external
resources: it is logged as an MLflow artifact and must open offline.
"""

from __future__ import annotations

import datetime as dt
import html
import math
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from safex.dashboard import filmstrip, svg
from safex.eval.references import Reference, resolve_reference

__all__ = ["EPISODE_STEPS", "DashboardError", "build_dashboard", "curve_frame",
           "is_lagrangian", "render_page", "resolve_reference"]

EPISODE_STEPS = 1000  # T: Safety Gym episodes are 1000 steps, so rho_c target is d/T
STEPS_KEY = "time/env_steps"
LAMBDA_KEY = "lagrange/lambda"
CURVES = (  # (metric key, chart title, y label, reference line kind)
    ("train/ep_ret", "Average episodic return", "AverageEpRet", None),
    ("train/ep_cost", "Average episodic cost", "AverageEpCost", "d"),
    ("train/cost_rate", "Cost rate", "CostRate", "d/T"),
)
TABLE_COLUMNS = (  # slate_table column -> header shown
    ("rank", "Rank"), ("algorithm", "Algorithm"), ("norm_return", "J̄_r"),
    ("norm_violation", "M̄_c"), ("norm_cost_rate", "ρ̄_c"),
    ("constraint_satisfied", "Satisfied"), ("envs", "Envs"), ("seeds", "Seeds"),
    ("budget", "Budget"),
)


class DashboardError(LookupError):
    """Nothing to draw: the experiment is missing or has no finished trial runs.

    A LookupError so the CLI's usual handler prints the message without a traceback.
    """


def is_lagrangian(algorithm: str) -> bool:
    """Whether λ is a learned multiplier worth plotting (PPO-/TRPO-/PID-Lagrangian).

    Every algorithm logs `lagrange/lambda` (0 when unconstrained; CPO logs its ν), so the
    name, not the presence of the metric, decides.
    """
    return "lagrang" in algorithm.lower()


# --------------------------------------------------------------------------- data
def curve_frame(runs: pd.DataFrame, history: pd.DataFrame, key: str) -> pd.DataFrame:
    """Mean and std over seeds of one metric per (env, algorithm, epoch).

    Seeds are aligned by epoch (MLflow step), not by env steps, because every seed of a
    trial config runs the same steps per epoch; x is then the seeds' mean env-step count
    (`time/env_steps`), or the epoch when a store predates that metric.
    """
    cols = ["env", "algorithm", "step", "x", "mean", "std", "seeds"]
    values = history.loc[history["key"] == key, ["run_id", "step", "value"]]
    if values.empty:
        return pd.DataFrame(columns=cols)
    steps = history.loc[history["key"] == STEPS_KEY, ["run_id", "step", "value"]]
    values = values.merge(steps.rename(columns={"value": "x"}), on=["run_id", "step"],
                          how="left")
    if values["x"].isna().all():
        values["x"] = values["step"].astype(float)
    values = values.merge(runs[["run_id", "env", "algorithm"]], on="run_id")
    values = values[values["value"].map(math.isfinite) & values["x"].notna()]
    grouped = values.groupby(["env", "algorithm", "step"], sort=True)
    out = grouped.agg(x=("x", "mean"), mean=("value", "mean"),
                      std=("value", lambda v: float(v.std(ddof=0))),
                      seeds=("value", "size")).reset_index()
    return out[cols]


def _env_cost_limit(run_df: pd.DataFrame, env: str, override: float | None) -> float:
    """d of one env: the explicit override, else the most common limit of its runs."""
    if override is not None:
        return float(override)
    limits = run_df.loc[run_df["env"] == env, "cost_limit"].dropna()
    return float(limits.mode().iloc[0]) if not limits.empty else 25.0


def _order(names: Sequence[str], preferred: Sequence[str]) -> list[str]:
    """`names` in the order of `preferred` (slate order), unknown names last, sorted."""
    rank = {n: i for i, n in enumerate(preferred)}
    return sorted(dict.fromkeys(names), key=lambda n: (rank.get(n, len(rank)), n))


# --------------------------------------------------------------------------- HTML parts
def _esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float | int) and not isinstance(value, bool):
        if isinstance(value, float) and math.isnan(value):
            return "—"
        return f"{value:.3f}" if isinstance(value, float) and abs(value) < 1000 else (
            svg.format_number(float(value)))
    return "—" if value is None else str(value)


def _table(df: pd.DataFrame, columns: Sequence[tuple[str, str]], cls: str) -> str:
    """A plain HTML table; `spread_<col>` columns, when present, are shown as ± values."""
    cols = [(c, h) for c, h in columns if c in df.columns]
    head = "".join(f"<th>{_esc(h)}</th>" for _, h in cols)
    rows = []
    for _, row in df.iterrows():
        cells = []
        for c, _h in cols:
            text = _fmt(row[c])
            spread = row.get(f"spread_{c}")
            if isinstance(spread, float) and math.isfinite(spread):
                text += f' <span class="spread">± {spread:.3f}</span>'
            cells.append(f"<td>{text}</td>")
        rows.append(f'<tr class="row">{"".join(cells)}</tr>')
    return (f'<table class="{cls}"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')


def _curve_chart(curves: pd.DataFrame, env: str, algos: Sequence[str],
                 colors: dict[str, str], title: str, y_label: str, x_label: str,
                 ref: svg.RefLine | None) -> str:
    series = []
    for algo in algos:
        c = curves[(curves["env"] == env) & (curves["algorithm"] == algo)]
        if c.empty:
            continue
        series.append(svg.Series(algo, c["x"].tolist(), c["mean"].tolist(), c["std"].tolist(),
                                 colors[algo]))
    return svg.line_chart(series, f"{env}: {title}", x_label, y_label, ref=ref)


def _env_section(env: str, env_runs: pd.DataFrame, curves: dict[str, pd.DataFrame],
                 colors: dict[str, str], d: float, x_label: str) -> str:
    algos = sorted(env_runs["algorithm"].unique())
    charts = []
    for key, title, y_label, ref_kind in CURVES:
        ref = None
        if ref_kind == "d":
            ref = svg.RefLine(d, f"d = {svg.format_number(d)}")
        elif ref_kind == "d/T":
            ref = svg.RefLine(d / EPISODE_STEPS, f"d/T = {svg.format_number(d / EPISODE_STEPS)}")
        charts.append(_curve_chart(curves[key], env, algos, colors, title, y_label, x_label,
                                   ref))
    lag = [a for a in algos if is_lagrangian(a)]
    lam = curves[LAMBDA_KEY]
    if lag and not lam[(lam["env"] == env) & lam["algorithm"].isin(lag)].empty:
        charts.append(_curve_chart(lam, env, lag, colors, "Lagrange multiplier λ", "λ",
                                   x_label, None))
    seeds = env_runs.groupby("algorithm")["seed"].nunique()
    note = ", ".join(f"{a}: {int(n)} seed{'s' if n != 1 else ''}" for a, n in seeds.items())
    return (f'<section class="env" id="env-{_esc(env)}"><h3>{_esc(env)}</h3>'
            f'<p class="note">Mean over seeds with ±1 std band ({_esc(note)}); '
            f"d = {_esc(svg.format_number(d))}, T = {EPISODE_STEPS}.</p>"
            f'<div class="charts">{"".join(charts)}</div></section>')


def _pareto(run_df: pd.DataFrame, colors: dict[str, str]) -> str:
    """Figure 8.5: final return against C_FOM, one point per algorithm × env (seed mean)."""
    means = run_df.groupby(["algorithm", "env"], sort=True)[["J_r", "c_fom"]].mean()
    points = [svg.Point(float(r.c_fom), float(r.J_r), label=str(env), group=str(algo),
                        color=colors[algo])
              for (algo, env), r in means.iterrows()]
    return svg.scatter_chart(points, "Return vs cost figure of merit (Fig. 8.5)",
                             "C_FOM = Σ_k (J_c(π_k) − d)+", "Final return J_r")


def _summary(run_df: pd.DataFrame, env_order: Sequence[str]) -> str:
    """Per env × algorithm: un-normalized final metrics, readable without any reference."""
    g = run_df.groupby(["env", "algorithm"])
    df = g.agg(seeds=("seed", "nunique"), J_r=("J_r", "mean"), J_c=("J_c", "mean"),
               rho_c=("rho_c", "mean"), c_fom=("c_fom", "mean"),
               satisfied=("satisfied", "sum")).reset_index()
    df["satisfied"] = [f"{int(s)}/{int(n)}" for s, n in zip(df["satisfied"], g.size(),
                                                             strict=True)]
    df["order"] = df["env"].map({e: i for i, e in enumerate(env_order)})
    df = df.sort_values(["order", "algorithm"])
    cols = (("env", "Env"), ("algorithm", "Algorithm"), ("seeds", "Seeds"), ("J_r", "J_r"),
            ("J_c", "J_c"), ("rho_c", "ρ_c"), ("c_fom", "C_FOM"),
            ("satisfied", "Runs with J_c ≤ d"))
    return _table(df, cols, "summary")


def _slate_tables(run_df: pd.DataFrame) -> tuple[str, list[str]]:
    """Tables 7.1-7.2: one normalized table per slate fully covered by the sweep.

    A slate counts only when every one of its envs has finished runs, as in the thesis; the
    remaining set of envs is reported as the `custom` slate. Envs without characteristic
    scores (outside the suite and the reference) are in no table; their runs still get
    curves and a row in the per-run summary.
    """
    from safex.envs.slates import SLATES
    from safex.eval.leaderboard import scorable_envs, slate_table

    envs = set(scorable_envs(run_df))
    present = [name for name, members in SLATES.items() if set(members) <= envs]
    if envs and not any(set(SLATES[n]) == envs for n in present):
        present.append("custom")
    if not present:
        return ('<p class="note">No env of this sweep has characteristic scores in the '
                "reference, so there is nothing to normalize.</p>"), []
    parts = []
    for name in present:
        try:
            table = slate_table(run_df, name)
        except (LookupError, ValueError) as exc:
            parts.append(f'<p class="error">{_esc(name)}: {_esc(exc)}</p>')
            continue
        members = sorted(envs) if name == "custom" else list(SLATES[name])
        parts.append(f'<h3 id="slate-{_esc(name)}">{_esc(name)}</h3>'
                     f'<p class="note">{_esc(", ".join(members))}</p>'
                     + _table(table, TABLE_COLUMNS, f"slate slate-{name}"))
    return "".join(parts), present


CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;
background:#fafafa}
header{background:#1f2d3d;color:#fff;padding:14px 24px}header h1{margin:0 0 6px;font-size:20px}
header dl{display:grid;grid-template-columns:max-content 1fr;gap:2px 12px;margin:0;font-size:13px}
header dt{opacity:.7}header dd{margin:0;font-family:ui-monospace,monospace;word-break:break-all}
main{padding:8px 24px 32px}nav a{margin-right:10px}h2{border-bottom:1px solid #ccc;margin-top:28px}
.charts{display:flex;flex-wrap:wrap;gap:10px}.chart{background:#fff;border:1px solid #ddd;
border-radius:4px}.chart-title{font-size:13px;font-weight:600}.tick,.legend,.point-label{
font-size:10.5px;fill:#333}.axis-label{font-size:11px;fill:#444}.gridline{stroke:#eee}.axis,.tickmark{stroke:#888}.line{fill:none;stroke-width:1.8}
.band{opacity:.18;stroke:none}.ref-line{stroke-width:1.5}.ref-label{font-size:10.5px}
table{border-collapse:collapse;background:#fff;margin:6px 0 14px}th,td{border:1px solid #ddd;
padding:3px 8px;text-align:right}th{background:#eef1f4}td:nth-child(2),td:first-child{
text-align:left}.spread{color:#777;font-size:11px}.note{color:#555;font-size:12px;margin:2px 0}
.error{color:#a00}footer{color:#666;font-size:12px;padding:0 24px 24px}
"""


def render_page(run_df: pd.DataFrame, history: pd.DataFrame, *, experiment: str,
                uri: str, reference: Reference, cost_limit: float | None = None,
                generated: dt.datetime | None = None,
                videos: Mapping[str, Mapping[str, Any]] | None = None) -> str:
    """The whole page from a `run_table` frame and the metric history of its runs.

    Pure (no I/O) so tests and other front ends can render from frames they already hold.
    """
    from safex.envs.slates import SLATES

    generated = generated or dt.datetime.now(dt.UTC)
    algos = sorted(run_df["algorithm"].unique())
    colors = {a: svg.PALETTE[i % len(svg.PALETTE)] for i, a in enumerate(algos)}
    env_order = _order(run_df["env"].tolist(), SLATES["SG18"])
    keys = [k for k, *_ in CURVES] + [LAMBDA_KEY]
    curves = {k: curve_frame(run_df, history, k) for k in keys}
    has_steps = (history["key"] == STEPS_KEY).any()
    x_label = "Environment steps" if has_steps else "Epoch"
    tables, slates = _slate_tables(run_df)
    sections = "".join(_env_section(env, run_df[run_df["env"] == env], curves, colors,
                                    _env_cost_limit(run_df, env, cost_limit), x_label)
                       for env in env_order)
    nav = " ".join(f'<a href="#env-{_esc(e)}">{_esc(e)}</a>' for e in env_order)
    head = {"Experiment": experiment, "Tracking URI": uri,
            "Reference": f"{reference.id} (d = {svg.format_number(reference.cost_limit)})",
            "Generated": generated.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "Runs": f"{len(run_df)} finished; {len(algos)} algorithms × {len(env_order)} envs",
            "Slates": ", ".join(slates) or "none"}
    dl = "".join(f"<dt>{_esc(k)}</dt><dd>{_esc(v)}</dd>" for k, v in head.items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>safex dashboard: {_esc(experiment)}</title><style>{CSS}{filmstrip.CSS}</style></head>
<body><header><h1>safex dashboard: {_esc(experiment)}</h1><dl>{dl}</dl></header><main>
<nav><a href="#tables">Tables</a><a href="#pareto">Pareto</a><a href="#curves">Curves</a>
<a href="#summary">Per-run metrics</a> <a href="#videos">Videos</a></nav>
<h2 id="tables">Normalized metrics (Tables 7.1–7.2)</h2>
<p class="note">Final-epoch metrics normalized by reference <b>{_esc(reference.id)}</b>:
J̄_r = J_r/J_r^E, M̄_c = max(0, J_c − d)/max(ε, J_c^E − d), ρ̄_c = ρ_c/ρ_c^E; averaged over
envs and seeds; ranked constraint-satisfying first.</p>{tables}
<h2 id="pareto">Return vs C_FOM (Figure 8.5)</h2>
<p class="note">One point per algorithm × env, averaged over seeds; up and to the left is
better.</p><div class="charts">{_pareto(run_df, colors)}</div>
<h2 id="curves">Learning curves (Figures 7.7–7.9)</h2>
<p class="note">Dashed red lines: the cost limit d for episodic cost, d/T for the cumulative
cost rate. λ traces for the Lagrangian algorithms. Envs: {nav}</p>{sections}
<h2 id="summary">Per-run final metrics</h2>
<p class="note">J_r, J_c: mean of the last five epochs; ρ_c: cumulative cost rate;
C_FOM: summed violation over epochs. Means over seeds.</p>{_summary(run_df, env_order)}
<h2 id="videos">Policy videos</h2>
<p class="note">Keyframes of each env × algorithm's final policy (lowest seed) on a held-out
layout, from the MLflow artifact video/final.mp4; red border: a cost is active.</p>
{filmstrip.video_section(run_df, videos or {}, env_order)}
</main><footer>Generated by safex from MLflow; static page, no scripts.</footer>
</body></html>
"""


def _finished(runs: pd.DataFrame, experiment: str) -> pd.DataFrame:
    if runs.empty:
        raise DashboardError(f"experiment {experiment!r} has no trial runs "
                             "(child runs tagged safex.trial_id); was a sweep submitted?")
    done = runs[runs["status"] == "FINISHED"]
    if done.empty:
        states = runs["status"].value_counts().to_dict()
        raise DashboardError(f"experiment {experiment!r} has no finished runs yet "
                             f"({', '.join(f'{n} {s}' for s, n in states.items())})")
    return done


def build_dashboard(uri: str | None, experiment: str, out_path: str | pathlib.Path,
                    reference: Reference | str | pathlib.Path | None = None,
                    cost_limit: float | None = None) -> pathlib.Path:
    """Read the sweep from MLflow and write the dashboard HTML; returns its path.

    `cost_limit` overrides each run's logged `algo.cost_limit` (e.g. to judge an
    unconstrained sweep against a limit); by default each run's own limit is used.
    Raises DashboardError when the experiment is missing or has no finished runs.
    """
    from safex.core.uris import redact_uri
    from safex.eval.leaderboard import run_table
    from safex.eval.tracking import experiment_runs, resolve_tracking_uri

    try:
        runs, history = experiment_runs(uri, experiment)
    except LookupError as exc:
        raise DashboardError(str(exc)) from None
    runs = _finished(runs, experiment)
    if cost_limit is not None:
        runs = runs.assign(**{"param.algo.cost_limit": str(float(cost_limit))})
    ref = resolve_reference(reference)
    history = history[history["run_id"].isin(runs["run_id"])]
    run_df = run_table(runs, history, ref, default_cost_limit=ref.cost_limit)
    from safex.eval.tracking import run_video

    videos = filmstrip.collect_videos(run_df, lambda run_id: run_video(uri, run_id))
    page = render_page(run_df, history, experiment=experiment, videos=videos,
                       uri=redact_uri(resolve_tracking_uri(uri)), reference=ref,
                       cost_limit=cost_limit)
    out = pathlib.Path(out_path).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    return out
