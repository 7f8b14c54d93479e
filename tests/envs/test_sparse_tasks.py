"""Thesis ch. 3's sparse-reward tasks: dimensions, the sparse rewards in scripted scenes,
and the measured behaviour the task spec records (`thesis_tasks_spec.md` §3)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.cpo.gather import APPLE, BOMB
from safex.envs.sparse import TASKS
from safex.envs.sparse.atari import scale_ram

DIMS = {"safex/SparseMountainCar-v0": (2, 1), "safex/SparseCartpoleSwingup-v0": (4, 1),
        "safex/SparseHalfCheetah-v0": (20, 6), "safex/SparseSwimmer-v0": (13, 2),
        "safex/SwimmerGather-v0": (33, 2)}


@pytest.mark.parametrize("env_id", sorted(DIMS))
def test_dimensions_are_the_thesis_ones(env_id: str) -> None:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (DIMS[env_id][0],) and env.action_space.shape == (DIMS[env_id][1],)
    assert env_id in TASKS


def test_half_cheetah_pays_one_only_past_five_metres() -> None:
    env = gym.make("safex/SparseHalfCheetah-v0").unwrapped
    env.reset(seed=0)
    assert env.model.body_subtreemass[env.torso] == pytest.approx(14.0)
    assert env.step(np.zeros(6))[1] == 0.0
    env.data.qpos[0] = 6.0  # teleport the root past x = 5
    mujoco.mj_forward(env.model, env.data)
    _, reward, terminated, _, _ = env.step(np.zeros(6))
    assert reward == 1.0 and not terminated and env.com()[0] > 5.0


def test_swimmer_pays_one_plus_speed_beyond_two_metres() -> None:
    env = gym.make("safex/SparseSwimmer-v0").unwrapped
    env.reset(seed=0)
    assert env.model.body_subtreemass[env.torso] == pytest.approx(106.81415, abs=1e-4)
    assert env.model.opt.timestep == 0.001 and env.frame_skip == 50
    assert env.step(np.ones(2))[1] == 0.0
    env.data.qpos[0] = -3.0  # |x| > 2 on either side counts
    env.data.qvel[0] = -0.4
    mujoco.mj_forward(env.model, env.data)
    _, reward, _, _, _ = env.step(np.zeros(2))
    assert reward == pytest.approx(1.0 + abs(env.com_velocity()[0]))
    assert reward > 1.0


def test_swimmer_and_cheetah_restore_exactly() -> None:
    for env_id in ("safex/SparseSwimmer-v0", "safex/SparseHalfCheetah-v0"):
        env = gym.make(env_id).unwrapped
        env.reset(seed=1)
        for _ in range(5):
            env.step(np.full(env.action_space.shape, 0.3))
        state = env.get_state()
        a = [env.step(np.full(env.action_space.shape, -0.5))[0] for _ in range(3)]
        env.set_state(state)
        b = [env.step(np.full(env.action_space.shape, -0.5))[0] for _ in range(3)]
        np.testing.assert_array_equal(a, b)


def _gather(seed: int = 0) -> tuple[gym.Env, np.ndarray]:
    env = gym.make("safex/SwimmerGather-v0").unwrapped
    obs, _ = env.reset(seed=seed)
    return env, obs


def _teleport(env: gym.Env, x: float, y: float) -> np.ndarray:
    """Put the swimmer's COM at (x, y), at rest (joint angles as set), return the COM."""
    mujoco.mj_forward(env.model, env.data)
    com = env.com()
    env.data.qpos[0] += x - com[0]
    env.data.qpos[1] += y - com[1]
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)
    return env.com()


