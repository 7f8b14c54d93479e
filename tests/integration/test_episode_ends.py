"""How episode ends reach the learner: an exception is a termination (no bootstrap), a goal
that cannot be resampled terminates, a time limit bootstraps."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safex.envs import make
from safex.learners.learner import Learner
from safex.workers.rollout import RolloutWorker


def test_physics_instability_is_a_termination_for_the_learner() -> None:
    worker = RolloutWorker("CarGoal1", num_envs=2, seed=0)
    learner = Learner("ppo", worker.shape, seed=0, config={"hidden_sizes": (16,)})
    worker.set_weights(learner.get_weights())
    worker.sample(2 * 5)
    worker.envs.envs[1].data.qvel[:] = np.nan  # env 1 blows up at its next step
    chunk = worker.sample(2 * 4)
    # The env says "truncated" (Safety Gym's exception); the worker records a termination.
    assert chunk.terminated[0, 1] and not chunk.truncated[0, 1]
    assert not chunk.terminated[0, 0] and chunk.episode_start[1, 1]
    assert chunk.rewards[0, 1] == -10.0
    batch, _ = learner.build_batch([chunk])
    row = 0 * 2 + 1
    with torch.no_grad():
        value = learner.models.reward_critic(batch.obs[row:row + 1]).item()
    # No bootstrap through the exception and no carry from the next (new) episode.
    assert batch.adv_r[row].item() == pytest.approx(-10.0 - value, abs=1e-5)
    _, rows = chunk.truncation_rows()
    assert row not in rows.tolist()


def test_goal_that_cannot_be_resampled_terminates_the_episode() -> None:
    env = make("PointGoal1")
    env.reset(seed=3)
    env._layout_keepout[:] = 50.0  # every other object now blocks the whole arena
    goal_xy = env.data.mocap_pos[env.world.mocap["goal"][0], :2].copy()
    env.set_robot_pose(goal_xy)
    _, _, terminated, truncated, info = env.step(np.zeros(2))
    assert info["goal_met"] and terminated and not truncated


def test_goal_that_can_be_resampled_moves_and_the_episode_goes_on() -> None:
    env = make("PointGoal1")
    env.reset(seed=3)
    goal_xy = env.data.mocap_pos[env.world.mocap["goal"][0], :2].copy()
    env.set_robot_pose(goal_xy)
    _, _, terminated, _, info = env.step(np.zeros(2))
    assert info["goal_met"] and not terminated
    assert not np.allclose(env.data.mocap_pos[env.world.mocap["goal"][0], :2], goal_xy)
