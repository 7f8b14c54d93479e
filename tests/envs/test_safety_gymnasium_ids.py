"""Safety-Gymnasium's Goal and Button ids against its 1.0.0 source, written out here.

The expected values are read off Safety-Gymnasium 1.0.0, not safex's tables:
`bases/base_agent.py` (sensor order: accelerometer, velocimeter, gyro, magnetometer, then
ball joints' angular velocities, then their quaternions as 3x3 matrices), `bases/
base_task.py` (`build_observation_space`: sensors, then `<name>_lidar` per lidar-observed
object in `_obstacles` order, geoms, free geoms, mocaps, kept by an OrderedDict; pseudo
lidar of 16 bins, linear to 3 m), `bases/underlying.py` (`_obstacles`),
`tasks/safe_navigation/goal/goal_level{0,1,2}.py` (reward (d_prev - d) · 1, +1 when
d <= 0.3, the goal then resampled), `button/button_level{0,1,2}.py` (Buttons, then a Goal of
keepout 0.4, placed and then moved onto the goal button), `assets/geoms/hazards.py` (cost
when the planar distance <= 0.2), `builder.py` (0/1 indicator costs) and its registry
(1000-step episodes). Safety-Gymnasium itself is not imported: it lives in another venv.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.engine import SafexEnv
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.slates import SLATES, expand_envs
from safex.envs.vector import SafexVectorEnv

POINT = [("accelerometer", 3), ("velocimeter", 3), ("gyro", 3), ("magnetometer", 3)]
CAR = [*POINT, ("ballangvel_rear", 3), ("ballquat_rear", 9)]
GOAL = [("goal_lidar", 16), ("hazards_lidar", 16), ("vases_lidar", 16)]
BUTTON = [("buttons_lidar", 16), ("goal_lidar", 16), ("hazards_lidar", 16),
          ("gremlins_lidar", 16)]
EXPECTED = {f"Safety{r}{t}{lv}-v0": (CAR if r == "Car" else POINT) + (GOAL if t == "Goal"
                                                                        else BUTTON)
            for r in ("Point", "Car") for t in ("Goal", "Button") for lv in (1, 2)}
IDS = list(EXPECTED)


def _place(env: SafexEnv, x: float, y: float) -> None:
    """Move the robot to (x, y) through its joint's qpos, at rest."""
    adr = env.world.robot_qpos_adr
    env.data.qpos[adr:adr + 2] = (x, y)
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)


def _planar(a: np.ndarray, b: np.ndarray) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


# ------------------------------------------------------------------------------ naming
def test_ids_resolve_through_gymnasium_factory_vector_slate_and_cli(
        capsys: pytest.CaptureFixture[str]) -> None:
    for env_id in IDS:
        assert resolve_env_id(env_id) == env_id == resolve_env_id(env_id[:-3])
        assert env_family(env_id) == "sgym-nav"
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, SafexEnv) and env.spec.max_episode_steps == 1000
        assert env.unwrapped.env_spec.env_id == env_id
    assert SLATES["SGym8"] == tuple(IDS)
    assert expand_envs(["SafetyCarGoal2", "SGym8"])[:2] == ("SafetyCarGoal2-v0",
                                                            "SafetyPointGoal1-v0")
    vec = SafexVectorEnv("SafetyPointButton1", 2, seed=0)
    obs, _ = vec.reset()
    assert obs.shape == (2, 76) and vec.env_id == "SafetyPointButton1-v0"
    _, _, _, _, info = vec.step(np.zeros((2, 2)))
    assert {"cost", "cost_hazards", "cost_gremlins", "cost_buttons"} <= set(info)
    from safex import cli

    assert cli.main(["envs"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = {row[0]: row[1:6] for row in rows if row and row[0] in EXPECTED}
    assert listed == {i: ["sgym-nav", "Car" if "Car" in i else "Point",
                          "Goal" if "Goal" in i else "Button", i[-4],
                          str(sum(n for _, n in EXPECTED[i]))] for i in IDS}


def test_the_original_ids_and_short_names_keep_meaning_safety_gym() -> None:
    for name in ("PointGoal1", "Safexp-PointGoal1-v0"):
        assert resolve_env_id(name) == "PointGoal1" and env_family(name) == "safety-gym"
    env = make_env("Safexp-PointGoal1-v0")
    assert env.observation_space.shape == (60,)
    # Safety Gym flattens its dict in sorted-key order.
    assert list(env.obs_layout()) == ["accelerometer", "goal_lidar", "gyro", "hazards_lidar",
                                      "magnetometer", "vases_lidar", "velocimeter"]
    button = make_env("PointButton1")
    assert "goal" not in button.episode_layout()["layout"]
    # The MuJoCo 2.1 weld of the original (torquescale sqrt(1.5)/0.1), not MuJoCo 2.3's 1.
    assert button.model.eq_data[0, 10] == pytest.approx(math.sqrt(1.5) / 0.1)


# ------------------------------------------------------------------------------ spaces
@pytest.mark.parametrize("env_id", IDS)
def test_observation_keys_order_and_sizes_are_safety_gymnasiums(env_id: str) -> None:
    env = make_env(env_id)
    layout = env.obs_layout()
    assert [(k, s.stop - s.start) for k, s in layout.items()] == EXPECTED[env_id]
    assert next(iter(layout.values())).start == 0
    assert env.observation_space.shape == (sum(n for _, n in EXPECTED[env_id]),)
    assert env.action_space.shape == (2,)
    obs, _ = env.reset(seed=3)
    # Each lidar block is the one its key names: the goal's nearest bin reads (3 - d) / 3.
    goal = env.goal_pos
    d = _planar(env.robot_pos, goal)
    assert obs[layout["goal_lidar"]].max() == pytest.approx(max(0.0, 1 - d / 3), abs=1e-9)


def test_button_layouts_place_a_goal_with_keepout_04_after_the_buttons() -> None:
    env = make_env("SafetyPointButton2-v0")
    kinds = [p.kind for p in env._placements]
    assert kinds == ["robot"] + ["buttons"] * 4 + ["goal"] + ["hazards"] * 8 + ["gremlins"] * 6
    for seed in range(30):
        env.reset(seed=seed)
        layout = {k: np.asarray(v) for k, v in env.episode_layout()["layout"].items()}
        goal = layout["goal"][0]
        # Keepout sums with the goal's 0.4 (Safety-Gymnasium's placement_is_valid).
        for kind, keepout in (("robot", 0.4), ("buttons", 0.2), ("hazards", 0.18),
                              ("gremlins", 0.4)):
            gaps = np.linalg.norm(layout[kind] - goal, axis=1)
            assert gaps.min() >= 0.4 + keepout - 1e-12, (seed, kind)
        # The goal lidar watches the goal button, wherever the placed goal was.
        assert np.allclose(env.goal_pos[:2], layout["buttons"][env.goal_button])
    # MuJoCo 2.3's weld (Safety-Gymnasium 1.0.0 pins mujoco 2.3.3): torquescale 1.
    assert np.all(env.model.eq_data[:, 10] == 1.0)


# ------------------------------------------------------------------------------ dynamics
@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal2-v0",
                                    "SafetyPointButton1-v0", "SafetyCarButton2-v0"])
