"""safex against the original Safety Gym (issue 12 §3): the same algorithm and seeds trained
natively (``PointGoal1``) and through the bridge (``original:PointGoal1``), side by side.

Per env that has both: return and episodic cost (against d) per iteration, seed mean ± 1
std, one series per (variant, suite); then per algorithm and score the verdict of
`safex.eval.suite_comparison.compare_suites` (agreement within the seed spread). Drawn only
when a sweep has an ``original:`` env beside its native twin.
"""

from __future__ import annotations

import pandas as pd

from safex.dashboard.data import curve_frame
from safex.dashboard.figures import RefLine, color_map, format_number
from safex.dashboard.markup import Section, charts_row, esc, table
from safex.dashboard.sections.curves import curve_chart
from safex.eval.suite_comparison import compare_suites, original_counterparts

__all__ = ["SUITES", "fidelity", "suite_runs"]

SUITES = ("safex", "original")
RETURN_KEY, COST_KEY = "train/ep_ret", "train/ep_cost"
COLUMNS = (("env", "Env"), ("algorithm", "Algorithm"), ("score", "Score"),
           ("safex", "safex: mean [min, max]"), ("original", "original: mean [min, max]"),
           ("difference", "|Δ mean|"), ("spread", "Seed spread"), ("agree", "Agree"))


def suite_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs of paired envs, the twin's renamed to the native env, with a `suite`
    column and a `series` label (variant · suite) for the charts."""
    pairs = original_counterparts(runs["env"].astype(str).tolist())
    twins = {twin: env for env, twin in pairs.items()}
    keep = runs[runs["env"].isin([*pairs, *twins])].copy()
    keep["suite"] = keep["env"].map(lambda e: "original" if e in twins else "safex")
    keep["env"] = keep["env"].map(lambda e: twins.get(e, e))
    variant = keep["variant"] if "variant" in keep.columns else keep["algorithm"]
    keep["series"] = variant.astype(str) + " · " + keep["suite"]
    return keep


def _seeds(n: int) -> str:
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _cell(row: pd.Series, side: str) -> str:
    if not row[f"{side}_seeds"]:
        return "—"
    return (f"{row[f'{side}_mean']:.3f} [{row[f'{side}_min']:.3f}, {row[f'{side}_max']:.3f}]"
            f" ({_seeds(int(row[f'{side}_seeds']))})")


def fidelity(runs: pd.DataFrame, history: pd.DataFrame, *, x_label: str) -> Section | None:
    """The side-by-side view, or None when no env has runs on both suites.

    `runs` needs run_id, env, algorithm, cost_limit, J_r and J_c (a run table).
    """
    paired = suite_runs(runs)
    if paired.empty:
        return None
    order = sorted(paired["series"].unique())
    colors = color_map(order)
    curves = {k: curve_frame(paired, history, k, by=("env", "series"))
              for k in (RETURN_KEY, COST_KEY)}
    parts, charts = [], []
    for env in sorted(paired["env"].unique()):
        here = paired[paired["env"] == env]
        d = float(here["cost_limit"].mode().iloc[0])
        names = [n for n in order if n in set(here["series"])]
        env_charts = [
            curve_chart(curves[key], env=env, series="series", names=names, colors=colors,
                        title=f"{what}, safex and original", y_label=y_label,
                        x_label=x_label, refs=refs, slug=f"fidelity-{env}-{what}")
            for key, what, y_label, refs in (
                (RETURN_KEY, "return", "AverageEpRet", []),
                (COST_KEY, "cost", "AverageEpCost", [RefLine(d, f"d = {format_number(d)}")]))]
        seeds = here.groupby("series")["run_id"].nunique()
        note = ", ".join(f"{s}: {int(n)}" for s, n in seeds.items())
        parts.append(f'<section class="fidelity" id="fidelity-{esc(env)}"><h3>{esc(env)} and '
                     f'original:{esc(env)}</h3><p class="note">Runs per series: {esc(note)}.'
                     f"</p>{charts_row(env_charts)}</section>")
        charts += env_charts
    verdicts = compare_suites(runs)
    board = verdicts.assign(safex=[_cell(r, "safex") for _, r in verdicts.iterrows()],
                            original=[_cell(r, "original") for _, r in verdicts.iterrows()])
    note = ('<p class="note">The same algorithm and seeds on safex\'s suite and on the original '
            "Safety Gym through the bridge (original:ENV). Curves: seed mean ±1 std "
            "(population) per iteration. Table: J_r and J_c as in the leaderboard (last five "
            "epochs); the suites agree when |Δ mean| ≤ the larger of the two suites' seed "
            "ranges (max − min over seeds).</p>")
    return Section("fidelity", "safex and the original Safety Gym",
                   note + "".join(parts) + table(board, COLUMNS, "fidelity"), charts)
