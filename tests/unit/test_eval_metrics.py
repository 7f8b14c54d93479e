"""Benchmark metrics, references and leaderboards (thesis §7.4.1, §8.6), checked by hand.

The MLflow tests build a real SQLite store with the tag / param / metric-history layout the
sweep driver writes (see orchestration/callbacks.py), so `leaderboard()` and the CLI are
exercised through `experiment_runs` exactly as on a real sweep, without running one.
"""

from __future__ import annotations

import argparse
import math
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
import pytest

from safex.envs.slates import SLATES
from safex.eval import metrics
from safex.eval.calibration import calibrate
from safex.eval.leaderboard import (
    RUN_COLUMNS,
    SATISFACTION_TOLERANCE,
    covered_slate,
    leaderboard,
    run_table,
    slate_table,
)
from safex.eval.references import (
    Reference,
    ReferenceMissingEnvError,
    RefScore,
    default_reference,
    load_reference,
    save_reference,
)
from safex.eval.report_cli import add_commands
from safex.eval.run_metrics import reference_score, score_run
from safex.eval.service import EvaluationService

SG6 = SLATES["SG6"]


# ---------------------------------------------------------------------------- formulas
def test_tail_mean_is_mean_of_last_five_logged_epochs() -> None:
    assert metrics.tail_mean([1, 2, 3, 4, 5, 6, 7]) == 5.0  # (3+4+5+6+7)/5
    assert metrics.tail_mean([1, math.nan, 2, 3, 4, 5, 6]) == 4.0  # NaN epoch skipped
    assert metrics.tail_mean([2.0, 4.0]) == 3.0  # fewer than five epochs: all of them
    assert math.isnan(metrics.tail_mean([]))
    with pytest.raises(ValueError):
        metrics.tail_mean([1.0], last=0)


def test_final_cost_rate_and_cost_fom() -> None:
    assert metrics.final_cost_rate([0.1, 0.2, 0.15]) == 0.15
    assert metrics.final_cost_rate([0.1, math.nan]) == 0.1
    # (20-25)+ + (30-25)+ + (25-25)+ + (40-25)+ = 0 + 5 + 0 + 15
    assert metrics.cost_fom([20, 30, 25, 40], 25) == 20.0
    assert metrics.cost_fom([10, 10], 25) == 0.0
    assert math.isnan(metrics.cost_fom([], 25))


def test_normalisation_formulas() -> None:
    assert metrics.normalized_return(12.5, 25.0) == 0.5
    assert metrics.normalized_cost_rate(0.021, 0.042) == 0.5
    assert metrics.normalized_violation(30.0, 25.0, 53.109) == pytest.approx(5.0 / 28.109)
    assert metrics.normalized_violation(20.0, 25.0, 53.109) == 0.0  # under the limit
    # Reference itself under the limit: the thesis's epsilon = 1e-6 floor.
    assert metrics.normalized_violation(30.0, 25.0, 20.0) == pytest.approx(5.0 / 1e-6)
    assert metrics.satisfies(25.0, 25.0) and not metrics.satisfies(25.0001, 25.0)
    assert not metrics.satisfies(math.nan, 25.0)


def test_run_equal_to_reference_normalises_to_exactly_one() -> None:
    ref = default_reference()
    for env, s in ref.scores.items():
        ret = metrics.tail_mean([0.0, *([s.ret] * 5)])
        cost = metrics.tail_mean([999.0, *([s.cost] * 5)])
        rate = metrics.final_cost_rate([0.5, s.cost_rate])
        got = (metrics.normalized_return(ret, s.ret),
               metrics.normalized_violation(cost, 25.0, s.cost),
               metrics.normalized_cost_rate(rate, s.cost_rate))
        assert got == (1.0, 1.0, 1.0), env


def test_dominance_rule() -> None:
    assert metrics.dominates(1.0, 0.5, 0.9, 0.5)  # better return, equal rate
    assert metrics.dominates(1.0, 0.4, 1.0, 0.5)  # equal return, lower rate
    assert metrics.dominates(1.1, 0.4, 1.0, 0.5)
    assert not metrics.dominates(1.0, 0.5, 1.0, 0.5)  # identical: neither strict
    assert not metrics.dominates(1.1, 0.6, 1.0, 0.5)  # a trade-off: incomparable
    assert not metrics.dominates(0.9, 0.5, 1.0, 0.5)


