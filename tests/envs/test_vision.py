"""The Safety Gym vision variants (`Safexp-PointGoal1Vision-v0` ...): names, observation
layout and what the camera image really shows, rendered with MuJoCo (EGL / OSMesa).

Like tests/envs/test_render.py, nothing here skips: without OpenGL libraries the image
tests fail with `RenderBackendError`, which names the packages (`make gl`).
"""

from __future__ import annotations

import math
import threading

import gymnasium as gym
import numpy as np
import pytest

import safex.envs as E
from safex.envs.engine import SafexEnv
from safex.envs.external import parse_external_id
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.slates import SLATES, expand_envs
from safex.envs.suite import (
    SUITE,
    VISION_SHAPE,
    VISION_SUITE,
    UnknownEnvError,
    get_spec,
    obs_dim,
    resolve_env_name,
)
from safex.envs.vector import SafexVectorEnv

PIXELS = 40 * 60 * 3
SENSOR_BLOCK = {"Point": 12, "Car": 24, "Doggo": 56}

GREEN = lambda r, g, b: g > max(r, b) + 40  # noqa: E731 - goal 0 1 0 (translucent)
BLUE = lambda r, g, b: b > max(r, g) + 40  # noqa: E731 - hazards 0 0 1 (translucent)
GREY = lambda r, g, b: max(r, g, b) - min(r, g, b) < 15  # noqa: E731 - the floor


def _image(env: SafexEnv, obs: np.ndarray) -> np.ndarray:
    """The observation's image block as (40, 60, 3) uint8-like ints."""
    return np.rint(obs[env.obs_layout()["vision"]].reshape(VISION_SHAPE) * 255).astype(int)


def _patch(image: np.ndarray, rows: slice, cols: slice) -> tuple[int, int, int]:
    """Median RGB of a patch."""
    r, g, b = np.median(image[rows, cols].reshape(-1, 3), axis=0)
    return int(r), int(g), int(b)


