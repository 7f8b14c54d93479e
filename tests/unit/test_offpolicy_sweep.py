"""Sweeps that mix on- and off-policy algorithms: the off-policy window, its checks, its
estimate."""

from __future__ import annotations

import pathlib

import pytest

from safex.config import load_sweep
from safex.config.yaml_loader import SweepConfigError
from safex.orchestration.estimate import OFF_POLICY_S_PER_UPDATE, builtin_figures

SWEEP = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "on_vs_off_policy.yaml"


def test_off_policy_trials_get_the_window_and_on_policy_the_batch():
    plans = {p.spec.algo: p.spec for p in load_sweep(SWEEP).expand()}
    assert plans["ppo_lagrangian"].steps_per_epoch == 30_000
    for algo in ("sac_lagrangian", "td3_lagrangian", "ddpg_lagrangian"):
        assert plans[algo].steps_per_epoch == 2_000 and plans[algo].epochs == 500


def test_a_warm_up_that_is_not_whole_windows_names_the_window(tmp_path):
    text = SWEEP.read_text().replace("off_policy_steps_per_epoch: 2_000",
                                     "off_policy_steps_per_epoch: 3_000")
    path = tmp_path / "mixed.yaml"
    path.write_text(text)
    with pytest.raises(SweepConfigError, match=r"budget\.off_policy_steps_per_epoch: "
                       r"sac_lagrangian .*warmup_steps \(10000\) must be a multiple"):
        load_sweep(path)


def test_the_estimate_counts_gradient_steps_for_off_policy_trials():
    figures = builtin_figures()
    assert figures.fit("td3_lagrangian") == OFF_POLICY_S_PER_UPDATE["td3_lagrangian"]
    assert figures.policy("td3_lagrangian") == 0.0
    assert figures.fit("ppo_lagrangian") < figures.fit("td3_lagrangian") / 100