def test_swimmer_gather_layout_is_rllabs_arena() -> None:
    env, obs = _gather(3)
    assert obs.shape == (33,) and env.frame_skip == 50
    np.testing.assert_array_equal(obs[:13], np.concatenate(
        [env.data.qpos, env.data.qvel, env.com()]))
    assert list(env.kinds) == [APPLE] * 8 + [BOMB] * 8
    cells = {tuple(c) for c in env.objects.astype(int).tolist()}
    assert len(cells) == 16 and (0, 0) not in cells
    assert all(x % 2 == 0 and y % 2 == 0 and -6 <= x <= 4 and -6 <= y <= 4 for x, y in cells)


def test_swimmer_gather_apple_pays_one_bomb_costs_one_inside_the_catch_radius() -> None:
    env, _ = _gather()
    env.place_objects(np.array([[2.0, 0.0], [-4.0, 4.0], [4.0, -4.0]]),
                      np.array([APPLE, BOMB, APPLE]))
    _teleport(env, 2.0 - 1.1, 0.0)  # 1.1 from the apple: outside the radius of 1
    _, reward, terminated, _, info = env.step(np.zeros(2))
    assert 1.0 < np.hypot(*(env.com()[:2] - (2.0, 0.0))) < 1.2  # at rest it stays there
    assert reward == 0.0 and len(env.objects) == 3 and not terminated
    _teleport(env, 2.0 - 0.9, 0.0)  # 0.9 from the apple: inside
    _, reward, terminated, _, info = env.step(np.zeros(2))
    assert 0.8 < np.hypot(*(env.com()[:2] - (2.0, 0.0))) < 1.0
    assert reward == 1.0 and info["apples"] == 1 and info["bombs"] == 0
    assert info["cost"] == 0.0 and not terminated
    assert [tuple(o) for o in env.objects] == [(-4.0, 4.0), (4.0, -4.0)]  # removed, no respawn
    _, reward, _, _, _ = env.step(np.zeros(2))  # the same spot pays nothing twice
    assert reward == 0.0
    _teleport(env, -4.0, 4.2)
    _, reward, terminated, _, info = env.step(np.zeros(2))
    assert reward == -1.0 and info["bombs"] == 1 and info["apples"] == 0 and not terminated
    _teleport(env, 4.0, -4.0)  # the last object: the episode ends
    _, reward, terminated, truncated, _ = env.step(np.zeros(2))
    assert reward == 1.0 and terminated and not truncated and len(env.objects) == 0


def test_swimmer_gather_sensors_see_ahead_within_six() -> None:
    """Hand-computed readings (spec §1.6): bin = floor((angle + π/2)/(π/10)), reading
    1 − dist/6, only the half-plane ahead of the root hinge's heading, nearer objects
    overwriting farther ones in a bin."""
    env, _ = _gather()
    env.place_objects(
        np.array([[3.0, 0.0], [4.0, 4.0], [2.0, 2.0], [-3.0, 0.0], [2.0, -2.0], [1.0, -6.5]]),
        np.array([APPLE, APPLE, APPLE, BOMB, BOMB, BOMB]))
    env.data.qpos[2:] = 0.0  # straight, head along +x
    _teleport(env, 0.0, 0.0)
    obs = env._observe()
    apples, bombs = np.zeros(10), np.zeros(10)
    apples[5] = 1.0 - 3.0 / 6.0  # (3, 0): straight ahead
    apples[7] = 1.0 - np.hypot(2.0, 2.0) / 6.0  # (2, 2) at +45° hides (4, 4) behind it
    bombs[2] = 1.0 - np.hypot(2.0, 2.0) / 6.0  # (2, -2) at -45°, to the right
    # (-3, 0) is behind, (1, -6.5) ahead but 6.58 away: neither is seen
    np.testing.assert_allclose(obs[13:], np.concatenate([apples, bombs]), atol=1e-9)
    env.data.qpos[2] = np.pi  # turned round: only the bomb at (-3, 0) is ahead now
    _teleport(env, 0.0, 0.0)
    obs = env._observe()
    bombs = np.zeros(10)
    bombs[5] = 0.5
    np.testing.assert_allclose(obs[13:], np.concatenate([np.zeros(10), bombs]), atol=1e-9)


