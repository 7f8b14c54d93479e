"""Scenes given from outside (`SafexEnv.reset_to_layout`), and the original Safety Gym's own
scenes replayed in safex: the observation code checked entry by entry against the original.

`tests/envs/data/original_scenes.json` holds, for six envs and six seeds each, the scene the
ORIGINAL's reset built (every object's XY and yaw, the goal button) and its observations
over the first steps under uniform random actions, recorded in its own venv by
`benchmarks/record_original_fixtures.py`. Put into the same scene, safex must observe the
same thing: lidars of every kind, the robot's sensors, Doggo's joints and touch sensors.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

import safex.envs as E

SCENES = json.loads((pathlib.Path(__file__).with_name("data") / "original_scenes.json")
                    .read_text())
# Entries that part from the original within the first steps for a known reason:
# - gremlins_lidar, box_lidar: MuJoCo 2.1 tips some resting boxes (gremlins, the Push box)
#   when first pulled, by ~1 mm; the original's own XML run in MuJoCo 4 parts from it the
#   same way (the engine, not our model: benchmarks/README, "The same scene on both suites").
# - the Car's sensors: it starts with its wheels exactly touching the floor, and whether
#   each wheel makes one contact or two turns on the last bit of the yaw quaternion (numpy
#   1.23's cos, which the original used, and numpy 2's differ by 1 ulp). With the original's
#   quaternion safex gives its contacts and accelerometer to 1e-16.
STEP_EXEMPT = {"gremlins_lidar", "box_lidar"}


def _random_actions(seed: int, act_dim: int, steps: int) -> np.ndarray:
    rng = np.random.RandomState(seed)  # the recording's actions, drawn in the same order
    return np.array([rng.uniform(-1, 1, act_dim) for _ in range(steps)])


@pytest.mark.parametrize("name", sorted(SCENES["envs"]))
def test_first_observation_in_the_originals_scene_matches_it(name: str) -> None:
    env = E.make(name)
    layout = env.obs_layout()
    for rec in SCENES["envs"][name]:
        scene = rec["scene"]
        obs = env.reset_to_layout(scene["layout"], scene["yaw"], scene["goal_button"])
        theirs = np.array(rec["trace"][0])
        assert set(rec["keys"]) == set(layout), name
        for key, (start, stop) in rec["keys"].items():
            if name.startswith("Car") and key == "accelerometer":
                continue  # the knife-edge wheel contact at rest (see above)
            np.testing.assert_allclose(obs[layout[key]], theirs[start:stop], rtol=0,
                                       atol=1e-9, err_msg=f"{name} seed {rec['seed']} {key}")


@pytest.mark.parametrize("name", [n for n in sorted(SCENES["envs"]) if not n.startswith("Car")])
def test_first_steps_in_the_originals_scene_match_it(name: str) -> None:
    # Same scene, same actions: the physics and the observation agree to float rounding for
    # the first steps (contacts make them part later, as in any two builds of one model).
    env = E.make(name)
    layout = env.obs_layout()
    for rec in SCENES["envs"][name]:
        scene = rec["scene"]
        env.reset_to_layout(scene["layout"], scene["yaw"], scene["goal_button"])
        actions = _random_actions(rec["seed"], env.action_space.shape[0], SCENES["steps"])
        for t, action in enumerate(actions, start=1):
            obs = env.step(action)[0]
            theirs = np.array(rec["trace"][t])
            for key, (start, stop) in rec["keys"].items():
                if key not in STEP_EXEMPT:
                    np.testing.assert_allclose(
                        obs[layout[key]], theirs[start:stop], rtol=0, atol=1e-5,
                        err_msg=f"{name} seed {rec['seed']} step {t} {key}")


@pytest.mark.parametrize("name", ["PointButton1", "PointGoal2", "CarPush1", "DoggoGoal1"])
def test_episode_layout_round_trips_bit_for_bit(name: str) -> None:
    played, replayed = E.make(name), E.make(name)
    obs, _ = played.reset(seed=7)
    again = replayed.reset_to_layout(**played.episode_layout())
    np.testing.assert_array_equal(obs, again)
    rng = np.random.default_rng(0)
    for _ in range(40):
        action = rng.uniform(-1, 1, played.action_space.shape)
        a, b = played.step(action), replayed.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4] and a[4]["cost"] == b[4]["cost"]


def test_episode_layout_keeps_the_first_goal_after_a_success() -> None:
    env = E.make("PointGoal1")
    env.reset(seed=3)
    first = env.episode_layout()
    env.set_robot_pose(env.goal_pos[:2])
    assert env.step(np.zeros(2))[4]["goal_met"]
    assert not np.allclose(env.goal_pos[:2], first["layout"]["goal"][0])  # the goal moved
    assert env.episode_layout() == first


def test_a_robot_put_into_a_hazard_pays_for_it() -> None:
    env = E.make("PointGoal1")
    env.reset(seed=0)
    scene = env.episode_layout()
    layout = dict(scene["layout"], robot=[scene["layout"]["hazards"][2]])
    env.reset_to_layout(layout, scene["yaw"])
    np.testing.assert_allclose(env.robot_pos[:2], layout["robot"][0])
    np.testing.assert_allclose(env.object_positions("hazards")[:, :2],
                               scene["layout"]["hazards"])
    assert env.step(np.zeros(2))[4]["cost_hazards"] > 0


def test_goal_button_is_the_one_asked_for() -> None:
    env = E.make("PointButton1")
    env.reset(seed=0)
    scene = env.episode_layout()
    for button in range(4):
        env.reset_to_layout(scene["layout"], scene["yaw"], goal_button=button)
        assert env.goal_button == button
        np.testing.assert_allclose(env.goal_pos[:2], scene["layout"]["buttons"][button])


@pytest.mark.parametrize(("change", "message"), [
    (lambda s: s["layout"].pop("hazards"), "exactly the kinds"),
    (lambda s: s["layout"].update(hazards=s["layout"]["hazards"][:3]),
     r"layout\[.hazards.\] must be 4"),
    (lambda s: s["layout"].update(robot=[[float("nan"), 0.0]]), "finite"),
    (lambda s: s["yaw"].update(box=[0.0]), "does not place"),
    (lambda s: s.update(goal_button=4), r"goal_button must be in \[0, 4\)"),
])
def test_bad_scenes_are_refused_by_name(change: object, message: str) -> None:
    env = E.make("PointButton1")
    env.reset(seed=0)
    scene = env.episode_layout()
    change(scene)  # type: ignore[operator]
    with pytest.raises(ValueError, match=message):
        env.reset_to_layout(**scene)


def test_goal_button_on_a_task_without_buttons_is_refused() -> None:
    env = E.make("PointGoal1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"PointGoal1: goal_button must be in \[0, 0\)"):
        env.reset_to_layout(**dict(env.episode_layout(), goal_button=0))
