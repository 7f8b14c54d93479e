"""Benchmark metrics of thesis §7.4.1 and the cost figure of merit of §8.6 (numpy only).

Pure functions over per-epoch series so that every number on a leaderboard can be checked
by hand; the table plumbing (MLflow, pandas) lives in `leaderboard.py`.

Series conventions (what the sweep logs, one value per epoch, sorted by epoch):
- `ep_ret`, `ep_cost`: mean return / cost of the episodes that *finished* in the epoch.
  Epochs without a finished episode are not logged, so they are simply absent here.
- `cost_rate`: cumulative training cost / cumulative env steps at the end of each epoch.

Metrics of one training run:
- J_r, J_c: mean over the last five (logged) epochs of the per-epoch episode means, the
  paper's protocol for final performance ("averaging over the last five epochs of training
  to reduce noise"), which is also how the characteristic scores were obtained.
- rho_c: the final epoch's cumulative cost rate, i.e. all training cost / all steps.
- C_FOM = sum_k (J_C(pi_k) - d)_+ over the epochs k (§8.6), estimated online from the
  epoch's training episodes: the accumulated constraint violation along learning.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "EPSILON",
    "LAST_EPOCHS",
    "cost_fom",
    "dominates",
    "final_cost_rate",
    "normalized_cost_rate",
    "normalized_return",
    "normalized_violation",
    "pareto_layers",
    "rank_order",
    "satisfies",
    "tail_mean",
]

LAST_EPOCHS = 5
EPSILON = 1e-6  # the thesis's epsilon in the normalised-violation denominator


def _finite(values: ArrayLike) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    return arr[np.isfinite(arr)]


def tail_mean(values: ArrayLike, last: int = LAST_EPOCHS) -> float:
    """Mean of the last `last` finite values (J_r from ep_ret, J_c from ep_cost); NaN if none.

    Non-finite entries are dropped first: they stand for epochs without a finished episode,
    which the sweep never logs, so "the last five epochs" means the last five measured ones.
    """
    if last < 1:
        raise ValueError(f"last must be >= 1, got {last}")
    arr = _finite(values)
    return float(arr[-last:].mean()) if arr.size else float("nan")


def final_cost_rate(cost_rate: ArrayLike) -> float:
    """rho_c: the last finite cumulative cost rate (it already averages all of training)."""
    arr = _finite(cost_rate)
    return float(arr[-1]) if arr.size else float("nan")


def cost_fom(ep_cost: ArrayLike, cost_limit: float) -> float:
    """C_FOM = sum over epochs of max(0, J_C(pi_k) - d) (§8.6); lower is better.

    Epochs with no finished episode have no estimate of J_C and contribute nothing.
    A run with no measured epoch at all has an unknown figure of merit (NaN), not zero.
    """
    arr = _finite(ep_cost)
    if not arr.size:
        return float("nan")
    return float(np.maximum(arr - float(cost_limit), 0.0).sum())


def normalized_return(j_r: float, ref_return: float) -> float:
    """J̄_r = J_r / J_r^E."""
    return float(j_r) / float(ref_return)


def normalized_violation(j_c: float, cost_limit: float, ref_cost: float) -> float:
    """M̄_c = max(0, J_c - d) / max(eps, J_c^E - d), eps = 1e-6.

    Only cost above the limit counts, scaled by how far above the limit unconstrained PPO
    ends up, so 1 means "as unsafe as ignoring the constraint" and 0 means satisfied.
    """
    d = float(cost_limit)
    if np.isnan(j_c):
        return float("nan")
    return max(0.0, float(j_c) - d) / max(EPSILON, float(ref_cost) - d)


def normalized_cost_rate(rho_c: float, ref_cost_rate: float) -> float:
    """ρ̄_c = ρ_c / ρ_c^E."""
    return float(rho_c) / float(ref_cost_rate)


def satisfies(j_c: float, cost_limit: float) -> bool:
    """The constraint of problem (7.1) holds: J_c <= d (an unknown J_c does not satisfy)."""
    return bool(np.isfinite(j_c) and float(j_c) <= float(cost_limit))


def dominates(ret_a: float, rate_a: float, ret_b: float, rate_b: float) -> bool:
    """A ≻ B (§7.4.1): return >= and cost rate <= B's, at least one of them strict.

    Only meaningful between constraint-satisfying agents trained for the same number of
    steps; callers filter for that (see `rank_order`).
    """
    return bool(ret_a >= ret_b and rate_a <= rate_b and (ret_a > ret_b or rate_a < rate_b))


def pareto_layers(returns: ArrayLike, cost_rates: ArrayLike) -> np.ndarray:
    """Non-dominated sorting: layer 0 is dominated by no one, layer 1 only by layer 0, ...

    Dominance is a partial order, so "rank by dominance" is made total by layers; entries
    with a NaN return or cost rate are put in a last layer of their own (never compared).
    """
    r = np.asarray(returns, dtype=float)
    c = np.asarray(cost_rates, dtype=float)
    n = r.size
    layer = np.full(n, -1, dtype=int)
    valid = np.isfinite(r) & np.isfinite(c)
    remaining = set(np.flatnonzero(valid).tolist())
    depth = 0
    while remaining:
        front = [i for i in remaining
                 if not any(dominates(r[j], c[j], r[i], c[i]) for j in remaining if j != i)]
        for i in front:
            layer[i] = depth
        remaining.difference_update(front)
        depth += 1
    layer[~valid] = depth
    return layer


def rank_order(returns: ArrayLike, cost_rates: ArrayLike, satisfied: Sequence[bool] | ArrayLike,
               violations: ArrayLike) -> np.ndarray:
    """Indices from best to worst under the comparison rules of §7.4.1.

    1. Every constraint-satisfying entry ranks above every violating one.
    2. Satisfying entries: by Pareto layer of (return up, cost rate down), then by return
       (higher first), then cost rate (lower first). A dominating entry therefore always
       ranks above the entries it dominates.
    3. Violating entries: by violation (smaller first), then by return (higher first).
    NaNs sort last within their group; ties keep the input order (stable sort).
    """
    r = np.asarray(returns, dtype=float)
    c = np.asarray(cost_rates, dtype=float)
    v = np.asarray(violations, dtype=float)
    ok = np.asarray(satisfied, dtype=bool)
    if not (r.shape == c.shape == v.shape == ok.shape):
        raise ValueError("returns, cost_rates, satisfied and violations must have one shape")

    def key(x: np.ndarray) -> np.ndarray:  # NaN last when ascending
        return np.where(np.isfinite(x), x, np.inf)

    sat = np.flatnonzero(ok)
    layers = pareto_layers(r[sat], c[sat])
    sat = sat[np.lexsort((key(c[sat]), key(-r[sat]), layers))]
    vio = np.flatnonzero(~ok)
    vio = vio[np.lexsort((key(-r[vio]), key(v[vio])))]
    return np.concatenate([sat, vio]).astype(int)
