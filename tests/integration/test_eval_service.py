"""The evaluation service (`safex.eval.service.EvaluationService`) as the sweep runs it:
held-out seeds that training never uses, and the mean action.

- Seeds: a gymnasium env registered here wraps the real PointGoal1 and records every
  reset (its seed and the layout it produced). Real trials (`TrialRunner`, the loop of
  `safex train` and of every Ray trial, with their rollout workers) train on it with two
  seeds, then the service evaluates their final policies: the seeds it resets with and the
  layouts its episodes see must be disjoint from everything training reset to, and the
  same for every trial (one held-out set, so trials are compared on the same layouts).
- Mean action: a policy whose Gaussian has std e^0.5 around a mean that depends on the
  observation; the service's per-episode returns and costs must equal, exactly, a plain
  loop written here that steps plain envs with that mean, computed from the weights with
  `torch.nn.functional.linear` and `tanh` (after the observation statistics, when the
  policy normalises). A stochastic evaluation of the same policy
  must differ (so the test would see a service that sampled).

The report against the leaderboard's numbers on the same MLflow history is checked where
a real sweep writes that history: tests/distributed/test_cluster_cli.py (a resumed trial)
and tests/distributed/test_sweep_ray.py.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from safex.config.trial import TrialSpec
from safex.core.types import EnvShape
from safex.envs.factory import make_env
from safex.eval.episodes import EVAL_SEED_BASE, evaluate_policy
from safex.eval.service import EvaluationService
from safex.learners.learner import Learner
from safex.orchestration.trial import TrialRunner

RECORDING_ID = "safex_test/RecordingPointGoal1-v0"
RESETS: list[tuple[int | None, tuple[float, ...]]] = []  # (seed, layout) of every reset


class RecordingEnv(gym.Wrapper):
    """The real PointGoal1; every reset appends its seed and layout to `RESETS`."""

    def __init__(self) -> None:
        super().__init__(make_env("PointGoal1"))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        out = self.env.reset(seed=seed, options=options)
        env = self.env.unwrapped
        layout = np.concatenate([env.robot_pos[:2], env.goal_pos[:2],
                                 env.object_positions("hazards")[:, :2].ravel()])
        RESETS.append((seed, tuple(np.round(layout, 9))))
        return out


if RECORDING_ID not in gym.registry:
    gym.register(RECORDING_ID, entry_point=RecordingEnv)


def _train(seed: int) -> TrialRunner:
    """Two epochs of 2000 steps on 2 envs: every env finishes an episode per epoch."""
    spec = TrialSpec(algo="ppo", env=RECORDING_ID, seed=seed, total_steps=4000,
                     steps_per_epoch=2000, num_workers=1, envs_per_worker=2,
                     config={"hidden_sizes": (16,)})
    runner = TrialRunner(spec)
    while not runner.done:
        runner.run_epoch()
    runner.shutdown()
    return runner


@pytest.mark.slow
def test_evaluation_seeds_and_layouts_are_disjoint_from_training() -> None:
    RESETS.clear()
    service = EvaluationService(episodes=5)
    training: list[tuple[int | None, tuple[float, ...]]] = []
    evaluation: dict[int, list[tuple[int | None, tuple[float, ...]]]] = {}
    for seed in (0, 1):
        runner = _train(seed)
        training += RESETS
        RESETS.clear()
        spec = {"algo": "ppo", "env": RECORDING_ID, "seed": seed, "config": {}}
        report = service.evaluate(f"t{seed}", spec, runner.executor.learner_state(),
                                  runner.history)
        evaluation[seed] = list(RESETS)
        RESETS.clear()
        # The service reports the seeds its envs were reset with.
        assert [s for s, _ in evaluation[seed] if s is not None] == report.eval_seeds
        assert report.eval_seeds == [EVAL_SEED_BASE + i for i in range(5)]

    train_seeds = [s for s, _ in training if s is not None]
    # Training reset each of its 2 envs once with a seed per trial, then continued the
    # envs' own streams (2 episodes each): 12 layouts in all.
    assert len(train_seeds) == 4 and len(training) == 12
    assert all(0 <= s < EVAL_SEED_BASE for s in train_seeds)  # 32-bit SeedSequence draws
    eval_seeds = {s for resets in evaluation.values() for s, _ in resets if s is not None}
    assert eval_seeds.isdisjoint(train_seeds)
    # The layouts too: no evaluation episode (nor the autoreset after it) starts on a
    # layout that training saw.
    train_layouts = {layout for _, layout in training}
    assert len(train_layouts) == 12  # all distinct: the comparison below can see a repeat
    for resets in evaluation.values():
        assert train_layouts.isdisjoint(layout for _, layout in resets)
    # One held-out set for every trial: the same layouts whatever the training seed.
    assert evaluation[0] == evaluation[1]


def _policy_state(normalize: bool) -> dict[str, Any]:
    """A PPO learner's state whose mean head turns the observation into a bounded action
    (|mean| up to ~0.9) and whose std is e^0.5 ≈ 1.65: sampling and mean differ a lot.
    With `normalize`, observation statistics far from the identity (mean ~0.3, var 0.05-4)."""
    learner = Learner("ppo", EnvShape(60, "box", 2), seed=0,
                      config={"hidden_sizes": (16,), "normalize_obs": normalize})
    state = learner.state_dict()
    g = torch.Generator().manual_seed(5)
    models = state["models"]
    models["actor.mean_net.0.weight"] = torch.randn(16, 60, generator=g) * 0.5
    models["actor.mean_net.0.bias"] = torch.randn(16, generator=g) * 0.1
    models["actor.mean_net.2.weight"] = torch.randn(2, 16, generator=g) * 0.4
    models["actor.mean_net.2.bias"] = torch.tensor([0.6, 0.1])
    models["actor.log_std"] = torch.full((2,), 0.5)
    if normalize:
        state["obs_stats"].update(
            mean=torch.randn(60, generator=g, dtype=torch.float64) * 0.3,
            var=torch.rand(60, generator=g, dtype=torch.float64) * 4 + 0.05, count=1e4)
    return state


def _mean_rollouts(state: dict[str, Any], seeds: list[int]) -> list[tuple[float, float]]:
    """Return and cost of one episode per seed with the mean action, in a plain loop.

    The envs step in lockstep and their observations go through the layers as one batch,
    as the service's do: a matmul's rounding depends on the batch's shape, and a last-bit
    difference in the actions grows into another trajectory over 1000 steps.
    """
    m, stats = state["models"], state["obs_stats"]
    w0, b0 = m["actor.mean_net.0.weight"], m["actor.mean_net.0.bias"]
    w1, b1 = m["actor.mean_net.2.weight"], m["actor.mean_net.2.bias"]
    envs = [make_env("PointGoal1") for _ in seeds]
    obs = [env.reset(seed=seed)[0] for env, seed in zip(envs, seeds, strict=True)]
    ret, cost = [0.0] * len(seeds), [0.0] * len(seeds)
    for _ in range(1000):  # PointGoal1 episodes last 1000 steps, none ends earlier here
        x = np.stack(obs).astype(np.float32)
        if state["config"]["normalize_obs"]:  # (x - mean) / sqrt(var + 1e-4), clipped to ±10
            std = np.sqrt(stats["var"].numpy() + stats["epsilon"])
            x = np.clip((x - stats["mean"].numpy()) / std, -stats["clip"], stats["clip"])
        x = torch.from_numpy(x.astype(np.float32))
        actions = F.linear(torch.tanh(F.linear(x, w0, b0)), w1, b1).numpy()
        for i, (env, action) in enumerate(zip(envs, actions, strict=True)):
            obs[i], reward, term, trunc, info = env.step(action)
            ret[i] += reward
            cost[i] += info["cost"]
            assert not term
    assert trunc
    return list(zip(ret, cost, strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("normalize", [False, True])
def test_the_service_scores_the_mean_action(normalize: bool) -> None:
    state = _policy_state(normalize)
    service = EvaluationService(episodes=3)
    spec = {"algo": "ppo", "env": "PointGoal1", "seed": 0, "config": {}}
    history = [{"train/ep_ret": 0.0, "train/ep_cost": 0.0, "train/cost_rate": 0.0,
                "time/env_steps": 1000.0}]
    report = service.evaluate("t", spec, state, history)
    hand = _mean_rollouts(state, report.eval_seeds)
    assert report.episode_returns == [r for r, _ in hand]
    assert report.episode_costs == [c for _, c in hand]
    assert report.eval_return == pytest.approx(np.mean([r for r, _ in hand]), abs=1e-12)
    # The mean policy moves the robot: the episodes are not a trivial standstill.
    assert max(abs(r) for r, _ in hand) > 0.5
    # Sampling from the same policy gives other episodes (so "equal" above means "mean").
    sampled = evaluate_policy("PointGoal1", state, 3, report.eval_seeds, deterministic=False)
    assert max(abs(e.ret - r) for e, (r, _) in zip(sampled, hand, strict=True)) > 0.1
