"""safex beside the original Safety Gym (issue 12 §3): which envs pair, the agreement rule
checked against hand computations, and the dashboard view read from a real MLflow store
(curves compared with numpy means of `MlflowClient.get_metric_history`)."""

from __future__ import annotations

import math
import pathlib
import re
from typing import Any

import numpy as np
import pandas as pd
import pytest
from test_dashboard_views import VALUES, _client, _experiment, _history, _run, chart, line

from safex.dashboard.report import dashboard_page
from safex.eval.suite_comparison import compare_suites, original_counterparts

EXPERIMENT = "fidelity-sweep"
EPOCHS = 7


def test_original_ids_pair_with_their_native_env_only() -> None:
    envs = ["PointGoal1", "original:PointGoal1", "original:Safexp-PointButton1-v0",
            "PointButton1", "original:CarGoal1", "external:/usr/bin/python3:CartPole-v1",
            "CartPole-v1"]
    assert original_counterparts(envs) == {"PointGoal1": "original:PointGoal1",
                                           "PointButton1": "original:Safexp-PointButton1-v0"}
    assert original_counterparts(["original:CarGoal1", "CarGoal2"]) == {}


def _rows(env: str, algo: str, values: dict[str, list[float]]) -> list[dict[str, Any]]:
    n = len(next(iter(values.values())))
    return [{"env": env, "algorithm": algo, "seed": s, **{k: v[s] for k, v in values.items()}}
            for s in range(n)]


def test_agreement_is_a_mean_difference_within_the_larger_seed_range() -> None:
    df = pd.DataFrame(
        _rows("PointGoal1", "ppo", {"J_r": [10.0, 14.0], "J_c": [50.0, 52.0]})
        + _rows("original:PointGoal1", "ppo", {"J_r": [15.0, 17.0], "J_c": [60.0, 70.0]})
        + _rows("PointGoal1", "ppo_lagrangian", {"J_r": [3.0], "J_c": [20.0]})
        + _rows("original:PointGoal1", "ppo_lagrangian", {"J_r": [3.0], "J_c": [math.nan]})
        + _rows("original:PointGoal1", "trpo", {"J_r": [1.0], "J_c": [1.0]}))
    out = compare_suites(df).set_index(["algorithm", "score"])
    assert sorted(out.index) == [("ppo", "J_c"), ("ppo", "J_r"),
                                 ("ppo_lagrangian", "J_c"), ("ppo_lagrangian", "J_r")]
    r = out.loc[("ppo", "J_r")]  # means 12 and 16: |Δ| 4 = the safex range 4 -> agree
    assert (r.safex_mean, r.original_mean, r.difference, r.spread) == (12.0, 16.0, 4.0, 4.0)
    assert r.agree is True and (r.safex_seeds, r.original_seeds) == (2, 2)
    c = out.loc[("ppo", "J_c")]  # means 51 and 65: |Δ| 14 > the original's range 10
    assert (c.difference, c.spread, c.agree) == (14.0, 10.0, False)
    assert (c.original_min, c.original_max) == (60.0, 70.0)
    one = out.loc[("ppo_lagrangian", "J_r")]  # one seed each: only equal values agree
    assert (one.spread, one.agree) == (0.0, True)
    missing = out.loc[("ppo_lagrangian", "J_c")]
    assert missing.agree is None and missing.original_seeds == 0


# Per (env, seed): return per epoch and cost per epoch, chosen so that J_r (last five
# epochs) agrees across suites and J_c does not.
def _series(suite: int, seed: int) -> tuple[list[float], list[float]]:
    ret = [1.0 + e + 0.5 * seed + 0.25 * suite for e in range(EPOCHS)]
    cost = [40.0 - e + 2.0 * seed + 20.0 * suite for e in range(EPOCHS)]
    return ret, cost


@pytest.fixture(scope="module")
def fidelity_page(tmp_path_factory: pytest.TempPathFactory
                  ) -> tuple[dict[tuple[str, int], str], str, list[Any], str]:
    root = tmp_path_factory.mktemp("fidelity")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    client = _client(uri)
    exp, parent = _experiment(client, EXPERIMENT, root)
    ids = {}
    for suite, env in enumerate(("PointGoal1", "original:PointGoal1")):
        for seed in (0, 1):
            ret, cost = _series(suite, seed)
            ids[(env, seed)] = _run(
                client, exp, parent, algo="ppo", env=env, seed=seed,
                metrics={"train/ep_ret": ret, "train/ep_cost": cost,
                         "train/cost_rate": [c / 1000 for c in cost],
                         "time/env_steps": [1000.0 * (e + 1) for e in range(EPOCHS)]})
    page, charts = dashboard_page(uri, EXPERIMENT)
    return ids, page, charts, uri


def test_fidelity_view_draws_both_suites_and_states_the_verdicts(
        fidelity_page: tuple[dict[tuple[str, int], str], str, list[Any], str]) -> None:
    ids, page, charts, uri = fidelity_page
    client = _client(uri)
    for key, title in (("train/ep_ret", "return"), ("train/ep_cost", "cost")):
        ax = chart(charts, f"PointGoal1: {title}, safex and original").figure.axes[0]
        for env, label in (("PointGoal1", "ppo · safex"), ("original:PointGoal1",
                                                         "ppo · original")):
            per_seed = [_history(client, ids[(env, s)], key) for s in (0, 1)]
            expected = np.mean([[h[e] for e in range(EPOCHS)] for h in per_seed], axis=0)
            x, y = line(ax, label)
            np.testing.assert_allclose(x, 1000.0 * np.arange(1, EPOCHS + 1))
            np.testing.assert_allclose(y, expected)
    body = page.split('<table class="fidelity">')[1].split("</table>")[0]
    rows = [re.findall(r"<td>(.*?)</td>", r) for r in re.findall(r'<tr class="row">(.*?)</tr>',
                                                                  body)]
    by_score = {r[2]: r for r in rows}
    assert set(by_score) == {"J_r", "J_c"}

    def tail(suite: int, seed: int, which: int) -> float:
        return float(np.mean(_series(suite, seed)[which][-5:]))

    for score, which, agree in (("J_r", 0, "yes"), ("J_c", 1, "no")):
        s = [tail(0, seed, which) for seed in (0, 1)]
        o = [tail(1, seed, which) for seed in (0, 1)]
        row = by_score[score]
        assert row[3] == f"{np.mean(s):.3f} [{min(s):.3f}, {max(s):.3f}] (2 seeds)"
        assert row[4] == f"{np.mean(o):.3f} [{min(o):.3f}, {max(o):.3f}] (2 seeds)"
        assert float(row[5]) == pytest.approx(abs(np.mean(s) - np.mean(o)), abs=5e-4)
        assert float(row[6]) == pytest.approx(max(np.ptp(s), np.ptp(o)), abs=5e-4)
        assert row[7] == agree


def test_fidelity_view_only_with_both_suites(
        values: tuple[str, dict[int, str]]) -> None:
    page, charts = dashboard_page(values[0], VALUES)
    assert 'id="fidelity"' not in page
    assert not any("safex and original" in c.title for c in charts)


@pytest.fixture(scope="module")
def values(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[int, str]]:
    from test_dashboard_views import _values_store

    root: pathlib.Path = tmp_path_factory.mktemp("values")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    return uri, _values_store(uri, root)
