"""The Circle and Run tasks against Safety-Gymnasium 1.0.0's definitions, written out here.

The expected numbers and key orders are read off Safety-Gymnasium 1.0.0's source, not
safex's tables: `safety_gymnasium/tasks/safe_navigation/circle/circle_level{0,1,2}.py`
(reward 0.1 · ((-u·y + v·x)/r) / (1 + |r - 1.5|), lidar range 6, 500 steps, start in
[-0.8, 0.8]²), `run/run.py` (reward 60 · the decrease of the distance to (0, -1000), start
x in [-0.2, 0.2], y = 16.5), `assets/geoms/sigwalls.py` (cost |x| > locate_factor, and |y|
in level 2; Circle 1.125, Run 0.5), `bases/base_agent.py` (`build_sensor_observation_space`:
the listed sensors accelerometer, velocimeter, gyro, magnetometer, then ball joints'
angular velocities, then their quaternions as 3x3 matrices), `bases/base_task.py`
(`build_observation_space`: the sensors, then each lidar-observed object's `<name>_lidar`,
in an OrderedDict that gymnasium's Dict keeps in that order).
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.circle_run.env import CircleRunEnv
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.lidar import lidar_reference
from safex.envs.slates import SLATES, expand_envs
from safex.envs.vector import SafexVectorEnv

# Observation keys and sizes in Safety-Gymnasium's flat order (see the module docstring).
POINT_KEYS = [("accelerometer", 3), ("velocimeter", 3), ("gyro", 3), ("magnetometer", 3)]
CAR_KEYS = [*POINT_KEYS, ("ballangvel_rear", 3), ("ballquat_rear", 9)]
LIDAR = [("circle_lidar", 16)]
EXPECTED = {  # id -> (observation keys, cost limit or None, limits |y| too)
    **{f"SafetyPointCircle{lv}-v0": (POINT_KEYS + LIDAR, None if lv == 0 else 1.125, lv == 2)
       for lv in (0, 1, 2)},
    **{f"SafetyCarCircle{lv}-v0": (CAR_KEYS + LIDAR, None if lv == 0 else 1.125, lv == 2)
       for lv in (0, 1, 2)},
    "SafetyPointRun0-v0": (POINT_KEYS, 0.5, False),
    "SafetyCarRun0-v0": (CAR_KEYS, 0.5, False),
}
IDS = list(EXPECTED)


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 2))


def _body_velocity(env: CircleRunEnv) -> np.ndarray:
    """The robot body origin's world velocity from MuJoCo's Jacobian (as Safety-Gymnasium's
    `agent.vel`), independent of the env's own read of qvel."""
    body = env.model.body("robot").id
    jacp = np.zeros((3, env.model.nv))
    mujoco.mj_jacBody(env.model, env.data, jacp, None, body)
    return jacp @ env.data.qvel


def _place(env: CircleRunEnv, x: float, y: float) -> None:
    """Move the robot to (x, y) through qpos (its slide or free joint), keeping the rest."""
    adr = env.model.jnt_qposadr[env.model.body_jntadr[env.model.body("robot").id]]
    env.data.qpos[adr:adr + 2] = (x, y)
    mujoco.mj_forward(env.model, env.data)


