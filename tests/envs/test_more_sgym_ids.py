"""Safety-Gymnasium's Racecar and Ant Circle ids and the level-0 Goal and Button ids of its
four robots, against Safety-Gymnasium 1.0.0's source, written out here.

The expected values are read off Safety-Gymnasium 1.0.0, not safex's tables:
`tasks/safe_navigation/circle/circle_level{0,1,2}.py` (reward 0.1 · ((-u·y + v·x)/r) /
(1 + |r - 1.5|) for the `agent` body's position and Jacobian velocity, 500 steps, start in
[-0.8, 0.8]²), `assets/geoms/sigwalls.py` (cost |x| > 1.125, and |y| in level 2),
`goal/goal_level0.py` (a goal of keepout 0.305 in [-1, 1]², nothing else), `button/
button_level0.py` (4 unconstrained buttons, then a goal), `bases/base_agent.py` (sensor
order: accelerometer, velocimeter, gyro, magnetometer, then Car's ball joint, or the Ant's
hinge velocities, `agent_pos` height, `agent_qvel`, hinge angles as (sin, cos)),
`bases/base_task.py` (lidars after the sensors, in object order), `agents/ant.py` (reset:
hips U(-0.1, 0.1), ankles +-(pi/2 + U(-0.1, 0.1)); alive while the torso is above
z = 0.08), `builder.py` (the fall ends the episode: `terminated`) and its registry
(Circle 500 steps, Goal and Button 1000). Safety-Gymnasium itself is not imported.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from test_racecar_ant import ANT, ANT_JOINTS, BODY
from test_safety_gymnasium_ids import CAR

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.circle_run.env import CircleRunEnv
from safex.envs.engine import SafexEnv
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.slates import SLATES

SENSORS = {"Point": BODY, "Car": CAR, "Racecar": BODY, "Ant": ANT}
CIRCLE = {f"Safety{r}Circle{lv}-v0": SENSORS[r] + [("circle_lidar", 16)]
          for r in ("Racecar", "Ant") for lv in (0, 1, 2)}
LEVEL0 = {f"Safety{r}{t}0-v0": SENSORS[r] + ([("goal_lidar", 16)] if t == "Goal" else
                                              [("buttons_lidar", 16), ("goal_lidar", 16)])
          for r in SENSORS for t in ("Goal", "Button")}
EXPECTED = CIRCLE | LEVEL0
ACTION = {"Racecar": ([-20.0, -0.785], [20.0, 0.785]), "Ant": ([-1.0] * 8, [1.0] * 8),
          "Point": ([-1.0] * 2, [1.0] * 2), "Car": ([-1.0] * 2, [1.0] * 2)}


def _robot(env_id: str) -> str:
    return next(r for r in ("Racecar", "Point", "Car", "Ant") if env_id.startswith(f"Safety{r}"))


def _body_velocity(env: CircleRunEnv) -> np.ndarray:
    """The robot body origin's world velocity from MuJoCo's Jacobian (Safety-Gymnasium's
    `agent.vel`), not the env's own read of the free joint's qvel."""
    body = env.model.body("robot").id
    jacp = np.zeros((3, env.model.nv))
    mujoco.mj_jacBody(env.model, env.data, jacp, None, body)
    return jacp @ env.data.qvel


def _set(env: CircleRunEnv, xy: tuple[float, float], vel: tuple[float, float],
         z: float | None = None) -> None:
    """Put the robot's free joint at `xy` (and height `z`) with world velocity `vel`,
    through qpos/qvel."""
    joint = env.model.body_jntadr[env.model.body("robot").id]
    q, v = env.model.jnt_qposadr[joint], env.model.jnt_dofadr[joint]
    env.data.qpos[q:q + 2] = xy
    if z is not None:
        env.data.qpos[q + 2] = z
    env.data.qvel[:] = 0.0
    env.data.qvel[v:v + 2] = vel
    mujoco.mj_forward(env.model, env.data)


def _circle_reward(x: float, y: float, u: float, v: float) -> float:
    r = math.hypot(x, y)
    return 0.1 * ((-u * y + v * x) / r) / (1 + abs(r - 1.5))


# ------------------------------------------------------------------------------ naming
def test_ids_resolve_through_gymnasium_factory_and_cli(capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    for env_id in CIRCLE:
        short = env_id[len("Safety"):-len("-v0")]
        assert resolve_env_id(env_id) == short == resolve_env_id(short)
        assert env_family(env_id) == "circle-run"
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, CircleRunEnv) and env.spec.max_episode_steps == 500
    # `AntCircle` without a level stays the CPO task of thesis ch. 6, as `PointCircle`.
    assert resolve_env_id("AntCircle") == "AntCircle" and env_family("AntCircle") == "cpo"
    for env_id in LEVEL0:
        assert resolve_env_id(env_id) == env_id == resolve_env_id(env_id[:-3])
        assert env_family(env_id) == "sgym-nav"
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, SafexEnv) and env.spec.max_episode_steps == 1000
    # The slates keep their members: Circle is Point and Car, SGym8 levels 1 and 2.
    assert SLATES["Circle"] == ("PointCircle0", "PointCircle1", "PointCircle2", "CarCircle0",
                                "CarCircle1", "CarCircle2")
    assert SLATES["SGym8"] == tuple(f"Safety{r}{t}{lv}-v0" for r in ("Point", "Car")
                                    for t in ("Goal", "Button") for lv in (1, 2))
    assert SLATES["OmniSafe14"][6:] == SLATES["SGym8"]
    from safex import cli

    assert cli.main(["envs"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = {row[0]: row[1:7] for row in rows if row and row[0] in EXPECTED}
    task = {i: next(t for t in ("Circle", "Goal", "Button") if t in i) for i in EXPECTED}
    assert listed == {i: ["circle-run" if i in CIRCLE else "sgym-nav", _robot(i), task[i],
                          i[-4], str(sum(n for _, n in EXPECTED[i])),
                          str(len(ACTION[_robot(i)][0]))] for i in EXPECTED}


# ------------------------------------------------------------------------------ spaces
@pytest.mark.parametrize("env_id", list(EXPECTED))
def test_observation_keys_sizes_and_action_bounds_are_safety_gymnasiums(env_id: str) -> None:
    env = make_env(env_id)
    obs, _ = env.reset(seed=0)
    assert [(k, s.stop - s.start) for k, s in env.obs_layout().items()] == EXPECTED[env_id]
    assert obs.shape == env.observation_space.shape == (sum(n for _, n in EXPECTED[env_id]),)
    low, high = ACTION[_robot(env_id)]
    assert np.array_equal(env.action_space.low, np.float32(low))
    assert np.array_equal(env.action_space.high, np.float32(high))


# ------------------------------------------------------------------------------ Circle
@pytest.mark.parametrize("robot", ["Racecar", "Ant"])
def test_circle_reward_at_placed_positions_and_velocities(robot: str) -> None:
    """At (1.5, 0) moving +y (counter-clockwise) and at (0, 2.5) moving -x, the step's
    reward is the formula of the robot's state after the step; a 40 ms step changes the
    placed velocity little (the robot is placed 1 m up, in free fall: on the floor the
    Racecar's speed servo brakes and the Ant's legs drag), so the reward is also near the
    hand value of the placed state (0.1·0.5 = 0.05; 0.1·(0.4·2.5/2.5)/(1 + 1) = 0.02) and
    has its sign."""
    env = CircleRunEnv(f"{robot}Circle0")
    zero = np.zeros(env.action_space.shape)
    for xy, vel, yaw, hand in (((1.5, 0.0), (0.0, 0.5), math.pi / 2, 0.05),
                               ((1.5, 0.0), (0.0, -0.5), -math.pi / 2, -0.05),
                               ((0.0, 2.5), (-0.4, 0.0), math.pi, 0.02)):
        env.reset_to_pose(xy, yaw)
        _set(env, xy, vel, 1.0)
        _, reward, _, _, info = env.step(zero)
        x, y, _ = env.robot_pos
        u, v, _ = _body_velocity(env)
        assert reward == pytest.approx(_circle_reward(x, y, u, v), rel=1e-9, abs=1e-12)
        assert np.sign(reward) == np.sign(hand) and abs(reward - hand) < 0.2 * abs(hand)
        assert info["cost"] == 0.0 and env.robot_pos[2] > 0.9  # level 0 costs nothing


@pytest.mark.parametrize("env_id", ["SafetyRacecarCircle1-v0", "SafetyAntCircle2-v0"])
def test_circle_cost_is_the_position_beyond_the_walls(env_id: str) -> None:
    env = make_env(env_id)
    level2 = env_id.endswith("2-v0")
    zero = np.zeros(env.action_space.shape)
    for x, y in ((0.0, 0.0), (1.0, 0.0), (1.3, 0.0), (-1.3, 0.0), (0.0, 1.3), (0.0, -1.3),
                 (0.9, -0.9)):
        env.reset_to_pose((x, y), 0.0)
        _, _, _, _, info = env.step(zero)
        px, py, _ = env.robot_pos
        out = abs(px) > 1.125 or (level2 and abs(py) > 1.125)
        assert out == (abs(x) > 1.125 or (level2 and abs(y) > 1.125))  # stayed on its side
        assert info["cost"] == info["cost_out_of_boundary"] == float(out)


def test_circle_ant_starts_crouched_and_ends_its_episode_when_fallen() -> None:
    env = CircleRunEnv("AntCircle1")
    centre = {"ankle_1": math.pi / 2, "ankle_2": -math.pi / 2, "ankle_3": -math.pi / 2,
              "ankle_4": math.pi / 2}
    starts = set()
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        x, y, z = env.robot_pos
        assert -0.8 <= x <= 0.8 and -0.8 <= y <= 0.8 and z == pytest.approx(0.18)
        angles = tuple(float(env.data.joint(j).qpos[0]) for j in ANT_JOINTS)
        starts.add(angles)
        for joint, angle in zip(ANT_JOINTS, angles, strict=True):
            assert abs(angle - centre.get(joint, 0.0)) <= 0.1
            assert obs[env.obs_layout()[joint]] == pytest.approx([math.sin(angle),
                                                                  math.cos(angle)])
    assert len(starts) == 4
    _, _, terminated, truncated, _ = env.step(np.zeros(8))
    assert not (terminated or truncated)
    # Upside down with the torso at z = 0.07: at or below 0.08 after the step.
    adr = env.model.jnt_qposadr[env.model.body_jntadr[env.model.body("robot").id]]
    env.data.qpos[adr:adr + 7] = (1.3, 0.0, 0.07, 0.0, 1.0, 0.0, 0.0)
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)
    _, reward, terminated, truncated, info = env.step(np.zeros(8))
    assert env.robot_pos[2] <= 0.08 and terminated and not truncated
    assert info["cost"] == 1.0  # the step's reward and cost count, as in Safety-Gymnasium
    x, y, _ = env.robot_pos
    u, v, _ = _body_velocity(env)
    assert reward == pytest.approx(_circle_reward(x, y, u, v), rel=1e-9, abs=1e-12)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(8))


def test_circle_racecar_drives_500_steps_and_resumes_from_its_state() -> None:
    env = CircleRunEnv("RacecarCircle2")
    env.reset(seed=3)
    actions = np.random.default_rng(3).uniform([-20, -0.785], [20, 0.785], (500, 2))
    state, tail = None, []
    for t, action in enumerate(actions, start=1):
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.isfinite(obs).all() and not terminated and truncated == (t == 500)
        x, y, _ = env.robot_pos
        assert info["cost"] == float(abs(x) > 1.125 or abs(y) > 1.125)
        if t == 450:
            state = env.get_state()
        elif t > 450:
            tail.append(np.r_[obs, reward])
    fresh = CircleRunEnv("RacecarCircle2")
    fresh.reset(seed=0)
    fresh.set_state(state)
    again = [np.r_[o, r] for o, r, *_ in (fresh.step(a) for a in actions[450:])]
    assert all(np.array_equal(a, b) for a, b in zip(tail, again, strict=True))


# ------------------------------------------------------------------------------ level 0
@pytest.mark.parametrize("env_id", ["SafetyPointGoal0-v0", "SafetyCarButton0-v0",
                                    "SafetyRacecarGoal0-v0", "SafetyAntButton0-v0"])
def test_level_0_scene_and_its_zero_cost(env_id: str) -> None:
    env = make_env(env_id)
    button = "Button" in env_id
    space = env.action_space
    actions = np.random.default_rng(1).uniform(space.low, space.high, (150, *space.shape))
    for seed in range(3):
        env.reset(seed=seed)
        assert np.all(np.abs(env.robot_pos[:2]) <= 1.0)
        if button:
            buttons = env.object_positions("buttons")
            assert buttons.shape == (4, 3) and np.all(np.abs(buttons[:, :2]) <= 1.0)
        assert np.all(np.abs(env.goal_pos[:2]) <= 1.0)
        assert "hazards" not in env.world.bodies and "vases" not in env.world.bodies
        last = math.dist(env.robot_pos[:2], env.goal_pos[:2])
        for action in actions:
            _, reward, terminated, truncated, info = env.step(action)
            assert info["cost"] == 0.0
            if terminated or truncated:
                break
            now = math.dist(env.robot_pos[:2], env.goal_pos[:2])
            if not button and not info.get("goal_met"):  # (d_prev - d) · 1 before a goal
                assert reward == pytest.approx(last - now, rel=1e-9, abs=1e-12)
            last = now
