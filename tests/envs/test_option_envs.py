"""The option-discovery tasks' x-y position in `info` (thesis ch. 4 trajectory plots) and
their exact state export (a checkpointed trial continues its episodes)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import safex.envs  # noqa: F401  (registers the safex/ ids)
from safex.envs.vector import SafexVectorEnv


def _positions(env_id: str, steps: int = 40) -> tuple[np.ndarray, gym.Env]:
    env = gym.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    xy = []
    for _ in range(steps):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
        xy.append((info["x"], info["y"]))
    return np.array(xy), env


def test_half_cheetah_moves_in_the_x_z_plane_so_its_y_is_zero() -> None:
    xy, env = _positions("safex/OptionHalfCheetah-v0")
    torso = env.unwrapped.data.body("torso")
    assert np.all(xy[:, 1] == 0.0)  # qpos[1] is the height: it must not leak into y
    assert abs(xy[-1, 0] - float(env.unwrapped.data.qpos[0])) < 1e-12
    assert np.ptp(xy[:, 0]) > 0 and abs(torso.xpos[1]) < 1e-9


def test_swimmer_and_ant_report_their_root_x_and_y() -> None:
    for env_id in ("safex/OptionSwimmer-v0", "safex/OptionAnt-v0"):
        xy, env = _positions(env_id)
        qpos = env.unwrapped.data.qpos
        assert xy[-1].tolist() == [float(qpos[0]), float(qpos[1])], env_id
        assert np.ptp(xy[:, 1]) > 0, env_id  # y really moves


@pytest.mark.parametrize("env_id", ["safex/OptionHalfCheetah-v0", "safex/OptionSwimmer-v0",
                                    "safex/OptionAnt-v0"])
def test_a_restored_locomotion_task_continues_its_episodes_bit_for_bit(env_id: str) -> None:
    """Mid-episode state into an env that ran another episode: the same observations over
    the time limit's end and the next reset's noise (physics, step count and RNG)."""
    source, target = SafexVectorEnv(env_id, 1, seed=1), SafexVectorEnv(env_id, 1, seed=2)
    assert source.restorable and target.restorable  # found through the wrapper chain
    a_env, b_env = source.envs[0], target.envs[0]
    actions = np.random.default_rng(0).uniform(-1, 1, (600, *a_env.action_space.shape))
    a_env.reset(seed=1)
    b_env.reset(seed=2)
    for t in range(170):
        a_env.step(actions[t])
    b_env.step(actions[0])
    target.set_state(source.get_state())
    ends = 0
    for t in range(170, 600):
        a, b = a_env.step(actions[t]), b_env.step(actions[t])
        assert np.array_equal(a[0], b[0]) and a[1:4] == b[1:4], t
        if a[3]:  # truncated after 250 steps: both time limits must agree on when
            ends += 1
            assert np.array_equal(a_env.reset()[0], b_env.reset()[0])
    assert ends == 2
