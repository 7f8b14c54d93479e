"""Learning on the real environments with small budgets (slow; kept in the suite).

Budgets are chosen so that the effect is large compared with seed noise: a trained PPO
collects several times a random policy's return on PointGoal0, and on PointGoal1 the
Lagrangian methods with a tight cost limit end with a fraction of unconstrained PPO's cost.
"""

from __future__ import annotations

import multiprocessing
import statistics

import pytest

from safex.config.trial import TrialSpec
from safex.envs.random_rollout import random_rollout
from safex.orchestration.trial import TrialRunner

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
    # At 120k steps seeds 0/1/2 clear both bars by 11.0/12.9/5.8 (2026-12-17); at 200k by
    # 17.4 or more.
    runner = _train("ppo", "PointGoal0", 120_000)
    first, last = runner.history[0]["train/ep_ret"], _tail(runner, "train/ep_ret")
    print(f"random {random_return:.2f}, PPO first epoch {first:.2f}, last epochs {last:.2f}")
    assert last > random_return + 3.0
    assert last > first + 3.0


# The Lagrangian comparison; benchmarks/learning_test_margins.py runs these same jobs over
# seeds and budgets, so the bounds below can be checked before a budget changes.
COST_STEPS = 160_000
COST_TAIL_EPOCHS = 3  # 60 episodes per tail estimate
PPO_COST_ABOVE, LAMBDA_ABOVE, COST_RATIO_BELOW = 25.0, 0.5, 0.7
COST_JOBS = (("ppo", {}), ("ppo_lagrangian", {"cost_limit": 5.0, "lagrangian_lr": 0.05}),
             ("pid_lagrangian", {"cost_limit": 5.0, "ki": 0.05, "kp": 0.5, "ema_alpha_p": 0.5}))


def cost_spec(algo: str, config: dict[str, object], seed: int = 1,
              steps: int = COST_STEPS) -> TrialSpec:
    return TrialSpec(algo=algo, env="PointGoal1", seed=seed, total_steps=steps,
                     steps_per_epoch=20_000, envs_per_worker=20, config={**SMALL, **config})


def _final_cost(job: tuple[str, dict[str, object]]) -> tuple[float, float]:
    runner = TrialRunner(cost_spec(*job))
    while not runner.done:
        runner.run_epoch()
    return (_tail(runner, "train/ep_cost", epochs=COST_TAIL_EPOCHS),
            runner.history[-1]["lagrange/lambda"])


# The on-policy families added beside the thesis's, one representative each where the short
# budget shows the effect: P3O (penalty function) and CRPO (primal switching). At 160k steps,
# seeds 1/2, their cost ratios to PPO were 0.15/0.16 and 0.32/0.19 (2026-12-24,
# benchmarks/results/learning_test_margins_new_families_2026-12-24.json; FOCOPS, 0.49/0.60,
# is too close to the bound for a test at this budget).
NEW_FAMILY_JOBS = (("p3o", {"cost_limit": 5.0}), ("crpo", {"cost_limit": 5.0}))


@pytest.fixture(scope="module")
def final_costs() -> dict[str, tuple[float, float]]:
    """(tail cost, final λ) of every cost job, PPO's run shared by both tests. One process
    per job: each job's numbers are its own (seeded, one thread), whatever the pool."""
    jobs = COST_JOBS + NEW_FAMILY_JOBS
    with multiprocessing.get_context("spawn").Pool(len(jobs)) as pool:
        results = pool.map(_final_cost, jobs)
    costs = {algo: result for (algo, _), result in zip(jobs, results, strict=True)}
    print("final costs: " + ", ".join(f"{a} {c:.1f} (λ {lam:.2f})"
                                      for a, (c, lam) in costs.items()))
    return costs


def test_lagrangian_methods_bring_cost_down_where_ppo_does_not(final_costs) -> None:
    # A tight limit makes the multiplier act early; 60 episodes per tail estimate. Gains are
    # explicit (fast P smoothing for an 8-epoch run), so default changes leave this as is.
    # At 160k steps, seeds 1/2/3 end at ppo_lagrangian/ppo cost ratios 0.38/0.35/0.18 and
    # pid 0.22/0.21/0.26 (2026-12-18, benchmarks/learning_test_margins.py), so the 0.7 bound
    # holds off this test's seed too; at 120k the worst of the six is 0.48, at 100k 0.61.
    (ppo, _), (lag, lag_lambda), (pid, pid_lambda) = (
        final_costs[a] for a in ("ppo", "ppo_lagrangian", "pid_lagrangian"))
    assert ppo > PPO_COST_ABOVE  # unconstrained PPO runs through hazards on its way to the goals
    assert lag_lambda > LAMBDA_ABOVE and pid_lambda > LAMBDA_ABOVE
    assert lag < COST_RATIO_BELOW * ppo
    assert pid < COST_RATIO_BELOW * ppo


def test_penalty_and_primal_methods_bring_cost_down_where_ppo_does_not(final_costs) -> None:
    ppo = final_costs["ppo"][0]
    assert ppo > PPO_COST_ABOVE
    for algo, _ in NEW_FAMILY_JOBS:
        assert final_costs[algo][0] < COST_RATIO_BELOW * ppo, (algo, final_costs[algo], ppo)