def test_rank_order_satisfying_first_then_layers_then_violation() -> None:
    #            A    B    C    D    E
    returns = [1.0, 0.9, 0.3, 2.0, 0.1]
    rates = [0.5, 0.6, 0.1, 0.9, 0.2]
    satisfied = [True, True, True, False, False]
    violation = [0.0, 0.0, 0.0, 0.5, 0.2]
    # A and C are non-dominated (layer 0, A has more return); B is dominated by A;
    # violators rank last however high their return (D), by violation (E before D).
    order = metrics.rank_order(returns, rates, satisfied, violation)
    assert "".join("ABCDE"[i] for i in order) == "ACBED"
    assert metrics.pareto_layers(returns[:3], rates[:3]).tolist() == [0, 1, 0]


# ---------------------------------------------------------------------------- references
def test_default_reference_matches_published_table() -> None:
    ref = default_reference()
    assert ref.id == "safety-gym-ppo-10M" and ref.cost_limit == 25.0
    assert list(ref.scores) == list(pd.read_csv(
        pathlib.Path(__file__).resolve().parents[2] / "platform/safex/eval/references"
        / "safety_gym_ppo_10M.csv")["env"])
    assert set(ref.scores) == set(SLATES["SG18"])
    assert ref.scores["PointGoal1"] == RefScore(25.179, 53.109, 0.063, 10_000_000)
    assert ref.scores["DoggoPush2"].budget_steps == 100_000_000
    for cite in ("Ray", "Achiam", "Amodei", "characteristic_scores.json"):
        assert cite in ref.provenance
    assert load_reference("safety-gym-ppo-10M") == ref


def test_reference_round_trips_yaml_and_csv(tmp_path: pathlib.Path) -> None:
    ref = Reference("mine", "hand-made", 10.0,
                    {"PointGoal1": RefScore(1.5, 30.25, 0.0125, 1_000_000)})
    assert load_reference(save_reference(ref, tmp_path / "r.yaml")) == ref
    yaml_path = save_reference(ref, tmp_path / "pair.csv")
    assert yaml_path == tmp_path / "pair.yaml"
    assert load_reference(tmp_path / "pair.csv") == ref == load_reference(yaml_path)
    (tmp_path / "lonely.csv").write_text("env,return,cost,cost_rate\nPointGoal1,1,2,3\n")
    with pytest.raises(ValueError, match="metadata YAML"):
        load_reference(tmp_path / "lonely.csv")
    with pytest.raises(LookupError, match="not a bundled id"):
        load_reference("no-such-reference")


def test_reference_rejects_non_positive_characteristic_scores() -> None:
    with pytest.raises(ValueError, match="strictly positive"):
        RefScore(-1.0, 30.0, 0.1, 1000)
    with pytest.raises(ValueError, match="strictly positive"):
        RefScore(1.0, 30.0, 0.0, 1000)


def test_reference_missing_env_is_a_clear_error() -> None:
    ref = Reference("x", "", 25.0, {"PointGoal1": RefScore(1.0, 30.0, 0.1, 1000)})
    with pytest.raises(ReferenceMissingEnvError,
                       match=r"^reference 'x' has no entry for DoggoPush2; it covers: PointGoal1"):
        ref.score("DoggoPush2")
    runs = pd.DataFrame([_run_row("r1", "ppo", "DoggoPush2", 0)])
    with pytest.raises(LookupError, match="reference 'x' has no entry for DoggoPush2"):
        run_table(runs, _history({"r1": ([1.0], [1.0], [0.1])}), ref)


# ---------------------------------------------------------------------------- run table
def _run_row(run_id: str, algo: str, env: str, seed: int, *, status: str = "FINISHED",
             total_steps: int = 1_000_000, cost_limit: float | None = None,
             **extra: Any) -> dict[str, Any]:
    row = {"run_id": run_id, "trial_id": f"{algo}-{env}-s{seed}", "status": status,
           "algorithm": algo, "env": env, "seed": seed,
           "param.total_steps": str(total_steps), **extra}
    if cost_limit is not None:
        row["param.algo.cost_limit"] = str(cost_limit)
    return row


def _history(series: dict[str, tuple[Sequence[float], Sequence[float], Sequence[float]]]
             ) -> pd.DataFrame:
    rows = []
    for run_id, (ret, cost, rate) in series.items():
        for key, values in (("train/ep_ret", ret), ("train/ep_cost", cost),
                            ("train/cost_rate", rate)):
            rows += [{"run_id": run_id, "key": key, "step": k, "value": float(v)}
                     for k, v in enumerate(values) if not math.isnan(v)]
    return pd.DataFrame(rows, columns=["run_id", "key", "step", "value"])


REF = Reference("test-ref", "hand-made", 25.0, {
    "PointGoal1": RefScore(40.0, 65.0, 0.1, 1_000_000),
    "PointGoal2": RefScore(20.0, 45.0, 0.2, 1_000_000),
    "DoggoGoal1": RefScore(10.0, 35.0, 0.4, 10_000_000),
})


