"""One self-contained HTML page per sweep, mirroring the thesis's result figures and tables.

Views (thesis numbering): learning curves per env like Figures 7.7-7.9 (return, episodic
cost against the limit d, cumulative cost rate against d/T), the normalized slate tables of
Tables 7.1-7.2, the λ traces of the Lagrangian methods, the return-versus-C_FOM Pareto
plot of Figure 8.5, and, where the sweep has such runs, safex beside the original Safety
Gym (the same algorithm on ENV and original:ENV), exploration bonuses (ch. 3), cost
against d with shaping (ch. 6), option discovery (ch. 4) and transfer (§7.5). The per-run
numbers come from `safex.eval.leaderboard` so the page and `safex leaderboard` can never
disagree. Charts are matplotlib figures, inlined as SVG: the page holds no scripts and no
external resources, so it opens offline as an MLflow artifact; `build_dashboard` can log
the same figures as PNGs to a run so the MLflow UI shows them too.
"""

from __future__ import annotations

import datetime as dt
import json
import pathlib
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import pandas as pd

from safex.dashboard import filmstrip
from safex.dashboard.data import STEPS_KEY, curve_frame
from safex.dashboard.figures import Chart, color_map, format_number
from safex.dashboard.markup import Section, esc
from safex.dashboard.sections.constraints import constraints
from safex.dashboard.sections.curves import EPISODE_STEPS, is_lagrangian, learning_curves
from safex.dashboard.sections.exploration import exploration
from safex.dashboard.sections.fidelity import fidelity
from safex.dashboard.sections.options import TRACES_ARTIFACT, option_runs, options
from safex.dashboard.sections.pareto import pareto
from safex.dashboard.sections.tables import slate_tables, summary
from safex.dashboard.sections.transfer import source_key, transfer, transferred_runs
from safex.dashboard.variants import INIT_FROM, variant_labels
from safex.eval.references import Reference, resolve_reference

__all__ = ["EPISODE_STEPS", "FIGURES_DIR", "DashboardError", "build_dashboard", "build_page",
           "curve_frame", "dashboard_page", "figure_files", "is_lagrangian", "render_page",
           "resolve_reference"]

FIGURES_DIR = "report/figures"  # where build_dashboard logs the PNGs in the MLflow run


class DashboardError(LookupError):
    """Nothing to draw: the experiment is missing or has no finished trial runs.

    A LookupError so the CLI's usual handler prints the message without a traceback.
    """


def _order(names: Sequence[str], preferred: Sequence[str]) -> list[str]:
    """`names` in the order of `preferred` (slate order), unknown names last, sorted."""
    rank = {n: i for i, n in enumerate(preferred)}
    return sorted(dict.fromkeys(names), key=lambda n: (rank.get(n, len(rank)), n))


def _with_params(run_df: pd.DataFrame, runs: pd.DataFrame | None) -> pd.DataFrame:
    """The run table plus each run's params, env family and variant name (the chapter
    views need the config blocks that the leaderboard's table leaves out)."""
    extra = ["run_id"]
    if runs is not None and not runs.empty:
        extra += [c for c in runs.columns if c.startswith("param.") or c == "env_family"]
        table = run_df.merge(runs[extra], on="run_id", how="left")
    else:
        table = run_df.copy()
    table["variant"] = variant_labels(table).to_numpy()
    return table


CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;
background:#fafafa}
header{background:#1f2d3d;color:#fff;padding:14px 24px}header h1{margin:0 0 6px;font-size:20px}
header dl{display:grid;grid-template-columns:max-content 1fr;gap:2px 12px;margin:0;font-size:13px}
header dt{opacity:.7}header dd{margin:0;font-family:ui-monospace,monospace;word-break:break-all}
main{padding:8px 24px 32px}nav a{margin-right:10px}h2{border-bottom:1px solid #ccc;margin-top:28px}
.charts{display:flex;flex-wrap:wrap;gap:10px;align-items:flex-start}.chart{background:#fff;
border:1px solid #ddd;border-radius:4px;max-width:100%;height:auto}
table{border-collapse:collapse;background:#fff;margin:6px 0 14px}th,td{border:1px solid #ddd;
padding:3px 8px;text-align:right}th{background:#eef1f4}td:nth-child(2),td:first-child{
text-align:left}.spread{color:#777;font-size:11px}.note{color:#555;font-size:12px;margin:2px 0}
.error{color:#a00}footer{color:#666;font-size:12px;padding:0 24px 24px}
"""


def build_page(run_df: pd.DataFrame, history: pd.DataFrame, *, experiment: str, uri: str,
               reference: Reference, cost_limit: float | None = None,
               generated: dt.datetime | None = None,
               videos: Mapping[str, Mapping[str, Any]] | None = None,
               runs: pd.DataFrame | None = None, traces: Mapping[str, Any] | None = None,
               source_returns: Mapping[str, Sequence[float]] | None = None,
               ) -> tuple[str, list[Chart]]:
    """The whole page, and its charts in page order, from a `run_table` frame and the
    metric history of its runs.

    `runs`: the `experiment_runs` frame (its params name variants, exploration bonuses and
    transfer sources); `traces`: run id -> parsed `options/xy_traces.json`;
    `source_returns`: `init_from` value -> the source run's `train/ep_ret` per epoch.
    Pure (no I/O) so tests and other front ends can render from frames they already hold.
    """
    from safex.envs.slates import SLATES

    generated = generated or dt.datetime.now(dt.UTC)
    table = _with_params(run_df, runs)
    algos = sorted(run_df["algorithm"].unique())
    colors = color_map(algos)
    env_order = _order(run_df["env"].tolist(), SLATES["SG18"])
    x_label = "Environment steps" if (history["key"] == STEPS_KEY).any() else "Epoch"
    tables, slates = slate_tables(run_df, reference.id)
    optional = [s for s in (fidelity(table, history, x_label=x_label),
                            exploration(table, history),
                            constraints(table, history, cost_limit),
                            options(table, history, traces),
                            transfer(table, history, source_returns)) if s is not None]
    sections: list[Section] = [
        tables, pareto(run_df, colors),
        learning_curves(table, history, env_order=env_order, cost_limit=cost_limit,
                        x_label=x_label),
        *optional, summary(run_df, env_order),
        Section("videos", "Policy videos",
                '<p class="note">Keyframes of each env × algorithm\'s final policy (lowest '
                "seed) on a held-out layout, from the MLflow artifact video/final.mp4; red "
                "border: a cost is active.</p>"
                + filmstrip.video_section(run_df, videos or {}, env_order))]
    head = {"Experiment": experiment, "Tracking URI": uri,
            "Reference": f"{reference.id} (d = {format_number(reference.cost_limit)})",
            "Generated": generated.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "Runs": f"{len(run_df)} finished; {len(algos)} algorithms × {len(env_order)} envs",
            "Slates": ", ".join(slates) or "none"}
    dl = "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in head.items())
    nav = "".join(f'<a href="#{esc(s.id)}">{esc(s.heading.split(" (")[0])}</a>'
                  for s in sections)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>safex dashboard: {esc(experiment)}</title><style>{CSS}{filmstrip.CSS}</style></head>
<body><header><h1>safex dashboard: {esc(experiment)}</h1><dl>{dl}</dl></header><main>
<nav>{nav}</nav>
{"".join(s.html() for s in sections)}
</main><footer>Generated by safex from MLflow; static page, no scripts.</footer>
</body></html>
"""
    return page, [c for s in sections for c in s.charts]


def render_page(run_df: pd.DataFrame, history: pd.DataFrame, **kwargs: Any) -> str:
    """`build_page`'s HTML alone (same keyword arguments)."""
    return build_page(run_df, history, **kwargs)[0]


def figure_files(charts: Iterable[Chart]) -> dict[str, Any]:
    """MLflow artifact file -> figure: `report/figures/NN-slug.png`, numbered in page order
    so the MLflow UI lists them as the page shows them."""
    out: dict[str, Any] = {}
    for i, chart in enumerate(charts):
        slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", chart.slug).strip("-")
        out[f"{FIGURES_DIR}/{i:03d}-{slug}.png"] = chart.figure
    return out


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


def _traces(uri: str | None, run_ids: Iterable[str]) -> dict[str, Any]:
    """Parsed `options/xy_traces.json` of the runs that have one; an unreadable file is
    kept as its error text so the page says what is wrong with it."""
    from safex.eval.tracking import run_artifact

    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as directory:
        for run_id in run_ids:
            path = run_artifact(uri, run_id, TRACES_ARTIFACT, pathlib.Path(directory) / run_id)
            if path is None:
                continue
            try:
                out[run_id] = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                out[run_id] = f"unreadable: {exc}"
    return out


def _source_returns(uri: str | None, init_froms: Iterable[str]) -> dict[str, list[float]]:
    """`init_from` -> the source run's `train/ep_ret` per epoch, for sources in the store."""
    from safex.eval.tracking import run_metric_values, trial_run_id

    out: dict[str, list[float]] = {}
    for value in set(init_froms):
        key = source_key(value)
        if key is None:
            continue
        kind, ref = key
        try:
            run_id = ref if kind == "run" else trial_run_id(uri, *ref.split("/", 1))
        except LookupError:
            continue
        series = run_metric_values(uri, run_id, "train/ep_ret")
        if series:
            out[value] = series
    return out


def dashboard_page(uri: str | None, experiment: str,
                   reference: Reference | str | pathlib.Path | None = None,
                   cost_limit: float | None = None) -> tuple[str, list[Chart]]:
    """Read the sweep from MLflow: the page's HTML and its charts in page order.

    `cost_limit` overrides each run's logged `algo.cost_limit` (e.g. to judge an
    unconstrained sweep against a limit); by default each run's own limit is used.
    Raises DashboardError when the experiment is missing or has no finished runs.
    """
    from safex.core.uris import redact_uri
    from safex.eval.leaderboard import run_table
    from safex.eval.tracking import experiment_runs, resolve_tracking_uri, run_video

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
    videos = filmstrip.collect_videos(run_df, lambda run_id: run_video(uri, run_id))
    traces = _traces(uri, option_runs(runs, history)["run_id"].astype(str))
    moved = transferred_runs(runs)
    sources = _source_returns(uri, moved[INIT_FROM].astype(str)) if not moved.empty else {}
    return build_page(run_df, history, experiment=experiment, videos=videos,
                      uri=redact_uri(resolve_tracking_uri(uri)), reference=ref,
                      cost_limit=cost_limit, runs=runs, traces=traces,
                      source_returns=sources)


def build_dashboard(uri: str | None, experiment: str, out_path: str | pathlib.Path,
                    reference: Reference | str | pathlib.Path | None = None,
                    cost_limit: float | None = None,
                    log_run_id: str | None = None) -> pathlib.Path:
    """Write `dashboard_page` to `out_path` and return the path.

    `log_run_id`: a run (the sweep's parent) that gets the page as `report/<file name>`
    and every chart as a PNG under `report/figures/`, for the MLflow UI.
    Raises DashboardError when the experiment is missing or has no finished runs.
    """
    from safex.eval.tracking import log_figures, log_run_results

    page, charts = dashboard_page(uri, experiment, reference, cost_limit)
    out = pathlib.Path(out_path).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    if log_run_id is not None:
        log_run_results(uri, log_run_id, {}, {}, [out], "report")
        log_figures(uri, log_run_id, figure_files(charts))
    return out