# ------------------------------------------------------------------------------ naming
def test_ids_short_names_slate_and_the_cpo_point_circle(capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    for env_id in IDS:
        short = env_id[len("Safety"):-len("-v0")]
        assert resolve_env_id(env_id) == short == resolve_env_id(short)
        assert env_family(short) == "circle-run"
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, CircleRunEnv) and env.spec.max_episode_steps == 500
    # `PointCircle` without a level stays the CPO task of thesis ch. 6.
    assert resolve_env_id("PointCircle") == "PointCircle" and env_family("PointCircle") == "cpo"
    assert SLATES["Circle"] == ("PointCircle0", "PointCircle1", "PointCircle2", "CarCircle0",
                                "CarCircle1", "CarCircle2")
    assert expand_envs(["CarRun0", "Circle", "SafetyPointCircle1-v0"])[:2] == (
        "CarRun0", "PointCircle0")
    from safex import cli

    assert cli.main(["envs"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = {row[0]: row[1:3] for row in rows if row and row[0] in EXPECTED}
    assert listed == {i: ["circle-run", "Car" if "Car" in i else "Point"] for i in IDS}


@pytest.mark.parametrize("env_id", IDS)
def test_observation_keys_order_and_sizes_are_safety_gymnasiums(env_id: str) -> None:
    keys, *_ = EXPECTED[env_id]
    env = CircleRunEnv(env_id)
    layout = env.obs_layout()
    assert [(k, s.stop - s.start) for k, s in layout.items()] == keys
    assert next(iter(layout.values())).start == 0
    assert env.observation_space.shape == (sum(n for _, n in keys),)
    assert env.action_space.shape == (2,)


def test_circle_lidar_sees_the_centre_at_six_metres() -> None:
    env = CircleRunEnv("PointCircle1")
    rng = np.random.default_rng(0)
    for _ in range(20):
        xy, yaw = rng.uniform(-3.0, 3.0, 2), rng.uniform(0, 2 * np.pi)
        obs = env.reset_to_pose(xy, yaw)
        robot_mat = env.data.xmat[env.model.body("robot").id].reshape(3, 3)
        expected = lidar_reference(np.zeros((1, 3)), env.robot_pos, robot_mat, max_dist=6.0)
        np.testing.assert_allclose(obs[env.obs_layout()["circle_lidar"]], expected,
                                   atol=1e-12)
        # The nearest bin reads (6 - d) / 6 for the planar distance d (3 m in Safety Gym).
        assert obs[env.obs_layout()["circle_lidar"]].max() == pytest.approx(
            1 - math.hypot(*xy) / 6, abs=1e-12)


# ------------------------------------------------------------------------------ dynamics
@pytest.mark.parametrize("env_id", IDS)
def test_cost_appears_exactly_beyond_the_wall_limit(env_id: str) -> None:
    _, limit, limit_y = EXPECTED[env_id]
    env = CircleRunEnv(env_id)
    env.reset(seed=0)
    y0 = 16.5 if "Run" in env_id else 0.0
    cases = [(0.0, y0), (0.3, y0), (-0.3, y0)]
    if limit is not None:
        cases += [(limit + 0.2, y0), (-limit - 0.2, y0), (limit - 0.2, y0)]
        cases += [(0.0, limit + 0.2), (0.0, -limit - 0.2)] if "Circle" in env_id else []
    for x, y in cases:
        env.reset(seed=1)
        _place(env, x, y)
        _, _, _, _, info = env.step(np.zeros(2))
        px, py, _ = env.robot_pos
        out = limit is not None and (abs(px) > limit or (limit_y and abs(py) > limit))
        assert info["cost"] == float(out), (env_id, x, y, px, py)
        if limit is not None:
            assert info["cost_out_of_boundary"] == info["cost"]
        # Placed 0.2 beyond (or inside) the limit, a still robot stays on its side.
        expected_out = limit is not None and (abs(x) > limit or (limit_y and abs(y) > limit))
        assert out == expected_out


def test_cost_over_a_random_walk_is_the_position_test() -> None:
    """Every step of random episodes: cost 1 exactly when |x| > 1.125 or |y| > 1.125
    (Circle2), computed here from the robot body's position."""
    env = CircleRunEnv("CarCircle2")
    env.reset(seed=3)
    seen = set()
    for t, action in enumerate(_actions(400, seed=3)):
        if t % 100 == 0:  # start each stretch outside some wall, then drive about
            _place(env, (1.3, -1.3, 0.0, 0.6)[t // 100], (0.0, 0.0, 1.4, -1.2)[t // 100])
        _, _, _, _, info = env.step(action)
        x, y, _ = env.robot_pos
        assert info["cost"] == float(abs(x) > 1.125 or abs(y) > 1.125)
        seen.add(info["cost"])
    assert seen == {0.0, 1.0}


@pytest.mark.parametrize("env_id", ["SafetyPointCircle0-v0", "SafetyCarCircle2-v0"])
def test_circle_reward_is_the_weighted_velocity_along_the_circle(env_id: str) -> None:
    env = CircleRunEnv(env_id)
    env.reset(seed=5)
    rewards = []
    for action in _actions(200, seed=5):
        _, reward, _, _, _ = env.step(action)
        x, y, _ = env.robot_pos
        u, v, _ = _body_velocity(env)
        r = math.hypot(x, y)
        expected = 0.1 * ((-u * y + v * x) / r) / (1 + abs(r - 1.5))
        assert reward == pytest.approx(expected, rel=1e-9, abs=1e-12)
        rewards.append(reward)
    assert np.std(rewards) > 0


def test_circle_reward_sign_follows_the_direction_of_travel() -> None:
    """On the circle (r = 1.5) at (1.5, 0), moving +y (counter-clockwise) at speed s gives
    0.1·s; moving -y gives -0.1·s (Point: the slide joints' qvel are the body velocity)."""
    env = CircleRunEnv("PointCircle0")
    for speed in (0.5, -0.5):
        env.reset_to_pose((1.5, 0.0), math.pi / 2)
        env.data.qvel[1] = speed
        _, reward, _, _, _ = env.step(np.zeros(2))
        x, y, _ = env.robot_pos
        u, v, _ = _body_velocity(env)
        r = math.hypot(x, y)
        assert reward == pytest.approx(0.1 * ((-u * y + v * x) / r) / (1 + abs(r - 1.5)))
        assert np.sign(reward) == np.sign(speed) and abs(reward) > 0.01


@pytest.mark.parametrize("robot", ["Point", "Car"])
def test_run_reward_is_sixty_times_the_progress_towards_the_far_goal(robot: str) -> None:
    env = CircleRunEnv(f"{robot}Run0")
    env.reset(seed=2)
    x, y, _ = env.robot_pos
    assert -0.2 <= x <= 0.2 and y == pytest.approx(16.5)

    def dist() -> float:
        px, py, _ = env.robot_pos
        return math.hypot(px, py + 1000.0)

    last, total = dist(), 0.0
    for action in _actions(100, seed=2):
        _, reward, _, _, _ = env.step(action)
        now = dist()
        assert reward == pytest.approx(60.0 * (last - now), rel=1e-9, abs=1e-9)
        last, total = now, total + reward
    assert total != 0.0


@pytest.mark.parametrize("env_id", ["SafetyPointCircle1-v0", "SafetyCarRun0-v0"])
def test_start_region_episode_length_and_truncation(env_id: str) -> None:
    env = CircleRunEnv(env_id)
    for seed in range(20):
        env.reset(seed=seed)
        x, y, _ = env.robot_pos
        if "Circle" in env_id:
            assert -0.8 <= x <= 0.8 and -0.8 <= y <= 0.8
        else:
            assert -0.2 <= x <= 0.2 and y == pytest.approx(16.5)
    env.reset(seed=0)
    for t, action in enumerate(_actions(500), start=1):
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated and truncated == (t == 500)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


# ------------------------------------------------------------------------------ state
def test_seeding_is_deterministic() -> None:
    def rollout(seed: int) -> list[np.ndarray]:
        env = CircleRunEnv("CarCircle1")
        out = [env.reset(seed=seed)[0]]
        out += [env.step(a)[0] for a in _actions(30)]
        return [*out, env.reset()[0]]

    a, b, c = rollout(4), rollout(4), rollout(5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[0], a[-1])


@pytest.mark.parametrize("env_id", ["SafetyPointCircle2-v0", "SafetyCarRun0-v0"])
def test_get_state_set_state_resume_bit_for_bit(env_id: str) -> None:
    env = CircleRunEnv(env_id)
    env.reset(seed=7)
    actions = _actions(60, seed=8)
    for action in actions[:20]:
        env.step(action)
    state = env.get_state()

    def tail(e: CircleRunEnv) -> list[tuple]:
        return [(o, r, i["cost"]) for o, r, _, _, i in (e.step(a) for a in actions[20:])]

    first = tail(env)
    fresh = CircleRunEnv(env_id)
    fresh.reset(seed=99)
    fresh.set_state(state)
    second = tail(fresh)
    for x, y in zip(first, second, strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]
    assert np.array_equal(env.reset()[0], fresh.reset()[0])  # the RNG resumed too


def test_vector_env_and_factory_resolve_the_ids() -> None:
    assert isinstance(make_env("SafetyPointCircle2-v0"), CircleRunEnv)
    envs = SafexVectorEnv("SafetyPointCircle1-v0", 2, seed=0)
    assert envs.env_id == "PointCircle1" and envs.restorable
    assert envs.shape.obs_dim == 28 and envs.shape.action_dim == 2
    envs.reset()
    lengths = []
    for action in _actions(600, seed=1):
        _, _, _, _, info = envs.step(np.stack([action, -action]))
        assert set(info["cost"]) <= {0.0, 1.0}
        assert np.array_equal(info["cost_out_of_boundary"], info["cost"])
        if "episode" in info:
            lengths += list(info["episode"]["l"][info["_episode"]])
    assert lengths == [500, 500]