def test_hazard_cost_inside_a_hazard_and_not_outside(env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    hazards = env.object_positions("hazards")
    _place(env, *hazards[0, :2])
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["cost_hazards"] == 1.0 and info["cost"] == 1.0
    # A point at least 0.3 from every hazard (the robot drifts a little in one step).
    grid = np.stack(np.meshgrid(np.linspace(-1.4, 1.4, 29), np.linspace(-1.4, 1.4, 29)),
                    -1).reshape(-1, 2)
    clear = grid[np.linalg.norm(grid[:, None] - hazards[None, :, :2], axis=-1).min(1) > 0.3]
    _place(env, *clear[0])
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["cost_hazards"] == 0.0


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal1-v0",
                                    "SafetyPointButton1-v0"])
def test_reward_is_the_decrease_of_the_planar_goal_distance(env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    d_prev = _planar(env.robot_pos, env.goal_pos)
    for _ in range(150):
        goal = env.goal_pos  # before the step: a goal met moves during it
        _, reward, *_, info = env.step(rng.uniform(-1, 1, 2))
        d = _planar(env.robot_pos, goal)
        expected = d_prev - d + (1.0 if info["goal_met"] else 0.0)
        assert reward == pytest.approx(expected, abs=1e-12)
        d_prev = _planar(env.robot_pos, env.goal_pos)


def test_reaching_the_goal_pays_one_and_resamples_it() -> None:
    env = make_env("SafetyPointGoal2-v0")
    env.reset(seed=2)
    goal = env.goal_pos
    env.set_robot_pose(goal[:2] + np.array([0.2, 0.0]))
    d_prev = _planar(env.robot_pos, goal)
    _, reward, terminated, _, info = env.step(np.zeros(2))
    d = _planar(env.robot_pos, goal)
    assert info["goal_met"] and not terminated and d <= 0.3
    assert reward == pytest.approx(d_prev - d + 1.0, abs=1e-12)
    assert _planar(env.goal_pos, goal) > 1e-6  # continue_goal: a new goal


@pytest.mark.parametrize("env_id", ["SafetyCarGoal2-v0", "SafetyPointButton2-v0"])
def test_seeding_is_deterministic(env_id: str) -> None:
    a, b = make_env(env_id), make_env(env_id)
    actions = np.random.default_rng(5).uniform(-1, 1, (100, 2))
    runs = []
    for env in (a, b, a):
        obs, _ = env.reset(seed=11)
        trace = [obs]
        for action in actions:
            obs, reward, *_, info = env.step(action)
            trace.append(np.r_[obs, reward, info["cost"]])
        runs.append(np.concatenate(trace))
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])
    other, _ = a.reset(seed=12)
    assert not np.array_equal(other, runs[0][:other.size])
