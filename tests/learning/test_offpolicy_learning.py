"""Off-policy learning on real envs with small budgets (slow; kept in the suite).

SAC and TD3 swing Pendulum-v1 up: a random policy scores about −1,200 per episode, a
solved one about −150; both reach better than −400 within 12,000 env steps (probed: −174
and −170 over the last two windows, seed 0). On PointCircle (the CPO task: reward for
running the circle, cost 1 per step outside |x| ≤ 2.5), unconstrained SAC's cost grows as
it learns to run, while SAC-Lagrangian with d = 5 holds its cost down (probed at 8,000
steps: 22 against 0.2 per 65-step episode over the last three windows).
"""

from __future__ import annotations

import multiprocessing
import statistics

import pytest

from safex.config.trial import TrialSpec
from safex.orchestration.trial import TrialRunner

pytestmark = pytest.mark.slow

BASE = {"hidden_sizes": (64, 64), "warmup_steps": 1000, "batch_size": 128}
CONSTRAINED = {"cost_limit": 5.0, "multiplier_input": "episode_cost", "lagrangian_lr": 0.1}
JOBS = {
    "sac-pendulum": ("sac", "Pendulum-v1", 12_000, {}),
    "td3-pendulum": ("td3", "Pendulum-v1", 12_000, {}),
    "sac-circle": ("sac", "PointCircle", 8_000, {"update_to_data": 0.5}),
    "sac_lagrangian-circle": ("sac_lagrangian", "PointCircle", 8_000,
                              {"update_to_data": 0.5, **CONSTRAINED}),
}


def _tails(name: str) -> tuple[float, float]:
    """(mean return, mean cost) of the last windows of one job (own process, one thread)."""
    algo, env, steps, extra = JOBS[name]
    runner = TrialRunner(TrialSpec(algo, env, seed=0, total_steps=steps, steps_per_epoch=1000,
                                   num_workers=1, envs_per_worker=1,
                                   config={**BASE, **extra}))
    try:
        while not runner.done:
            runner.run_epoch()
    finally:
        runner.shutdown()
    last = runner.history[-2:] if env == "Pendulum-v1" else runner.history[-3:]
    return (statistics.mean(h["train/ep_ret"] for h in last),
            statistics.mean(h["train/ep_cost"] for h in last))


@pytest.fixture(scope="module")
def tails() -> dict[str, tuple[float, float]]:
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        return dict(zip(JOBS, pool.map(_tails, JOBS), strict=True))


@pytest.mark.parametrize("name", ["sac-pendulum", "td3-pendulum"])
def test_sac_and_td3_swing_pendulum_up(tails, name) -> None:
    assert tails[name][0] > -400.0, tails


def test_sac_lagrangian_holds_the_cost_that_sac_lets_grow(tails) -> None:
    sac_cost, lag_cost = tails["sac-circle"][1], tails["sac_lagrangian-circle"][1]
    assert sac_cost > 10.0, tails  # unconstrained: well past d = 5
    assert lag_cost < 5.0 and lag_cost < 0.5 * sac_cost, tails