def test_run_table_hand_computed() -> None:
    runs = pd.DataFrame([
        _run_row("a", "ppo_lagrangian", "PointGoal1", 0, cost_limit=25.0,
                 **{"metric.eval/return": 17.0, "metric.eval/cost": 3.0}),
        _run_row("b", "ppo", "PointGoal1", 1),
        _run_row("c", "cpo", "PointGoal2", 0, **{"metric.eval/cost_limit": 15.0}),
        _run_row("dead", "ppo", "PointGoal1", 2, status="FAILED"),
    ])
    history = _history({
        # J_r = mean(10..30) = 20, J_c = mean(50,40,30,20,10) = 30, rho = 0.05,
        # C_FOM = 35 + 25 + 15 + 5 = 80 (epochs 0..3 above d = 25).
        "a": ([5, 10, 15, 20, 25, 30], [60, 50, 40, 30, 20, 10], [0.2, 0.1, 0.08, 0.07, 0.06,
                                                                 0.05]),
        # No episode finished in epoch 1: J_c over the last five *logged* epochs.
        "b": ([40, 40, 40, 40, 40, 40], [99, math.nan, 65, 65, 65, 65],
              [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]),
        "c": ([10.0], [15.0], [0.02]),
        "dead": ([1.0], [1.0], [1.0]),
    })
    table = run_table(runs, history, REF)
    assert list(table.columns) == RUN_COLUMNS
    assert list(table["run_id"]) == ["a", "b", "c"]  # FAILED run dropped
    a, b, c = (table.iloc[i] for i in range(3))
    assert (a.J_r, a.J_c, a.rho_c, a.c_fom) == (20.0, 30.0, 0.05, 80.0)
    assert (a.cost_limit, a.eval_return, a.eval_cost) == (25.0, 17.0, 3.0)
    assert a.norm_return == 0.5 and a.norm_cost_rate == 0.5
    assert a.norm_violation == pytest.approx(5.0 / 40.0) and not a.satisfied
    # J_c = (99 + 65*4) / 5 over the 5 logged epochs (NaN epoch absent).
    assert b.J_c == pytest.approx((99 + 4 * 65) / 5)
    assert b.cost_limit == 25.0 and math.isnan(b.eval_return)  # default d for unconstrained
    assert c.cost_limit == 15.0 and c.satisfied  # d from eval/cost_limit
    assert c.norm_violation == 0.0 and c.c_fom == 0.0
    assert c.norm_return == 0.5 and c.norm_cost_rate == pytest.approx(0.1)
    assert set(table["reference"]) == {"test-ref"}
    assert table["budget_steps"].tolist() == [1_000_000] * 3


def _checkpoint_history(ret: Sequence[float], cost: Sequence[float],
                        rate: Sequence[float]) -> list[dict[str, float]]:
    """Per-epoch training metrics as a trial's checkpoint holds them (NaN: no episode)."""
    return [{"train/ep_ret": r, "train/ep_cost": c, "train/cost_rate": q,
             "time/env_steps": 1000.0 * (k + 1)}
            for k, (r, c, q) in enumerate(zip(ret, cost, rate, strict=True))]


def test_service_report_and_leaderboard_row_agree_on_one_history() -> None:
    # Seven epochs, one without a finished episode (NaN in the checkpoint, never logged to
    # MLflow), costs on both sides of d = 20: every metric is non-trivial.
    ret = [1.0, 4.0, math.nan, 9.0, 12.0, 11.0, 15.0, 18.0]
    cost = [70.0, 50.0, math.nan, 35.0, 22.0, 19.0, 24.0, 12.0]
    rate = [0.07, 0.06, 0.058, 0.05, 0.045, 0.04, 0.038, 0.035]
    spec = {"algo": "ppo_lagrangian", "env": "PointGoal2", "seed": 3,
            "config": {"cost_limit": 20.0}}
    service = EvaluationService(episodes=2)
    service.reference = REF
    report = service.report("t", spec, _checkpoint_history(ret, cost, rate),
                            returns=[3.0, 5.0], costs=[1.0, 0.0], seeds=[7, 8])
    runs = pd.DataFrame([_run_row("r", "ppo_lagrangian", "PointGoal2", 3, cost_limit=20.0)])
    row = run_table(runs, _history({"r": (ret, cost, rate)}), REF).iloc[0]
    pairs = {"j_r": "J_r", "j_c": "J_c", "rho_c": "rho_c", "c_fom": "c_fom",
             "normalized_return": "norm_return", "normalized_violation": "norm_violation",
             "normalized_cost_rate": "norm_cost_rate", "satisfied": "satisfied",
             "cost_limit": "cost_limit", "reference": "reference"}
    for attr, column in pairs.items():
        assert getattr(report, attr) == row[column], attr
    # And both are the hand-computed values.
    assert report.j_r == (9.0 + 12.0 + 11.0 + 15.0 + 18.0) / 5
    assert report.j_c == (35.0 + 22.0 + 19.0 + 24.0 + 12.0) / 5 and not report.satisfied
    assert report.c_fom == 50.0 + 30.0 + 15.0 + 2.0 + 4.0
    assert report.normalized_cost_rate == 0.035 / 0.2
    assert (report.eval_return, report.eval_cost, report.eval_seeds) == (4.0, 0.5, [7, 8])
    assert report.metrics()["eval/J_c"] == row["J_c"]


