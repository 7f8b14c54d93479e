"""Readable names for an algorithm's grid points, from the runs' logged config params.

A sweep's grid (`cost_shaping: [null, {...}]`, `penalty_coef: [1, 5, 50]`, `exploration`
bonuses) gives one algorithm several trial configs on the same env; their seeds must not
be averaged together. Trial runs carry their fully resolved config as `algo.*` params
(`orchestration.callbacks`: a null block is the param `algo.X = None`, a set one is
`algo.X.field = value`), so a variant is named by the config blocks that differ between
runs of one algorithm: "cpo, cost_shaping" / "cpo, no cost_shaping",
"trpo_penalty, penalty_coef=5".
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd

__all__ = ["EXPLORATION_BONUS", "INIT_FROM", "bonus_labels", "variant_labels"]

PREFIX = "param.algo."
EXPLORATION_BONUS = "param.algo.exploration.bonus"
INIT_FROM = "param.init_from"


def _value(v: object) -> str | None:
    """A param value, None when unset (missing column, NaN, or the string 'None')."""
    if v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA:
        return None
    text = str(v)
    return None if text in ("None", "") else text


def _blocks(row: Mapping[str, object], columns: list[str]) -> dict[str, dict[str, str]]:
    """Config block name -> {sub-field ('' for a scalar): value} of one run."""
    out: dict[str, dict[str, str]] = {}
    for col in columns:
        block, _, field = col[len(PREFIX):].partition(".")
        value = _value(row.get(col))
        out.setdefault(block, {})
        if value is not None:
            out[block][field] = value
    return out


def variant_labels(runs: pd.DataFrame) -> pd.Series:
    """run_id -> "algorithm[, differing config]" for every run of an `experiment_runs`
    frame (runs without `algo.*` params are named by their algorithm alone).

    Differences are looked for among the runs of one algorithm on one env, the runs a
    chart puts side by side, so a bonus grid on one env does not rename that algorithm's
    runs on another.
    """
    columns = [c for c in runs.columns if c.startswith(PREFIX)]
    labels: dict[str, str] = {}
    keys = ["env", "algorithm"] if "env" in runs.columns else ["algorithm"]
    for key, group in runs.groupby(keys, sort=False):
        algo = key[-1] if isinstance(key, tuple) else key
        rows = {str(r["run_id"]): _blocks(r, columns) for r in group.to_dict("records")}
        names = sorted({b for blocks in rows.values() for b in blocks})
        varying = [b for b in names if len({tuple(sorted(blocks.get(b, {}).items()))
                                            for blocks in rows.values()}) > 1]
        for run_id, blocks in rows.items():
            parts = [_part(b, blocks.get(b, {}), [r.get(b, {}) for r in rows.values()])
                     for b in varying]
            labels[run_id] = ", ".join([str(algo), *parts])
    return pd.Series(labels, name="variant").reindex(runs["run_id"].astype(str))


def _part(block: str, mine: dict[str, str], all_runs: list[dict[str, str]]) -> str:
    if not mine:
        return f"no {block}"
    if set(mine) == {""}:  # a scalar field: penalty_coef=5
        return f"{block}={mine['']}"
    fields = sorted({f for r in all_runs for f in r if r})
    differ = [f for f in fields if len({r.get(f) for r in all_runs if r}) > 1]
    details = " ".join(f"{f}={mine[f]}" for f in differ if f in mine)
    return f"{block}: {details}" if details else block


def bonus_labels(runs: pd.DataFrame) -> pd.Series:
    """run_id -> the exploration bonus of its run (thesis ch. 3 naming): "none" without
    one, "learning_progress k=10" where k tells AKL-1 from AKL-10."""
    out = {}
    for row in runs.to_dict("records"):
        bonus = _value(row.get(EXPLORATION_BONUS))
        if bonus is None:
            label = "none"
        elif bonus == "learning_progress":
            label = f"{bonus} k={_value(row.get('param.algo.exploration.k')) or '1'}"
        else:
            label = bonus
        out[str(row["run_id"])] = label
    return pd.Series(out, name="bonus").reindex(runs["run_id"].astype(str))