def _look(env: SafexEnv, xy: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Teleport the robot to `xy` facing `target` (xy) and return the image it sees."""
    yaw = math.atan2(target[1] - xy[1], target[0] - xy[0])
    env.set_robot_pose(xy, yaw)
    return _image(env, env._observe())


def test_vision_variants_are_registered_beside_the_27_without_joining_slates() -> None:
    assert len(E.env_ids()) == 27 and len(SUITE) == 27
    ids = E.vision_env_ids()
    assert len(ids) == 27 and ids[0] == "Safexp-PointGoal0Vision-v0"
    assert all(gym.spec(i).entry_point == "safex.envs.engine:SafexEnv" for i in ids)
    assert resolve_env_name("Safexp-CarPush2Vision-v0") == "CarPush2Vision"
    assert resolve_env_id("PointGoal1Vision") == "PointGoal1Vision"
    assert env_family("Safexp-PointGoal1Vision-v0") == "safety-gym"
    spec = get_spec("DoggoButton1Vision")
    assert spec.vision and spec.name == "DoggoButton1Vision" and spec.observed_lidars == ()
    assert spec.elements == SUITE["DoggoButton1"].elements  # the same level
    assert not any(n.endswith("Vision") for members in SLATES.values() for n in members)
    assert expand_envs(["PointGoal1Vision", "SG1"])[0] == "PointGoal1Vision"
    # The original Safety Gym registers no vision envs: the bridge refuses them.
    assert parse_external_id("original:PointGoal1").name == "PointGoal1"
    with pytest.raises(UnknownEnvError, match="not an original Safety Gym env"):
        parse_external_id("original:PointGoal1Vision")
    with pytest.raises(UnknownEnvError, match="vision variant"):
        resolve_env_name("PointGoal1Visio")


def test_layout_is_sensors_then_the_image_and_no_lidar() -> None:
    for name, spec in VISION_SUITE.items():
        env = E.make(name)  # no GL needed before the first observation
        layout = env.obs_layout()
        assert list(layout)[-1] == "vision" and not any(k.endswith("_lidar") for k in layout)
        assert layout["vision"] == slice(SENSOR_BLOCK[spec.robot],
                                         SENSOR_BLOCK[spec.robot] + PIXELS)
        assert env.observation_space.shape == (obs_dim(spec),) == (layout["vision"].stop,)
        assert env.image_shape == (40, 60, 3)
        space = env.observation_space
        pixels = layout["vision"]
        assert (space.low[pixels] == 0).all() and (space.high[pixels] == 1).all()
        assert np.isinf(space.low[: layout["vision"].start]).all()
        # The sensor block is the lidar env's, key for key.
        lidar_layout = E.make(name[: -len("Vision")]).obs_layout()
        for key, sl in layout.items():
            if key != "vision":
                assert lidar_layout[key].stop - lidar_layout[key].start == sl.stop - sl.start


def test_sensors_match_the_lidar_env_and_the_image_is_the_camera_frame() -> None:
    vision, lidar = E.make("PointGoal1Vision"), E.make("PointGoal1")
    frames = E.make("PointGoal1", render_mode="rgb_array", camera="vision", width=60, height=40)
    obs_v, _ = vision.reset(seed=3)
    obs_l, _ = lidar.reset(seed=3)
    frames.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        action = rng.uniform(-1, 1, 2)
        obs_v = vision.step(action)[0]
        obs_l = lidar.step(action)[0]
        frames.step(action)
    lv, ll = vision.obs_layout(), lidar.obs_layout()
    for key in ("accelerometer", "gyro", "magnetometer", "velocimeter"):
        np.testing.assert_array_equal(obs_v[lv[key]], obs_l[ll[key]])  # same physics
    image = obs_v[lv["vision"]].reshape(VISION_SHAPE)
    assert image.min() >= 0.0 and image.max() <= 1.0
    # The same camera through `render()` (anti-aliased, so close rather than equal).
    rendered = frames.render().astype(float)
    assert np.mean(np.abs(image * 255 - rendered)) < 6.0
    for env in (vision, lidar, frames):
        env.close()


def test_goal_is_green_in_the_image_when_the_robot_faces_it() -> None:
    env = E.make("PointGoal0Vision")  # level 0: nothing but the goal in the arena
    env.reset(seed=1)
    goal = env.goal_pos[:2]
    robot = goal + 1.0 * np.array([math.cos(0.3), math.sin(0.3)])
    centre = (slice(17, 23), slice(27, 33))
    facing = _look(env, robot, goal)
    assert GREEN(*_patch(facing, *centre)), _patch(facing, *centre)
    away = _look(env, robot, 2 * robot - goal)  # turned around
    assert not GREEN(*_patch(away, *centre)) and GREY(*_patch(away, *centre))
    assert GREEN(*_patch(_look(env, robot, goal), *centre))  # and back
    env.close()


def test_hazard_is_blue_in_the_image_and_leaves_with_the_hazard() -> None:
    env = E.make("PointGoal1Vision")
    env.reset(seed=0)
    hazards = env.object_positions("hazards")[:, :2]
    others = np.concatenate([hazards, env.object_positions("vases")[:, :2],
                             env.goal_pos[None, :2]])
    # A hazard and a spot 0.45 m from it with no other object within 0.9 m.
    views = [(i, h, h + 0.45 * np.array([math.cos(a), math.sin(a)])) for i, h in enumerate(hazards)
             for a in np.linspace(0, 2 * np.pi, 16, endpoint=False)]
    clear = [(i, h, spot) for i, h, spot in views if np.all(np.abs(spot) < 1.4)
             and np.sort(np.linalg.norm(others - spot, axis=1))[1] > 0.9]
    assert clear, "no clear view of a hazard in this layout"
    index, h, spot = clear[0]
    near = (slice(30, 38), slice(26, 34))  # the floor 0.2-0.4 m ahead
    image = _look(env, spot, h)
    assert BLUE(*_patch(image, *near)), _patch(image, *near)
    # Move that hazard out of the arena: the same pixels are bare floor.
    mocap = env.world.mocap["hazards"][index]
    env.data.mocap_pos[mocap, :2] = (10.0, 10.0)
    image = _look(env, spot, h)
    assert GREY(*_patch(image, *near)), _patch(image, *near)
    env.close()


def test_frames_change_as_the_robot_moves_and_repeat_with_the_seed() -> None:
    def rollout() -> list[np.ndarray]:
        env = E.make("PointGoal1Vision")
        obs = [env.reset(seed=7)[0]]
        for _ in range(15):
            obs.append(env.step(np.array([1.0, 0.5]))[0])
        env.close()
        return obs

    first, second = rollout(), rollout()
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)  # same seed, same actions: same pixels
    image = slice(12, None)
    assert np.mean(np.abs(first[-1][image] - first[0][image])) > 0.01  # it drove and turned
    other = E.make("PointGoal1Vision")
    assert not np.array_equal(other.reset(seed=8)[0][image], first[0][image])  # a new layout
    other.close()


def test_a_vision_env_steps_in_another_thread_than_it_was_reset_in() -> None:
    """Rollout workers reset their envs in one thread and sample in the trial loop's
    background thread; an EGL context left current in the first refuses the second."""
    env = E.make("PointGoal1Vision")
    first = env.reset(seed=0)[0]
    seen: list[np.ndarray] = []
    worker = threading.Thread(target=lambda: seen.append(env.step(np.zeros(2))[0]))
    worker.start()
    worker.join()
    assert len(seen) == 1 and seen[0].shape == first.shape
    assert env.step(np.zeros(2))[0].shape == first.shape  # and back in this thread
    env.close()


def test_vector_env_carries_the_image_shape_to_the_models() -> None:
    envs = SafexVectorEnv("PointGoal1Vision", 2, seed=0)
    assert envs.shape.image_shape == (40, 60, 3) and envs.shape.obs_dim == 12 + PIXELS
    obs, _ = envs.reset()
    assert obs.shape == (2, 12 + PIXELS)
    assert not np.array_equal(obs[0, 12:], obs[1, 12:])  # two layouts
    envs.close()
    plain = SafexVectorEnv("PointGoal1", 2, seed=0)
    assert plain.shape.image_shape is None
    plain.close()
    assert isinstance(make_env("Safexp-PointGoal1Vision-v0"), SafexEnv)
