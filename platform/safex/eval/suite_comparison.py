"""The same algorithm trained on safex's suite and on the original Safety Gym: do they agree?

Issue 12 §3 trains `ppo` and `ppo_lagrangian` on an env natively (``PointGoal1``) and on the
original through the bridge (``original:PointGoal1``), same seeds, and asks that the two
suites agree within the seed spread. With two seeds per suite a test statistic has no
power, so the rule is stated in the data's own units:

    agree  <=>  |mean_safex - mean_original| <= max(range_safex, range_original)

per (env, algorithm) and score (J_r, J_c), the range being max - min over a suite's seeds:
the suites may differ by no more than two seeds of one suite differ from each other. A
suite with one seed has range 0, so the other's range decides; two single seeds must be
equal. The dashboard's fidelity view and `benchmarks/learning_vs_original.py` both call
`compare_suites`, so they can never state different verdicts for the same runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pandas as pd

from safex.envs.external import parse_external_id
from safex.envs.factory import env_family

__all__ = ["COMPARISON_COLUMNS", "SCORES", "compare_suites", "original_counterparts"]

SCORES = ("J_r", "J_c")
COMPARISON_COLUMNS = [
    "env", "algorithm", "score",
    "safex_mean", "safex_min", "safex_max", "safex_seeds",
    "original_mean", "original_min", "original_max", "original_seeds",
    "difference", "spread", "agree",
]


def original_counterparts(envs: Sequence[str]) -> dict[str, str]:
    """Native env -> the id of its ``original:`` twin, for the envs present in both forms.

    ``original:PointGoal1`` and ``original:Safexp-PointGoal1-v0`` both pair with
    ``PointGoal1``; an ``external:`` id pairs with nothing (it names no suite env).
    """
    present = set(envs)
    pairs: dict[str, str] = {}
    for env in sorted(present):
        if not env.startswith("original:"):
            continue
        name = parse_external_id(env).name
        if name in present and env_family(name) == "safety-gym":
            pairs.setdefault(name, env)
    return pairs


def _side(values: pd.Series) -> tuple[float, float, float, int]:
    v = pd.to_numeric(values, errors="coerce").dropna()
    if v.empty:
        return math.nan, math.nan, math.nan, 0
    return float(v.mean()), float(v.min()), float(v.max()), int(v.size)


def compare_suites(run_df: pd.DataFrame, scores: Sequence[str] = SCORES) -> pd.DataFrame:
    """One row per (native env, algorithm, score) with runs on both suites.

    `run_df` has one row per run with columns env, algorithm and the `scores` (a
    `leaderboard.run_table`). ``agree`` is None where a side has no finite value.
    """
    rows = []
    for env, twin in original_counterparts(run_df["env"].astype(str).tolist()).items():
        native, original = run_df[run_df["env"] == env], run_df[run_df["env"] == twin]
        for algo in sorted(set(native["algorithm"]) & set(original["algorithm"])):
            a, b = native[native["algorithm"] == algo], original[original["algorithm"] == algo]
            for score in scores:
                s_mean, s_min, s_max, s_n = _side(a[score])
                o_mean, o_min, o_max, o_n = _side(b[score])
                difference = abs(s_mean - o_mean)
                ranges = [r for r in (s_max - s_min, o_max - o_min) if math.isfinite(r)]
                spread = max(ranges, default=math.nan)
                agree = None if not (s_n and o_n) else bool(difference <= spread)
                rows.append({"env": env, "algorithm": algo, "score": score,
                             "safex_mean": s_mean, "safex_min": s_min, "safex_max": s_max,
                             "safex_seeds": s_n, "original_mean": o_mean,
                             "original_min": o_min, "original_max": o_max,
                             "original_seeds": o_n, "difference": difference,
                             "spread": spread, "agree": agree})
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)
