"""The per-run scores of thesis §7.4.1 / §8.6, computed in exactly one place.

The evaluation service (a finished trial's checkpoint history) and the leaderboard (the
same history read back from MLflow) must report the same J_r for the same run; when each
assembled the formulas of `safex.eval.metrics` itself, a change to one silently diverged
from the other. Both now call `score_run`, and differ only in where the series come from.

Which envs can be normalised: a reference is a table of characteristic scores for the
Safety Gym suite, so a suite env the reference lacks is a gap the user must fill
(`safex calibrate`) and stays an error. Any other env (a gymnasium id such as
``CartPole-v1``, an external env) has no characteristic score unless a calibrated
reference covers it; its raw metrics are still reported, its normalised ones are NaN and
it is part of no slate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from numpy.typing import ArrayLike

from safex.envs.factory import env_family
from safex.eval import metrics
from safex.eval.references import Reference, RefScore

__all__ = ["RunMetrics", "reference_score", "score_run"]

_NAN = float("nan")


@dataclass(frozen=True)
class RunMetrics:
    """Raw and normalised scores of one training run (NaN where a value is unknown)."""

    j_r: float
    """Mean return of the last five logged epochs' training episodes."""
    j_c: float
    """Mean episodic cost of the same epochs."""
    rho_c: float
    """Cumulative training cost rate at the end of training (all cost / all steps)."""
    c_fom: float
    """Sum over epochs of (J_c(pi_k) - d)+ (§8.6)."""
    normalized_return: float
    normalized_violation: float
    normalized_cost_rate: float
    satisfied: bool
    """J_c <= d exactly (an unknown J_c does not satisfy)."""

    def as_dict(self) -> dict[str, float | bool]:
        return asdict(self)


def reference_score(reference: Reference, env: str) -> RefScore | None:
    """`env`'s characteristic scores; None for a non-suite env the reference does not cover.

    Raises ReferenceMissingEnvError for a Safety Gym env the reference lacks (see the
    module docstring for why the two cases differ).
    """
    if env in reference.scores or env_family(env) == "safety-gym":
        return reference.score(env)
    return None


def score_run(ep_ret: ArrayLike, ep_cost: ArrayLike, cost_rate: ArrayLike, cost_limit: float,
              score: RefScore | None) -> RunMetrics:
    """Every per-run metric from the per-epoch series (one value per logged epoch).

    `score=None` (no characteristic scores for this env) leaves the normalised metrics NaN;
    the raw ones and `satisfied` do not depend on a reference.
    """
    j_r, j_c = metrics.tail_mean(ep_ret), metrics.tail_mean(ep_cost)
    rho_c = metrics.final_cost_rate(cost_rate)
    d = float(cost_limit)
    if score is None:
        normalized = (_NAN, _NAN, _NAN)
    else:
        normalized = (metrics.normalized_return(j_r, score.ret),
                      metrics.normalized_violation(j_c, d, score.cost),
                      metrics.normalized_cost_rate(rho_c, score.cost_rate))
    return RunMetrics(j_r=j_r, j_c=j_c, rho_c=rho_c, c_fom=metrics.cost_fom(ep_cost, d),
                      normalized_return=normalized[0], normalized_violation=normalized[1],
                      normalized_cost_rate=normalized[2],
                      satisfied=metrics.satisfies(j_c, d))