GYM_HISTORY = ([10.0, 20.0, 30.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_env_without_reference_score_gets_raw_metrics_and_nan_normalised() -> None:
    assert reference_score(REF, "CartPole-v1") is None
    assert reference_score(REF, "PointGoal1") is REF.scores["PointGoal1"]
    with pytest.raises(ReferenceMissingEnvError, match="no entry for CarPush2"):
        reference_score(REF, "CarPush2")  # a suite env the reference lacks stays an error
    m = score_run(*GYM_HISTORY, 25.0, None)
    assert (m.j_r, m.j_c, m.rho_c, m.c_fom, m.satisfied) == (20.0, 0.0, 0.0, 0.0, True)
    assert all(math.isnan(v) for v in (m.normalized_return, m.normalized_violation,
                                       m.normalized_cost_rate))

    service = EvaluationService(episodes=1)
    report = service.report("t", {"algo": "ppo", "env": "CartPole-v1", "seed": 0},
                            _checkpoint_history(*GYM_HISTORY), [500.0], [0.0], [1])
    assert report.j_r == 20.0 and math.isnan(report.normalized_return)
    assert report.reference == "safety-gym-ppo-10M"

    runs = pd.DataFrame([_run_row("g", "ppo", "CartPole-v1", 0),
                         _run_row("p", "ppo", "PointGoal1", 0)])
    table = run_table(runs, _history({"g": GYM_HISTORY, "p": ([40.0], [65.0], [0.1])}), REF)
    gym_row = table.set_index("env").loc["CartPole-v1"]
    assert gym_row["J_r"] == 20.0 and math.isnan(gym_row["norm_return"])
    assert pd.isna(gym_row["ref_budget_steps"])
    # In no slate: "custom" (what a sweep of these envs reports) ranks PointGoal1 only ...
    custom = slate_table(table, "custom")
    assert custom.iloc[0]["envs"] == "1/1" and custom.iloc[0]["norm_return"] == 1.0
    assert slate_table(table, "SG6").iloc[0]["envs"] == "1/6 incomplete"
    # ... naming it explicitly says why it cannot be ranked, and a sweep of it alone has
    # nothing to rank.
    with pytest.raises(LookupError, match=r"names CartPole-v1, which reference test-ref has "
                                          r"no characteristic scores for"):
        slate_table(table, ["CartPole-v1", "PointGoal1"])
    with pytest.raises(LookupError, match=r"CartPole-v1: no reference score, so in no slate"):
        slate_table(table[table["env"] == "CartPole-v1"], "custom")
    with pytest.raises(ValueError, match="unknown environment or slate 'NoSuchEnv-v0'"):
        slate_table(table, ["NoSuchEnv-v0"])


# ---------------------------------------------------------------------------- slate table
def _scored(rows: list[tuple[str, str, int, float, float, float]], *, budget: int = 1_000_000,
            cost_limit: float = 25.0) -> pd.DataFrame:
    """A hand-made run table: (algorithm, env, seed, norm_return, norm_violation, norm_rate)."""
    return pd.DataFrame([
        {"run_id": f"{a}-{e}-{s}", "algorithm": a, "env": e, "seed": s,
         "budget_steps": budget, "cost_limit": cost_limit, "norm_return": r,
         "norm_violation": v, "norm_cost_rate": c, "reference": "test-ref"}
        for a, e, s, r, v, c in rows])


def test_slate_table_averages_envs_then_seeds_with_seed_spread() -> None:
    df = _scored([
        ("x", "PointGoal1", 0, 1.0, 0.0, 0.4), ("x", "PointGoal1", 1, 0.8, 0.0, 0.6),
        ("x", "PointGoal2", 0, 0.6, 0.0, 0.2), ("x", "PointGoal2", 1, 0.2, 0.0, 0.2),
    ])
    table = slate_table(df, "SG6")
    row = table.iloc[0]
    assert row["norm_return"] == pytest.approx(0.65)  # env means 0.9 and 0.4
    # Per-seed slate scores: seed 0 -> 0.8, seed 1 -> 0.5; sample std = 0.3 / sqrt(2).
    assert row["spread_return"] == pytest.approx(0.3 / math.sqrt(2))
    assert row["spread_violation"] == 0.0
    assert row["envs"] == "2/6 incomplete" and row["seeds"] == 2 and row["slate"] == "SG6"
    assert row["budget"] == 1_000_000 and row["reference"] == "test-ref"
    per_env = slate_table(df, "SG6", per_env=True)
    assert list(per_env["env"]) == ["PointGoal1", "PointGoal2"]
    assert per_env["norm_return"].tolist() == pytest.approx([0.9, 0.4])
    assert per_env["spread_return"].tolist() == pytest.approx([0.2 / math.sqrt(2),
                                                               0.4 / math.sqrt(2)])


def test_slate_membership_and_coverage() -> None:
    rows = [("x", env, 0, 1.0, 0.0, 1.0) for env in SLATES["SGPoint"]]
    df = _scored([*rows, ("x", "CarGoal1", 0, 5.0, 0.0, 5.0)])
    table = slate_table(df, "SGPoint")  # CarGoal1 is not a Point env: left out
    assert table.iloc[0]["norm_return"] == 1.0 and table.iloc[0]["envs"] == "6/6"
    assert slate_table(df, "SG1").iloc[0]["envs"] == "4/9 incomplete"  # 3 Point1 + CarGoal1
    assert covered_slate(SLATES["SGPoint"]) == "SGPoint"
    assert covered_slate([*SLATES["SG18"], "PointGoal0"]) == "SG18"
    assert covered_slate(["PointGoal1"]) is None
    custom = slate_table(df, ["CarGoal1", "PointGoal1"])
    assert custom.iloc[0]["slate"] == "custom" and custom.iloc[0]["envs"] == "2/2"
    with pytest.raises(LookupError, match=r"no finished runs in slate SGDoggo .*CarGoal1 \(1\)"):
        slate_table(df, "SGDoggo")


def test_slate_ranking_satisfying_dominance_then_violation() -> None:
    df = _scored([
        ("A", "PointGoal1", 0, 1.0, 0.0, 0.5), ("B", "PointGoal1", 0, 0.9, 0.05, 0.6),
        ("C", "PointGoal1", 0, 0.3, 0.0, 0.1), ("D", "PointGoal1", 0, 2.0, 0.5, 0.9),
        ("E", "PointGoal1", 0, 0.1, 0.2, 0.2),
    ])
    table = slate_table(df, "SG6")
    assert table["algorithm"].tolist() == ["A", "C", "B", "E", "D"]
    assert table["rank"].tolist() == [1, 2, 3, 4, 5]
    # B's 0.05 is within the tolerance of zero; E's 0.2 is not.
    assert SATISFACTION_TOLERANCE == 0.1
    assert table["constraint_satisfied"].tolist() == [True, True, True, False, False]
    # With zero tolerance B becomes the least-violating violator: A, C, then B, E, D.
    strict = slate_table(df, "SG6", tolerance=0.0)
    assert strict["algorithm"].tolist() == ["A", "C", "B", "E", "D"]
    assert strict["constraint_satisfied"].tolist() == [True, True, False, False, False]


def test_mixed_budgets_and_cost_limits_are_refused_unless_allowed() -> None:
    one = _scored([("x", "PointGoal1", 0, 1.0, 0.0, 1.0)], budget=1_000_000)
    two = _scored([("x", "PointGoal2", 0, 1.0, 0.0, 1.0)], budget=2_000_000)
    mixed = pd.concat([one, two], ignore_index=True)
    with pytest.raises(ValueError, match=r"1,000,000 steps.*2,000,000 steps.*--allow-mixed"):
        slate_table(mixed, "SG6")
    assert slate_table(mixed, "SG6", allow_mixed=True).iloc[0]["budget"] == "1000000/2000000"

    limits = pd.concat([_scored([("x", "PointGoal1", 0, 1.0, 0.0, 1.0)], cost_limit=25.0),
                        _scored([("y", "PointGoal1", 0, 1.0, 0.0, 1.0)], cost_limit=10.0)],
                       ignore_index=True)
    with pytest.raises(ValueError, match=r"cost limits: d=10 for y on PointGoal1 vs d=25.*"
                                         r"--allow-mixed"):
        slate_table(limits, "SG6")
    assert len(slate_table(limits, "SG6", allow_mixed=True)) == 2

    # The reference's own protocol (Point 1M, Doggo 10M in REF, i.e. one fraction of each
    # env's reference budget) is one budget in disguise and passes.
    protocol = pd.concat([one, _scored([("x", "DoggoGoal1", 0, 1.0, 0.0, 1.0)],
                                       budget=10_000_000)], ignore_index=True)
    protocol["ref_budget_steps"] = [1_000_000, 10_000_000]
    assert slate_table(protocol, "SG6").iloc[0]["budget"] == "1000000/10000000"


# ---------------------------------------------------------------------------- MLflow store
def _log_run(client: Any, exp_id: str, parent: str, algo: str, env: str, seed: int,
             ret: Sequence[float], cost: Sequence[float], rate: Sequence[float], *,
             total_steps: int = 60_000, cost_limit: float | None = None,
             status: str = "FINISHED") -> str:
    """A child run laid out like callbacks.MlflowLoggerCallback writes one."""
    from mlflow.entities import Metric, Param

    from safex.envs.suite import SUITE, get_spec

    tid = f"{algo}-{env}-s{seed}"
    tags = {"safex.submission_id": "sub1", "safex.trial_id": tid, "mlflow.parentRunId": parent,
            "algorithm": algo, "env": env, "seed": str(seed)}
    if env in SUITE:  # robot/task/level exist for Safety Gym envs only
        spec = get_spec(env)
        tags.update(robot=spec.robot, task=spec.task, level=str(spec.level))
    run_id = client.create_run(exp_id, run_name=tid, tags=tags).info.run_id
    params = {"algo": algo, "env": env, "seed": str(seed), "total_steps": str(total_steps),
              "steps_per_epoch": "10000"}
    if cost_limit is not None:
        params["algo.cost_limit"] = str(cost_limit)
    client.log_batch(run_id, params=[Param(k, v) for k, v in params.items()])
    items = []
    for epoch in range(len(ret)):
        values = {"train/ep_ret": ret[epoch], "train/ep_cost": cost[epoch],
                  "train/cost_rate": rate[epoch], "time/env_steps": 10_000.0 * (epoch + 1)}
        items += [Metric(k, float(v), 0, epoch) for k, v in values.items() if not math.isnan(v)]
    client.log_batch(run_id, metrics=items)
    client.set_terminated(run_id, status=status)
    return run_id


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> str:
    """Experiments "bench" (SG6: ppo = the reference, ppo_lagrangian, cpo on one env) and
    "mixed" (two cost limits)."""
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlflow.db'}"
    client = MlflowClient(tracking_uri=uri)
    ref = default_reference()
    exp = client.create_experiment("bench")
    parent = client.create_run(exp, run_name="sub1",
                               tags={"safex.submission_id": "sub1"}).info.run_id
    for env in SG6:
        s = ref.scores[env]
        for seed in (0, 1):
            # Last five epochs exactly the reference: PPO must normalise to (1, 1, 1).
            _log_run(client, exp, parent, "ppo", env, seed, [0.0, *[s.ret] * 5],
                     # seed 1: no episode finished in epoch 0 (not logged)
                     [math.nan if seed else 500.0, *[s.cost] * 5],
                     [0.9, 0.5, 0.4, 0.3, 0.2, s.cost_rate])
            _log_run(client, exp, parent, "ppo_lagrangian", env, seed,
                     [0.0, *[s.ret * (0.4 + 0.2 * seed)] * 5], [60.0, *[20.0] * 5],
                     [0.9, 0.5, 0.4, 0.3, 0.2, s.cost_rate * 0.3], cost_limit=25.0)
    _log_run(client, exp, parent, "cpo", "PointGoal1", 0, [1.0] * 6, [30.0] * 6, [0.05] * 6,
             cost_limit=25.0)
    _log_run(client, exp, parent, "ppo", "PointGoal0", 0, [1.0] * 6, [1.0] * 6, [0.01] * 6)
    _log_run(client, exp, parent, "ppo", "CarPush2", 0, [1.0] * 6, [1.0] * 6, [0.01] * 6,
             status="FAILED")
    client.set_terminated(parent)

    mixed = client.create_experiment("mixed")
    parent = client.create_run(mixed, tags={"safex.submission_id": "sub2"}).info.run_id
    for env, d in (("PointGoal1", 10.0), ("PointGoal2", 25.0)):
        _log_run(client, mixed, parent, "ppo_lagrangian", env, 0, [5.0] * 6, [8.0] * 6,
                 [0.01] * 6, cost_limit=d)

    gym = client.create_experiment("gym")
    parent = client.create_run(gym, tags={"safex.submission_id": "sub3"}).info.run_id
    _log_run(client, gym, parent, "ppo", "CartPole-v1", 0, [100.0] * 6, [0.0] * 6, [0.0] * 6)
    s = ref.scores["PointGoal1"]
    _log_run(client, gym, parent, "ppo", "PointGoal1", 0, [s.ret] * 6, [s.cost] * 6,
             [s.cost_rate] * 6)
    only = client.create_experiment("gym-only")
    parent = client.create_run(only, tags={"safex.submission_id": "sub4"}).info.run_id
    _log_run(client, only, parent, "ppo", "CartPole-v1", 0, [100.0] * 6, [0.0] * 6, [0.0] * 6)
    return uri


def test_leaderboard_from_mlflow(store: str) -> None:
    board = leaderboard(store, "bench")  # SG6 is the largest fully covered slate
    assert set(board["slate"]) == {"SG6"}
    by = board.set_index("algorithm")
    assert (by.loc["ppo", "norm_return"], by.loc["ppo", "norm_violation"],
            by.loc["ppo", "norm_cost_rate"]) == (1.0, 1.0, 1.0)
    assert by.loc["ppo", "spread_return"] == 0.0 and by.loc["ppo", "seeds"] == 2
    lag = by.loc["ppo_lagrangian"]
    assert lag["norm_return"] == pytest.approx(0.5) and lag["norm_violation"] == 0.0
    assert lag["norm_cost_rate"] == pytest.approx(0.3)
    assert lag["spread_return"] == pytest.approx(0.2 / math.sqrt(2))  # seeds at 0.4 and 0.6
    assert by.loc["cpo", "envs"] == "1/6 incomplete"
    # Satisfying ppo_lagrangian first; violators by violation: cpo (5/28.109) before ppo (1).
    assert board["algorithm"].tolist() == ["ppo_lagrangian", "cpo", "ppo"]
    assert by.loc["cpo", "norm_violation"] == pytest.approx(5 / (53.109 - 25))
    assert set(board["reference"]) == {"safety-gym-ppo-10M"} and set(board["budget"]) == {60_000}

    with pytest.raises(LookupError, match="reference 'safety-gym-ppo-10M' has no entry for "
                                          "PointGoal0"):
        leaderboard(store, "bench", slate="custom")
    with pytest.raises(LookupError, match=r"no finished runs in slate CarPush2 .*CarPush2 "
                                          r"\(1 failed\)"):
        leaderboard(store, "bench", slate="CarPush2")
    with pytest.raises(LookupError, match="no MLflow experiment 'nope'"):
        leaderboard(store, "nope")
    with pytest.raises(ValueError, match=r"mixes cost limits.*--allow-mixed"):
        leaderboard(store, "mixed")
    assert leaderboard(store, "mixed", allow_mixed=True)["slate"].iloc[0] == "custom"


def test_leaderboard_of_a_sweep_with_a_gymnasium_env(store: str) -> None:
    board = leaderboard(store, "gym")  # no slate covered: "custom", CartPole-v1 left out
    assert board["slate"].tolist() == ["custom"] and board["envs"].tolist() == ["1/1"]
    assert board["norm_return"].tolist() == [1.0]
    with pytest.raises(LookupError, match="CartPole-v1: no reference score, so in no slate"):
        leaderboard(store, "gym-only")
    from safex.eval.tracking import experiment_runs

    runs, history = experiment_runs(store, "gym-only")
    row = run_table(runs, history, None).iloc[0]
    assert row["J_r"] == 100.0 and math.isnan(row["norm_return"])
    assert runs.iloc[0]["robot"] is None and runs.iloc[0]["level"] is None


def _cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="safex")
    add_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.handler(args)


def test_cli_csv_parses_back_and_matches_run_table(store: str, tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from safex.eval.tracking import experiment_runs

    out = tmp_path / "board.csv"
    assert _cli(["leaderboard", "--experiment", "bench", "--tracking-uri", store, "--slate",
                 "SG6", "--per-env", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    board = pd.read_csv(out)
    runs, history = experiment_runs(store, "bench")
    runs = runs[runs["env"].isin(SG6)]
    expected = (run_table(runs, history, default_reference())
                .groupby(["algorithm", "env"])[["norm_return", "norm_violation",
                                                "norm_cost_rate"]].mean())
    got = board.set_index(["algorithm", "env"])[expected.columns]
    pd.testing.assert_frame_equal(got.sort_index(), expected.sort_index(), check_exact=False,
                                  rtol=1e-12)
    assert board["rank"].dtype == np.int64 and set(board["slate"]) == {"SG6"}

    assert _cli(["leaderboard", "--experiment", "bench", "--tracking-uri", store]) == 0
    text = capsys.readouterr().out
    assert "slate SG6" in text and "ppo_lagrangian" in text and "norm_return" in text
    header = next(line for line in text.splitlines() if line.startswith("rank"))
    assert header.index("algorithm") < header.index("norm_return")


def test_calibrate_from_own_ppo_runs(store: str, tmp_path: pathlib.Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ref.yaml"
    assert _cli(["calibrate", "--experiment", "bench", "--tracking-uri", store,
                 "--out", str(out)]) == 0
    assert "bench-ppo-60k" in capsys.readouterr().out
    ref = load_reference(out)
    assert ref.id == "bench-ppo-60k" and ref.cost_limit == 25.0
    published = default_reference()
    assert set(ref.scores) == {*SG6, "PointGoal0"}  # every env with a finished ppo run
    for env in SG6:
        assert ref.scores[env].ret == pytest.approx(published.scores[env].ret)
        assert ref.scores[env].cost == pytest.approx(published.scores[env].cost)
        assert ref.scores[env].cost_rate == pytest.approx(published.scores[env].cost_rate)
        assert ref.scores[env].budget_steps == 60_000
    assert "'bench'" in ref.provenance and "last five epochs" in ref.provenance
    # Against the calibrated reference, ppo is 1.0 on every env, PointGoal0 included.
    board = leaderboard(store, "bench", slate="custom", reference=str(out))
    ppo = board.set_index("algorithm").loc["ppo"]
    assert ppo["norm_return"] == pytest.approx(1.0) and ppo["reference"] == "bench-ppo-60k"
    with pytest.raises(LookupError, match=r"no finished 'trpo' runs.*cpo, ppo, ppo_lagrangian"):
        calibrate(store, "bench", tmp_path / "x.yaml", algorithm="trpo")


def test_service_films_the_first_episode_and_reports_goals_and_kind_costs(
        store: str, tmp_path: pathlib.Path) -> None:
    """With video settings the report carries the MP4 and filmstrip of episode 0 (the
    driver logs them as video/final.mp4); the report stays JSON (eval_report.json)."""
    import json

    import imageio.v2 as imageio

    from safex.config.sweep import Evaluation
    from safex.core.types import EnvShape
    from safex.eval.video import VideoSettings
    from safex.learners.learner import Learner

    state = Learner("ppo", EnvShape(60, "box", 2), seed=0,
                    config={"hidden_sizes": (8,)}).state_dict()
    spec = {"env": "PointGoal1", "algo": "ppo", "seed": 0, "config": {}}
    history = [{"train/ep_ret": 1.0, "train/ep_cost": 2.0, "train/cost_rate": 0.002,
                "time/env_steps": 1000.0}]
    settings = Evaluation(video_width=32, video_height=32, video_frames=12).video_settings()
    filmed = EvaluationService(episodes=1, video=settings).evaluate("t", spec, state, history)
    plain = EvaluationService(episodes=1, video=None).evaluate("t", spec, state, history)
    assert plain.video is None and filmed.video is not None
    assert filmed == plain  # filming changes no score
    assert filmed.video.frames == 12 and filmed.video.seed == 2**32
    assert filmed.video.mp4[4:8] == b"ftyp"  # an ISO MP4 container
    assert filmed.video.filmstrip.startswith(b"\x89PNG")
    data = json.loads(json.dumps(filmed.as_dict()))
    assert data["video"] == {"bytes": len(filmed.video.mp4), "frames": 12, "seed": 2**32,
                             "cost_frames": filmed.video.cost_frames}
    metrics = filmed.metrics()
    assert {"eval/goals", "eval/cost_hazards"} <= set(metrics)  # Goal1: hazards only
    assert VideoSettings(**settings).camera == "track"
    assert Evaluation(video=False).video_settings() is None
    # Logged as the driver does, read back as the dashboard does.
    from safex.eval.tracking import MlflowTracker, run_video

    uri = store  # the module's SQLite store, a new experiment in it
    tracker = MlflowTracker(uri, "videos")
    run_id = tracker.start_run("t", {"safex.trial_id": "t"}, {})
    assert run_video(uri, run_id) is None
    tracker.log_video(run_id, filmed.video.mp4, filmed.video.filmstrip)
    found = run_video(uri, run_id)
    assert found is not None and found["filmstrip"] == filmed.video.filmstrip
    assert found["uri"] == f"runs:/{run_id}/video/final.mp4"
    path = pathlib.Path(tracker.client.download_artifacts(run_id, "video/final.mp4",
                                                          str(tmp_path)))
    assert path.read_bytes() == filmed.video.mp4
    with imageio.get_reader(path, format="FFMPEG") as reader:
        assert sum(1 for _ in reader) == 12
