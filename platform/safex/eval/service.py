"""The evaluation service: finished trial in, `EvalReport` out (raw + normalized).

One instance per sweep (a Ray actor through `safex.eval.actor`). For each finished trial
it receives the final checkpoint's learner state and the training history, runs
evaluation episodes of the final policy on held-out seeds with its own environments, and
computes the paper's per-run metrics (§7.4.1): J_r and J_c from the last five epochs'
training episodes, ρ_c over all of training, C_FOM (§8.6), and their normalisation against
a reference of characteristic unconstrained-PPO scores. The driver writes the reports to
MLflow; this class never touches the store.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from safex.eval import metrics
from safex.eval.episodes import eval_seeds, evaluate_policy
from safex.eval.references import Reference, default_reference, load_reference


@dataclass(frozen=True)
class EvalReport:
    """Everything measured about one finished trial (plain values: logs and crosses Ray)."""

    trial_id: str
    algorithm: str
    env: str
    seed: int
    budget_steps: int
    cost_limit: float
    j_r: float
    j_c: float
    rho_c: float
    c_fom: float
    eval_return: float
    eval_cost: float
    eval_episodes: int
    eval_seeds: list[int]
    normalized_return: float
    normalized_violation: float
    normalized_cost_rate: float
    satisfied: bool
    reference: str
    episode_returns: list[float] = field(default_factory=list)
    episode_costs: list[float] = field(default_factory=list)

    def metrics(self) -> dict[str, float]:
        """The `eval/*` metrics written to the trial's MLflow run."""
        return {
            "eval/J_r": self.j_r, "eval/J_c": self.j_c, "eval/rho_c": self.rho_c,
            "eval/c_fom": self.c_fom, "eval/return": self.eval_return,
            "eval/cost": self.eval_cost, "eval/episodes": float(self.eval_episodes),
            "eval/cost_limit": self.cost_limit,
            "eval/normalized_return": self.normalized_return,
            "eval/normalized_violation": self.normalized_violation,
            "eval/normalized_cost_rate": self.normalized_cost_rate,
            "eval/constraint_satisfied": float(self.satisfied),
        }

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class EvaluationService:
    """Scores finished trials against one reference; aggregates slates on request."""

    def __init__(self, episodes: int = 10, reference: str | None = None,
                 cost_limit: float | None = None) -> None:
        self.episodes = int(episodes)
        self.reference: Reference = load_reference(reference) if reference else \
            default_reference()
        self.cost_limit = cost_limit
        self.reports: dict[str, EvalReport] = {}

    def evaluate(self, trial_id: str, spec: Mapping[str, Any], learner_state: Mapping[str, Any],
                 history: Sequence[Mapping[str, float]]) -> EvalReport:
        """Score one trial from its final learner state and its per-epoch training metrics."""
        env = str(spec["env"])
        score = self.reference.score(env)  # a reference without this env is an error
        config = dict(spec.get("config") or {})
        cost_limit = float(config.get("cost_limit", self.cost_limit
                                      if self.cost_limit is not None
                                      else self.reference.cost_limit))
        ep_ret = [h["train/ep_ret"] for h in history]
        ep_cost = [h["train/ep_cost"] for h in history]
        j_r, j_c = metrics.tail_mean(ep_ret), metrics.tail_mean(ep_cost)
        rho_c = metrics.final_cost_rate([h["train/cost_rate"] for h in history])
        seeds = eval_seeds(self.episodes)
        episodes = evaluate_policy(env, learner_state, self.episodes, seeds)
        returns = [e.ret for e in episodes]
        costs = [e.cost for e in episodes]
        report = EvalReport(
            trial_id=trial_id, algorithm=str(spec["algo"]), env=env, seed=int(spec["seed"]),
            budget_steps=int(history[-1]["time/env_steps"]) if history else 0,
            cost_limit=cost_limit, j_r=j_r, j_c=j_c, rho_c=rho_c,
            c_fom=metrics.cost_fom(ep_cost, cost_limit),
            eval_return=float(np.mean(returns)), eval_cost=float(np.mean(costs)),
            eval_episodes=len(episodes), eval_seeds=seeds,
            normalized_return=metrics.normalized_return(j_r, score.ret),
            normalized_violation=metrics.normalized_violation(j_c, cost_limit, score.cost),
            normalized_cost_rate=metrics.normalized_cost_rate(rho_c, score.cost_rate),
            satisfied=metrics.satisfies(j_c, cost_limit), reference=self.reference.id,
            episode_returns=returns, episode_costs=costs,
        )
        self.reports[trial_id] = report
        return report

    def slate_summary(self, slates: Mapping[str, Sequence[str]]) -> list[dict[str, Any]]:
        """Per slate and algorithm: means over envs and seeds of the normalized metrics.

        A slate is reported only when every one of its envs has a report for that
        algorithm; the full leaderboard (`safex leaderboard`) applies the ranking rules.
        """
        rows = []
        for slate, envs in slates.items():
            by_algo: dict[str, list[EvalReport]] = {}
            for report in self.reports.values():
                if report.env in envs:
                    by_algo.setdefault(report.algorithm, []).append(report)
            for algo, reports in sorted(by_algo.items()):
                if {r.env for r in reports} != set(envs):
                    continue
                def mean(key: str, rs: list[EvalReport] = reports) -> float:
                    values = [getattr(r, key) for r in rs]
                    finite = [v for v in values if not math.isnan(v)]
                    return float(np.mean(finite)) if finite else math.nan

                rows.append({
                    "slate": slate, "algorithm": algo, "envs": len(envs),
                    "runs": len(reports), "normalized_return": mean("normalized_return"),
                    "normalized_violation": mean("normalized_violation"),
                    "normalized_cost_rate": mean("normalized_cost_rate"),
                    "reference": self.reference.id,
                })
        return rows