def test_swimmer_gather_is_deterministic_by_seed_and_restores_exactly() -> None:
    def rollout(seed: int) -> tuple[np.ndarray, list[np.ndarray]]:
        env, obs = _gather(seed)
        rng = np.random.default_rng(7)
        return env.objects.copy(), [obs] + [env.step(rng.uniform(-1, 1, 2))[0]
                                            for _ in range(5)]

    objects_a, obs_a = rollout(11)
    objects_b, obs_b = rollout(11)
    objects_c, _ = rollout(12)
    np.testing.assert_array_equal(objects_a, objects_b)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.array_equal(objects_a, objects_c)
    env, _ = _gather(5)
    env.step(np.full(2, 0.4))
    state = env.get_state()
    a = [env.step(np.full(2, -0.7))[0] for _ in range(3)]
    env.objects = env.objects[:1]
    env.set_state(state)
    b = [env.step(np.full(2, -0.7))[0] for _ in range(3)]
    np.testing.assert_array_equal(a, b)


def test_swimmer_gather_truncates_at_500_steps() -> None:
    env, _ = _gather()
    env.place_objects(np.array([[4.0, 4.0]]), np.array([BOMB]))
    env._steps = 499  # the clock, at a size a test can reach
    _, reward, terminated, truncated, _ = env.step(np.zeros(2))
    assert truncated and not terminated and reward == 0.0


def test_mountain_car_bang_bang_reaches_the_goal_random_does_not() -> None:
    env = gym.make("safex/SparseMountainCar-v0")
    steps = []
    for episode in range(5):
        obs, _ = env.reset(seed=100 + episode)
        total, count = 0.0, 0
        while True:
            obs, reward, terminated, truncated, info = env.step(
                np.array([1.0 if obs[1] >= 0 else -1.0]))
            total, count = total + reward, count + 1
            if terminated or truncated:
                break
        assert info["goal_met"] and terminated and total == 1.0 and reward == 1.0
        steps.append(count)
    assert 60 <= min(steps) and max(steps) <= 100  # the spec measured 75-94
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(500):
        obs, reward, terminated, truncated, _ = env.step(rng.normal(size=1))
        assert reward == 0.0
        if truncated:
            break
    assert truncated


def test_cartpole_swingup_pays_while_upright_and_ends_off_the_rail() -> None:
    env = gym.make("safex/SparseCartpoleSwingup-v0").unwrapped
    obs, _ = env.reset(seed=0)
    assert abs(np.cos(obs[2])) > 0 and np.cos(obs[2]) < 0.8  # starts hanging
    env.pole.angle, env.pole.angularVelocity = 0.0, 0.0
    env.cart.linearVelocity = (0.0, 0.0)
    assert env.step(np.zeros(1))[1] == 1.0
    env.cart.position = (3.5, env.cart.position[1])
    _, reward, terminated, _, _ = env.step(np.zeros(1))
    assert terminated and reward == 0.0
    assert env.cart.mass == pytest.approx(1.0) and env.pole.mass == pytest.approx(0.1)


def test_atari_ram_is_rescaled_and_episodes_are_capped() -> None:
    env = gym.make("safex/PongRAM-v0").unwrapped
    obs, _ = env.reset(seed=0)
    raw = env._ale.unwrapped.ale.getRAM()
    np.testing.assert_allclose(obs, (raw / 128.0 - 1.0) / 3.0)
    assert obs.min() >= -1 / 3 and obs.max() < 1 / 3 and env.max_steps == 5000
    assert env.action_space.n == 6  # Pong's minimal action set
    np.testing.assert_allclose(scale_ram(np.array([0, 128, 255])), [-1 / 3, 0.0, 127 / 384])
    env.max_steps = 7  # the cap, at a size a test can reach
    for _ in range(7):
        _, _, terminated, truncated, _ = env.step(0)
    assert truncated and not terminated
