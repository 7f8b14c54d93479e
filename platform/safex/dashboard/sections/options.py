"""Thesis ch. 4 option discovery, per run: E[log P_D(c|τ)] (`options/log_p`), the
decoder's accuracy (`options/accuracy`) and the number of contexts K (`options/K`, which
the curriculum grows) per iteration, and the x-y paths of every context in one plane.

The paths come from the run's artifact `options/xy_traces.json`:
``{"env": ENV, "contexts": {"0": [[x, y], ...], "1": [...]}}``; a run without it gets
the diagnostics only, a malformed one a note saying what is wrong.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from safex.dashboard.data import run_series
from safex.dashboard.figures import Chart, panels_figure, trajectory_figure
from safex.dashboard.markup import Section, charts_row, esc

__all__ = ["PANELS", "TRACES_ARTIFACT", "option_runs", "options", "parse_traces"]

TRACES_ARTIFACT = "options/xy_traces.json"
PANELS = (("options/log_p", "E[log P_D(c|τ)]"), ("options/accuracy", "Decoder accuracy"),
          ("options/K", "Contexts K"))


def parse_traces(data: Any) -> dict[str, list[list[float]]]:
    """The contexts of an `options/xy_traces.json` document, checked; ValueError naming
    the first problem otherwise."""
    if not isinstance(data, Mapping) or not isinstance(data.get("contexts"), Mapping):
        raise ValueError(f"{TRACES_ARTIFACT} must be an object with a 'contexts' object")
    out = {}
    for key, points in data["contexts"].items():
        if not str(key).isdigit():
            raise ValueError(f"{TRACES_ARTIFACT}: context key {key!r} is not an index")
        ok = isinstance(points, list) and all(
            isinstance(p, list) and len(p) == 2
            and all(isinstance(v, int | float) and math.isfinite(v) for v in p)
            for p in points)
        if not ok:
            raise ValueError(f"{TRACES_ARTIFACT}: context {key} must be a list of [x, y] "
                             "pairs of finite numbers")
        out[str(key)] = [[float(x), float(y)] for x, y in points]
    return out


def option_runs(runs: pd.DataFrame, history: pd.DataFrame) -> pd.DataFrame:
    """The runs that log `options/log_p`, ordered by env, variant, seed."""
    ids = set(history.loc[history["key"] == PANELS[0][0], "run_id"])
    chosen = runs[runs["run_id"].isin(ids)]
    return chosen.sort_values([c for c in ("env", "variant", "seed", "run_id")
                               if c in chosen.columns])


def _run_part(row: Mapping[str, Any], history: pd.DataFrame,
              traces: Mapping[str, Any]) -> tuple[str, list[Chart]]:
    run_id = str(row["run_id"])
    name = f"{row.get('variant') or row['algorithm']} on {row['env']}, seed {row['seed']}"
    panels = [(run_series(history, run_id, key).rename(columns={"step": "x", "value": "y"}),
               label) for key, label in PANELS]
    slug = f"options-{row.get('trial_id') or 'run'}-{run_id[:8]}"
    charts = [Chart(f"{slug}-diagnostics", f"{name}: option discovery",
                    panels_figure(panels, title=f"{name}", x_label="Iteration"),
                    kind="panels")]
    note = ""
    raw = traces.get(run_id)
    if raw is not None:
        try:
            contexts = parse_traces(raw)
            title = f"{name}: x-y paths per context"
            charts.append(Chart(f"{slug}-paths", title, trajectory_figure(
                contexts, title=f"x-y paths per context, seed {row['seed']}"), kind="paths"))
        except ValueError as exc:
            note = f'<p class="error">{esc(exc)}</p>'
    else:
        note = f'<p class="note">No {TRACES_ARTIFACT} logged for this run.</p>'
    body = (f'<section class="option-run" id="options-{esc(run_id)}"><h3>{esc(name)}</h3>'
            f"{note}{charts_row(charts)}</section>")
    return body, charts


def options(runs: pd.DataFrame, history: pd.DataFrame,
            traces: Mapping[str, Any] | None = None) -> Section | None:
    """One block per option-discovery run, or None when the sweep has none.

    `traces`: run id -> the parsed JSON of its `options/xy_traces.json` (runs without one
    are absent).
    """
    chosen = option_runs(runs, history)
    if chosen.empty:
        return None
    parts, charts = [], []
    for row in chosen.to_dict("records"):
        body, run_charts = _run_part(row, history, traces or {})
        parts.append(body)
        charts += run_charts
    note = ('<p class="note">Per run and iteration: the decoder\'s mean log-probability of '
            "the true context, its accuracy and the number of contexts K in use; beside it, "
            "one episode's x-y path for every context.</p>")
    return Section("options", "Option discovery (Chapter 4)", note + "".join(parts), charts)
