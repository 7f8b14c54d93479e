"""The planner's built-in figures against recorded trials: the SG6 run's trials that ran on
an otherwise idle machine must take within 25% of what `safex submit` estimated for them
(the issue's bar for an estimator bug), whole trial and each part of its epoch."""

from __future__ import annotations

import importlib.util
import pathlib

import pandas as pd
import pytest

from safex.eval.record import load_record
from safex.orchestration import estimate as est

REPO = pathlib.Path(__file__).resolve().parents[2]
RECORD = REPO / "benchmarks" / "results" / "sg6_1m"
BATCH = 30_000


@pytest.fixture(scope="module")
def costs() -> pd.DataFrame:
    spec = importlib.util.spec_from_file_location("sg6_results",
                                                  REPO / "benchmarks" / "sg6_results.py")
    results = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results)
    runs, history, _ = load_record(RECORD)
    trials = pd.read_csv(RECORD / "trials.csv")
    frame = results.trial_costs(trials, runs, history, RECORD)  # estimates from the code now
    return frame[frame["alone"]]


def test_trials_that_ran_alone_took_their_estimate_within_25_percent(costs) -> None:
    assert len(costs) >= 4, "no recorded trial to check the estimator against"
    ratio = costs["wall_s"] / costs["estimate_s"]
    assert ratio.between(0.75, 1.25).all(), costs[["trial_id", "wall_s", "estimate_s"]]


def test_each_part_of_the_epoch_matches_its_figure(costs) -> None:
    """Sampling against the env's sampling figure, the policy step against the
    algorithm's; the fit must be what the model hides behind sampling."""
    figures = est.builtin_figures()
    for row in costs.itertuples():
        sps, _ = figures.sps(row.env)
        assert BATCH / sps == pytest.approx(row.sample_s, rel=0.25), row.trial_id
        assert BATCH * figures.policy(row.algorithm) == pytest.approx(row.update_s,
                                                                      rel=0.25), row.trial_id
        assert row.fit_s < row.sample_s, row.trial_id
