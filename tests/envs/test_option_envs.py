"""The option-discovery tasks' x-y position in `info` (thesis ch. 4 trajectory plots)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import safex.envs  # noqa: F401  (registers the safex/ ids)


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
