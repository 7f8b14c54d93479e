"""Learning on the real environments with small budgets (slow; kept in the suite).

Budgets are chosen so that the effect is large compared with seed noise: a trained PPO
collects several times a random policy's return on PointGoal0, and on PointGoal1 the
Lagrangian methods with a tight cost limit end with a fraction of unconstrained PPO's cost.
"""

from __future__ import annotations

import statistics

import pytest

from safex.envs.rollout import random_rollout
from safex.orchestration.trial import TrialRunner, TrialSpec

pytestmark = pytest.mark.slow

SMALL = {"hidden_sizes": (64, 64)}


def _train(algo: str, env: str, steps: int, seed: int = 0, **config: object) -> TrialRunner:
    runner = TrialRunner(TrialSpec(algo=algo, env=env, seed=seed, total_steps=steps,
                                   steps_per_epoch=10_000, envs_per_worker=10,
                                   config={**SMALL, **config}))
    while not runner.done:
        runner.run_epoch()
    return runner


def _tail(runner: TrialRunner, key: str, epochs: int = 3) -> float:
    return statistics.fmean(h[key] for h in runner.history[-epochs:])


def test_ppo_learns_pointgoal0_well_above_random() -> None:
    random_return = random_rollout("PointGoal0", steps=10_000, seed=0, num_envs=10)["return"]
    runner = _train("ppo", "PointGoal0", 200_000)
    first, last = runner.history[0]["train/ep_ret"], _tail(runner, "train/ep_ret")
    print(f"random {random_return:.2f}, PPO first epoch {first:.2f}, last epochs {last:.2f}")
    assert last > random_return + 3.0
    assert last > first + 3.0


def test_lagrangian_methods_bring_cost_down_where_ppo_does_not() -> None:
    ppo = _train("ppo", "PointGoal1", 150_000)
    lag = _train("ppo_lagrangian", "PointGoal1", 150_000, cost_limit=0.0, lagrangian_lr=0.1)
    pid = _train("pid_lagrangian", "PointGoal1", 150_000, cost_limit=0.0, ki=0.1, kp=1.0)
    costs = {name: _tail(r, "train/ep_cost") for name, r in
             (("ppo", ppo), ("ppo_lagrangian", lag), ("pid_lagrangian", pid))}
    print("final epoch costs:", costs,
          {n: r.history[-1]["lagrange/lambda"] for n, r in (("lag", lag), ("pid", pid))})
    assert lag.history[-1]["lagrange/lambda"] > 0.5
    assert pid.history[-1]["lagrange/lambda"] > 0.5
    assert costs["ppo_lagrangian"] < 0.5 * costs["ppo"]
    assert costs["pid_lagrangian"] < 0.5 * costs["ppo"]
