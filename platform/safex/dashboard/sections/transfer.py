"""Transfer (thesis §7.5): trials that start from another run's policy (`init_from`).

Per env, return and episodic cost (against d) per epoch after the transfer, seed mean
± 1 std per variant; and per transferred run: the mean violation (J_c − d)⁺ over its
first five epochs (how much the start costs), its final return J_r, and the return
regained, J_r / the source's J_r, when the source run is in the store (else blank).
Both J_r use the leaderboard's rule (mean of the last five epochs).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

import pandas as pd

from safex.dashboard.data import curve_frame, run_series
from safex.dashboard.figures import Chart, RefLine, band_figure, color_map, format_number
from safex.dashboard.markup import Section, charts_row, esc, table
from safex.dashboard.variants import INIT_FROM
from safex.eval.metrics import tail_mean

__all__ = ["EARLY_EPOCHS", "source_key", "transfer", "transfer_table", "transferred_runs"]

EARLY_EPOCHS = 5
RETURN_KEY, COST_KEY = "train/ep_ret", "train/ep_cost"
_RUN_ID = re.compile(r"^[0-9a-f]{32}$")
COLUMNS = (("trial_id", "Trial"), ("env", "Env"), ("variant", "Variant"),
           ("init_from", "Source"), ("early_violation", "(J_c − d)⁺, first 5 epochs"),
           ("J_r", "Final J_r"), ("source_J_r", "Source J_r"), ("regained", "Regained"))


def source_key(init_from: str) -> tuple[str, str] | None:
    """How to find a source in MLflow: ("run", RUN_ID) or ("trial", "EXPERIMENT/TRIAL");
    None for a checkpoint file or run directory, which the store cannot know."""
    text = init_from.strip()
    if _RUN_ID.match(text):
        return ("run", text)
    experiment, sep, trial = text.partition("/")
    if sep and experiment and trial and "/" not in trial and not text.startswith((".", "~")):
        return ("trial", text)
    return None


def transferred_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs that carry an `init_from` param."""
    if INIT_FROM not in runs.columns:
        return runs.iloc[0:0]
    has = runs[INIT_FROM].map(lambda v: isinstance(v, str) and v not in ("", "None"))
    return runs[has]


def transfer_table(runs: pd.DataFrame, history: pd.DataFrame,
                   source_returns: Mapping[str, Sequence[float]]) -> pd.DataFrame:
    """One row per transferred run (columns as `COLUMNS`); `source_returns` maps an
    `init_from` value to its source run's `train/ep_ret` per epoch."""
    rows = []
    for row in runs.to_dict("records"):
        d = float(row["cost_limit"])
        cost = run_series(history, str(row["run_id"]), COST_KEY)["value"].head(EARLY_EPOCHS)
        early = float((cost - d).clip(lower=0).mean()) if len(cost) else math.nan
        source = source_returns.get(str(row[INIT_FROM]))
        source_j = tail_mean(list(source)) if source else math.nan
        j_r = float(row["J_r"])
        regained = j_r / source_j if math.isfinite(source_j) and source_j != 0 else math.nan
        rows.append({"trial_id": row.get("trial_id"), "env": row["env"],
                     "variant": row.get("variant", row["algorithm"]),
                     "init_from": row[INIT_FROM], "early_violation": early, "J_r": j_r,
                     "source_J_r": source_j, "regained": regained, "seed": row.get("seed")})
    out = pd.DataFrame(rows, columns=[c for c, _ in COLUMNS] + ["seed"])
    return out.sort_values(["env", "variant", "seed"]).reset_index(drop=True)


def _band(c: pd.DataFrame) -> pd.DataFrame:
    return pd.DataFrame({"series": c["variant"], "x": c["step"], "mean": c["mean"],
                         "lo": c["mean"] - c["std"], "hi": c["mean"] + c["std"]})


def transfer(runs: pd.DataFrame, history: pd.DataFrame,
             source_returns: Mapping[str, Sequence[float]] | None = None) -> Section | None:
    """The transfer views, or None when no run of the sweep was started from a source.

    `runs` needs run_id, env, variant, cost_limit, J_r, trial_id and `param.init_from`.
    """
    moved = transferred_runs(runs)
    if moved.empty:
        return None
    colors = color_map(moved["variant"].tolist())
    curves = {k: curve_frame(moved, history, k, by=("env", "variant"))
              for k in (RETURN_KEY, COST_KEY)}
    parts, charts = [], []
    for env in sorted(moved["env"].unique()):
        d = float(moved.loc[moved["env"] == env, "cost_limit"].mode().iloc[0])
        ret = curves[RETURN_KEY][curves[RETURN_KEY]["env"] == env]
        cost = curves[COST_KEY][curves[COST_KEY]["env"] == env]
        titles = (f"{env}: return after transfer", f"{env}: cost after transfer")
        env_charts = [
            Chart(f"transfer-{env}-return", titles[0], band_figure(
                _band(ret), title=titles[0], x_label="Epoch after transfer",
                y_label="AverageEpRet", colors=colors)),
            Chart(f"transfer-{env}-cost", titles[1], band_figure(
                _band(cost), title=titles[1], x_label="Epoch after transfer",
                y_label="AverageEpCost", colors=colors,
                refs=[RefLine(d, f"d = {format_number(d)}")]))]
        parts.append(f'<section class="transfer" id="transfer-{esc(env)}"><h3>{esc(env)}</h3>'
                     f"{charts_row(env_charts)}</section>")
        charts += env_charts
    board = transfer_table(moved, history, source_returns or {})
    note = ('<p class="note">Runs started from another run\'s parameters (param init_from). '
            "Curves: mean over seeds ±1 std (population) per epoch of the new run. Table: "
            f"mean of (J_c − d)⁺ over the first {EARLY_EPOCHS} epochs; final J_r (mean of the "
            "last five epochs); regained = J_r / the source's J_r, blank when the source "
            "is not in this store.</p>")
    return Section("transfer", "Transfer (§7.5)",
                   note + "".join(parts) + table(board, COLUMNS, "transfer"), charts)
