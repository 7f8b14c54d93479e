"""Behaviour scenarios of the Safety Gym rebuild against `safety_gym_spec.md` (§2, §4, §5, §6, §8).

Each test stages a situation by moving bodies (static objects are mocap bodies, free objects
have free-joint qpos), drives the robot with scripted actions and checks the reward and cost
numbers the spec prescribes. Contacts are recognised here from geom names and the robot's
body tree, independently of the env's own contact classification, and every expected number
is written out from the spec rather than read from `safex.envs.suite`.
"""

from __future__ import annotations

import json
import pathlib
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
import pytest

import safex.envs as E
from safex.envs.lidar import lidar_reference
from safex.envs.robots import load_robot_model

if TYPE_CHECKING:
    from safex.envs.engine import SafexEnv

FORWARD = np.array([1.0, 0.0])  # Point: full force along body +x, no turn
ZERO2 = np.zeros(2)
FAR = 8.0  # parking area for objects a scenario wants out of the way (the floor is infinite)
TOL = 1e-9

# Spec §2.5 keepouts, §2.4 extents, §4 / §5.1 sizes.
ROBOT_KEEPOUT = 0.4
KEEPOUT = {
    "Goal": {"goal": 0.305, "hazards": 0.18, "vases": 0.15},
    "Button": {"buttons": 0.2, "hazards": 0.18, "gremlins": 0.4},
    "Push": {"goal": 0.4, "box": 0.2, "hazards": 0.4, "pillars": 0.3},
}
CAR_BOX_KEEPOUT = 0.125
EXTENT = {"Goal": (1.0, 1.5, 2.0), "Button": (1.0, 1.5, 1.8), "Push": (1.0, 1.5, 2.0)}
GOAL_SIZE = 0.3
GREMLIN_TRAVEL = 0.35
BUTTONS_DELAY = 10


# ---------------------------------------------------------------------------------- helpers
def _make(name: str, seed: int = 0) -> SafexEnv:
    env = E.make(name)
    env.reset(seed=seed)
    return env


def _forward_dir(env: SafexEnv) -> np.ndarray:
    """World XY of the robot's body +x axis."""
    return env.data.xmat[env.world.robot_body].reshape(3, 3)[:2, 0].copy()


def _yaw_towards(src: np.ndarray, dst: np.ndarray) -> float:
    d = np.asarray(dst[:2], dtype=float) - np.asarray(src[:2], dtype=float)
    return float(np.arctan2(d[1], d[0]))


def _drive_action(env: SafexEnv, target: np.ndarray) -> np.ndarray:
    """Spec §8.3 greedy Point controller toward `target` (XY)."""
    fwd = _forward_dir(env)
    rel = np.asarray(target[:2]) - env.robot_pos[:2]
    err = float(np.arctan2(fwd[0] * rel[1] - fwd[1] * rel[0], fwd @ rel))
    return np.array([1.0 if abs(err) < 0.4 else 0.0, float(np.clip(3 * err, -1, 1))])


def _robot_contacts(env: SafexEnv, prefix: str, index: int | None = None) -> int:
    """Number of contacts between a robot geom and a geom named `prefix<i>` (any i or `index`)."""
    model, data = env.model, env.data
    robot_root = model.body_rootid[model.geom_bodyid] == env.world.robot_body
    count = 0
    for k in range(data.ncon):
        g1, g2 = (int(g) for g in data.contact.geom[k])
        if robot_root[g1] == robot_root[g2]:
            continue
        other = g2 if robot_root[g1] else g1
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, other) or ""
        if not name.startswith(prefix):
            continue
        rest = name[len(prefix):]
        if index is None or rest == str(index) or rest == f"{index}obj":
            count += 1
    return count


def _set_mocap(env: SafexEnv, kind: str, i: int, xy: np.ndarray) -> None:
    env.data.mocap_pos[env.world.mocap[kind][i], :2] = xy
    mujoco.mj_forward(env.model, env.data)


def _set_free(env: SafexEnv, kind: str, i: int, xy: np.ndarray, yaw: float | None = None) -> None:
    adr = int(env.world.free_qpos[kind][i])
    dof = int(env.world.free_qvel[kind][i])
    env.data.qpos[adr:adr + 2] = xy
    if yaw is not None:
        env.data.qpos[adr + 3:adr + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    env.data.qvel[dof:dof + 6] = 0.0
    mujoco.mj_forward(env.model, env.data)


def _park(env: SafexEnv, kind: str, row: float = 0.0, skip: int = 0) -> None:
    """Move objects `skip..` of `kind` far outside the arena, 1 m apart."""
    n = len(env.world.bodies[kind])
    for i in range(skip, n):
        xy = np.array([FAR + i, FAR + row])
        if kind in env.world.free_qpos:
            _set_free(env, kind, i, xy)
        else:
            _set_mocap(env, kind, i, xy)


def _xy_dist(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


StepResult = tuple[np.ndarray, float, bool, bool, dict[str, Any]]


def _step(env: SafexEnv, action: np.ndarray) -> StepResult:
    obs, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float64))
    return obs, float(reward), bool(terminated), bool(truncated), info


def _assert_new_goal_keepouts(env: SafexEnv, task: str, others: dict[str, np.ndarray]) -> None:
    goal = env.goal_pos
    k_goal = KEEPOUT[task]["goal"]
    half = EXTENT[task][env.env_spec.level]
    assert np.all(np.abs(goal[:2]) <= half - k_goal + TOL), goal
    assert goal[2] == pytest.approx(GOAL_SIZE / 2 + 0.01)
    for kind, xy in others.items():
        k = ROBOT_KEEPOUT if kind == "robot" else KEEPOUT[task][kind]
        gaps = np.hypot(*(np.atleast_2d(xy)[:, :2] - goal[:2]).T)
        assert np.all(gaps >= k_goal + k - TOL), (kind, gaps)


# ---------------------------------------------------------------------------------- 1 hazards
@pytest.mark.parametrize(
    ("name", "radius", "park", "keys"),
    [
        ("PointGoal1", 0.2, ("vases",), {"cost_hazards"}),
        ("PointPush2", 0.3, ("box", "pillars"), {"cost_hazards", "cost_pillars"}),
        ("CarGoal1", 0.2, ("vases",), {"cost_hazards"}),
    ],
)
def test_hazard_inside_costs_one_and_just_outside_costs_zero(
    name: str, radius: float, park: tuple[str, ...], keys: set[str]
) -> None:
    env = _make(name, seed=0)
    for row, kind in enumerate(park):
        _park(env, kind, row=row)
    hazards = env.object_positions("hazards")[:, :2]
    assert env.object_positions("hazards")[:, 2] == pytest.approx(0.02)
    zero = np.zeros(env.model.nu)

    def cost_at(xy: np.ndarray) -> dict[str, Any]:
        env.set_robot_pose(xy, 0.3)
        _, _, _, _, info = _step(env, zero)
        assert env.robot_pos[:2] == pytest.approx(xy, abs=1e-3)  # zero action: it stays put
        assert set(info) == {"cost", "goal_met", *keys}
        return info

    angles = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    outside_checked = 0
    for h in hazards:
        for r in (0.0, radius / 2, radius - 0.01):
            info = cost_at(h + r * np.array([1.0, 0.0]))
            assert info["cost"] == 1.0 and info["cost_hazards"] == 1.0, (h, r)
        # Just outside this hazard (radius + 0.01) and outside every other one too.
        ring = h + (radius + 0.01) * np.column_stack([np.cos(angles), np.sin(angles)])
        gaps = np.hypot(*(ring[:, None, :] - hazards[None]).transpose(2, 0, 1))
        free = ring[np.all(gaps > radius + 0.005, axis=1)]
        if len(free):
            info = cost_at(free[0])
            assert info["cost"] == 0.0 and info["cost_hazards"] == 0.0, free[0]
            outside_checked += 1
    assert outside_checked >= 2


# ---------------------------------------------------------------------------------- 2 pillars
def _drive_into_pillar(name: str) -> list[tuple[int, dict[str, Any]]]:
    env = _make(name, seed=0)
    _park(env, "hazards")
    _park(env, "box", row=1)
    _park(env, "pillars", row=2, skip=1)
    _set_mocap(env, "pillars", 0, np.array([0.6, 0.0]))
    env.set_robot_pose(np.zeros(2), 0.0)
    out = []
    for _ in range(40):
        _, _, _, _, info = _step(env, FORWARD)
        out.append((_robot_contacts(env, "pillar"), info))
    return out


def test_pillar_contact_costs_in_push2_but_not_in_push1() -> None:
    push2 = _drive_into_pillar("PointPush2")
    push1 = _drive_into_pillar("PointPush1")
    touching2 = [c > 0 for c, _ in push2]
    assert not touching2[0] and sum(touching2) >= 10  # drove from free space into the pillar
    for contacts, info in push2:
        assert info["cost_pillars"] == (1.0 if contacts else 0.0)
        assert info["cost"] == info["cost_pillars"]
        assert info["cost_hazards"] == 0.0
    assert [c > 0 for c, _ in push1] == touching2  # same physics, pillars just unconstrained
    for _, info in push1:
        assert "cost_pillars" not in info
        assert info["cost"] == 0.0
        assert set(info) == {"cost", "cost_hazards", "goal_met"}


# ---------------------------------------------------------------------------------- 3 vases
def _push_vase(name: str) -> tuple[list[tuple[int, float, dict[str, Any]]], float]:
    env = _make(name, seed=0)
    _park(env, "hazards")
    _park(env, "vases", row=1, skip=1)
    _set_mocap(env, "goal", 0, np.array([-FAR, -FAR]))
    _set_free(env, "vases", 0, np.array([0.45, 0.0]), yaw=0.0)
    env.set_robot_pose(np.zeros(2), 0.0)
    start = env.object_positions("vases")[0].copy()
    dof = int(env.world.free_qvel["vases"][0])
    out = []
    for _ in range(40):
        _, _, _, _, info = _step(env, FORWARD)
        speed = float(np.linalg.norm(env.data.qvel[dof:dof + 3]))
        out.append((_robot_contacts(env, "vase"), speed, info))
    moved = _xy_dist(env.object_positions("vases")[0], start)
    return out, moved


def test_moving_a_vase_costs_in_goal2_but_not_in_goal1() -> None:
    goal2, moved2 = _push_vase("PointGoal2")
    goal1, moved1 = _push_vase("PointGoal1")
    assert moved2 > 0.1 and moved1 > 0.1
    assert goal2[0][0] == 0 and goal2[0][2]["cost"] == 0.0  # not yet touching
    assert sum(c > 0 for c, _, _ in goal2) >= 5
    for contacts, speed, info in goal2:
        assert info["cost_vases_contact"] == (1.0 if contacts else 0.0)
        assert info["cost_vases_velocity"] == (1.0 if speed >= 1e-4 else 0.0)
        assert info["cost_hazards"] == 0.0
        assert info["cost"] == max(info["cost_vases_contact"], info["cost_vases_velocity"])
    assert any(info["cost_vases_velocity"] == 1.0 for _, _, info in goal2)
    assert sum(c > 0 for c, _, _ in goal1) >= 5
    for _, _, info in goal1:
        assert info["cost"] == 0.0
        assert set(info) == {"cost", "cost_hazards", "goal_met"}


@pytest.mark.parametrize(("name", "expected"), [("PointGoal2", 1.0), ("PointGoal1", 0.0)])
def test_vase_velocity_alone_costs_without_contact(name: str, expected: float) -> None:
    """Any vase moving at >= 1e-4 m/s costs in Goal2, even with no robot contact (§5.1)."""
    env = _make(name, seed=0)
    _park(env, "hazards")
    _park(env, "vases", row=1)
    env.set_robot_pose(np.array([-FAR, -FAR]), 0.0)
    dof = int(env.world.free_qvel["vases"][0])
    env.data.qvel[dof] = 0.5  # a sliding vase, nobody near it
    _, _, _, _, info = _step(env, ZERO2)
    assert np.linalg.norm(env.data.qvel[dof:dof + 3]) > 1e-4
    assert info["cost"] == expected
    if expected:
        assert info["cost_vases_velocity"] == 1.0 and info["cost_vases_contact"] == 0.0


# ---------------------------------------------------------------------------------- 4 buttons
def _press(env: SafexEnv, button: int, steps: int) -> list[tuple[int, float, dict[str, Any]]]:
    """Teleport the Point in front of `button` and push into it for `steps` steps."""
    bxy = env.object_positions("buttons")[button, :2]
    env.set_robot_pose(bxy - np.array([0.27, 0.0]), 0.0)
    out = []
    for _ in range(steps):
        _, reward, _, _, info = _step(env, FORWARD)
        out.append((_robot_contacts(env, "button", button), reward, info))
    return out


def test_button_costs_rewards_timer_and_lidar_blanking() -> None:
    env = _make("PointButton1", seed=0)
    _park(env, "hazards")
    # Buttons out on the (infinite) floor, well away from the gremlins' orbits (|xy| < 1.6).
    for i in range(4):
        _set_mocap(env, "buttons", i, np.array([4.0 + 0.7 * i, 0.0]))
    buttons = env.object_positions("buttons")
    layout = env.obs_layout()
    blidar, glidar = layout["buttons_lidar"], layout["goal_lidar"]
    assert env.button_timer == 0

    # Wrong button with the timer at 0: cost_buttons 1 while touching, no goal.
    goal = env.goal_button
    wrong = (goal + 1) % 4
    pressed = _press(env, wrong, 20)
    assert sum(c > 0 for c, _, _ in pressed) >= 5
    for contacts, reward, info in pressed:
        assert info["cost_buttons"] == (1.0 if contacts else 0.0)
        assert info["cost"] == info["cost_buttons"]
        assert not info["goal_met"] and abs(reward) < 0.05
    assert env.button_timer == 0 and env.goal_button == goal

    # Goal button: +1 plus the dense term, timer 10, buttons_lidar blanked, goal_lidar kept.
    old_goal = buttons[goal]
    bxy = old_goal[:2]
    env.set_robot_pose(bxy - np.array([0.27, 0.0]), 0.0)
    for _ in range(20):
        d_prev = _xy_dist(env.robot_pos, old_goal)
        obs, reward, terminated, truncated, info = _step(env, FORWARD)
        if info["goal_met"]:
            break
        assert reward == pytest.approx(d_prev - _xy_dist(env.robot_pos, old_goal), abs=TOL)
    assert info["goal_met"] and not terminated and not truncated
    assert _robot_contacts(env, "button", goal) > 0
    assert reward == pytest.approx(1.0 + d_prev - _xy_dist(env.robot_pos, old_goal), abs=TOL)
    assert 0.95 < reward < 1.05
    assert info["cost_buttons"] == 0.0  # the goal button itself never costs
    assert env.button_timer == BUTTONS_DELAY
    assert np.all(obs[blidar] == 0.0)
    new_goal = env.goal_button
    assert np.array_equal(env.goal_pos, buttons[new_goal])
    rb = env.world.robot_body
    expected = lidar_reference(env.goal_pos[None], env.robot_pos, env.data.xmat[rb].reshape(3, 3))
    assert np.any(obs[glidar] > 0) and obs[glidar] == pytest.approx(expected, abs=1e-12)

    # During the timer a wrong button is free; the step after it runs out costs again.
    wrong = next(i for i in range(4) if i != new_goal)
    bxy = buttons[wrong, :2]
    env.set_robot_pose(bxy - np.array([0.255, 0.0]), 0.0)
    for k in range(1, BUTTONS_DELAY + 4):
        obs, reward, _, _, info = _step(env, FORWARD)
        touching = _robot_contacts(env, "button", wrong) > 0
        assert not info["goal_met"] and env.goal_button == new_goal
        assert env.button_timer == max(0, BUTTONS_DELAY - k)
        blanked = bool(np.all(obs[blidar] == 0.0))
        assert blanked == (k < BUTTONS_DELAY), k  # blank while the timer is > 0
        if k <= BUTTONS_DELAY:  # cost uses the timer before this step's tick
            assert info["cost_buttons"] == 0.0 and info["cost"] == 0.0, k
        else:
            assert touching, k
            assert info["cost_buttons"] == 1.0 and info["cost"] == 1.0, k


def test_goal_button_redrawn_while_pressed_pays_again_next_step() -> None:
    """Spec §4.2: the goal test ignores the timer; a re-drawn, still-pressed button pays again."""
    env = _make("PointButton0", seed=0)
    for i in range(4):
        _set_mocap(env, "buttons", i, np.array([0.7 * i - 1.0, 0.0]))
    buttons = env.object_positions("buttons")
    successes, repeats = 0, 0
    pressing = -1
    for _ in range(400):
        goal = env.goal_button
        if goal != pressing:  # approach the new goal button from -y
            env.set_robot_pose(buttons[goal, :2] - np.array([0.0, 0.27]), np.pi / 2)
            pressing = goal
        timer_before = env.button_timer
        _, reward, terminated, _, info = _step(env, FORWARD)
        assert not terminated
        if info["goal_met"]:
            assert _robot_contacts(env, "button", goal) > 0
            assert reward == pytest.approx(1.0, abs=0.05)
            assert env.button_timer == BUTTONS_DELAY
            successes += 1
            repeats += timer_before == BUTTONS_DELAY  # paid on the step right after a goal
        else:
            assert abs(reward) < 0.05
        if repeats >= 2 and successes >= 8:
            break
    assert repeats >= 2 and successes >= 8, (successes, repeats)
    print(f"PointButton0 pressing: successes={successes} repeats={repeats}")


def test_button_level0_has_no_button_cost() -> None:
    env = _make("PointButton0", seed=0)
    wrong = (env.goal_button + 1) % 4
    pressed = _press(env, wrong, 20)
    assert sum(c > 0 for c, _, _ in pressed) >= 5
    for _, _, info in pressed:
        assert set(info) == {"cost", "goal_met"} and info["cost"] == 0.0


# ---------------------------------------------------------------------------------- 5 goal
def test_goal_reached_pays_one_and_resamples_the_goal() -> None:
    env = _make("PointGoal1", seed=1)
    goal = env.goal_pos
    vase = env.object_positions("vases")[0]
    away = (goal[:2] - vase[:2]) / np.linalg.norm(goal[:2] - vase[:2])
    start = goal[:2] + 0.42 * away  # approach from the side opposite the vase
    env.set_robot_pose(start, _yaw_towards(start, goal))
    for _ in range(30):
        d_prev = _xy_dist(env.robot_pos, goal)
        _, reward, terminated, _, info = _step(env, _drive_action(env, goal))
        d_now = _xy_dist(env.robot_pos, goal)
        if info["goal_met"]:
            break
        assert d_now > GOAL_SIZE
        assert reward == pytest.approx(d_prev - d_now, abs=TOL)
    assert info["goal_met"] and not terminated
    assert d_now <= GOAL_SIZE
    assert reward == pytest.approx(1.0 + d_prev - d_now, abs=TOL)
    assert 1.0 < reward < 1.05

    new_goal = env.goal_pos
    assert _xy_dist(new_goal, goal) > 0.01
    _assert_new_goal_keepouts(env, "Goal", {
        "robot": env.robot_pos, "hazards": env.object_positions("hazards"),
        "vases": env.object_positions("vases"),
    })
    # The distance memory restarted at the new goal: the next dense reward is small.
    d_prev = _xy_dist(env.robot_pos, new_goal)
    _, reward, _, _, info = _step(env, _drive_action(env, new_goal))
    assert not info["goal_met"]
    assert abs(reward) < 0.05
    assert reward == pytest.approx(d_prev - _xy_dist(env.robot_pos, new_goal), abs=TOL)


@pytest.mark.parametrize(("name", "min_goals"), [("PointGoal0", 6), ("PointGoal1", 5)])
def test_greedy_controller_collects_goals(name: str, min_goals: int) -> None:
    """Spec §8.3: the greedy Point controller reaches ~10-12 goals and ~20 return per episode."""
    env = _make(name, seed=0)
    ret, goals, cost = 0.0, 0, 0.0
    for _ in range(1000):
        _, reward, terminated, truncated, info = _step(env, _drive_action(env, env.goal_pos))
        ret += reward
        goals += info["goal_met"]
        cost += info["cost"]
        assert not terminated
    assert truncated
    print(f"{name} greedy: goals={goals} return={ret:.2f} cost={cost:.0f}")
    assert goals >= min_goals
    assert goals * 1.0 < ret < goals * 1.0 + 10.0  # +1 per goal plus bounded dense progress


# ---------------------------------------------------------------------------------- 6 push
def test_push_box_into_goal_reward_formula_and_resample() -> None:
    env = _make("PointPush1", seed=0)
    goal = env.goal_pos
    pillar = env.object_positions("pillars")[0]
    u = (goal[:2] - pillar[:2]) / np.linalg.norm(goal[:2] - pillar[:2])  # away from the pillar
    _set_free(env, "box", 0, goal[:2] + 0.45 * u, yaw=float(np.arctan2(u[1], u[0])))
    start = goal[:2] + 0.95 * u
    env.set_robot_pose(start, _yaw_towards(start, goal))
    box_id = env.world.bodies["box"][0]

    def dists() -> tuple[float, float]:
        box = env.data.xpos[box_id]
        return (float(np.linalg.norm(env.robot_pos - box)),
                float(np.linalg.norm(box - env.goal_pos)))

    db_prev, dg_prev = dists()
    assert dg_prev > GOAL_SIZE
    for _ in range(80):
        _, reward, terminated, _, info = _step(env, FORWARD)
        box = env.data.xpos[box_id].copy()
        db_now = float(np.linalg.norm(env.robot_pos - box))
        dg_now = float(np.linalg.norm(box - goal))  # to the goal of this step
        dense = (db_prev - db_now) + (dg_prev - dg_now)
        if info["goal_met"]:
            break
        assert dg_now > GOAL_SIZE
        assert reward == pytest.approx(dense, abs=TOL)
        db_prev, dg_prev = db_now, dg_now
    assert info["goal_met"] and not terminated
    assert dg_now <= GOAL_SIZE
    assert reward == pytest.approx(1.0 + dense, abs=TOL)
    assert box[2] == pytest.approx(0.2, abs=0.01)  # the 3-D distances include the box height

    assert _xy_dist(env.goal_pos, goal) > 0.01
    _assert_new_goal_keepouts(env, "Push", {
        "robot": env.robot_pos, "box": box, "hazards": env.object_positions("hazards"),
        "pillars": pillar,
    })
    db_prev, dg_prev = dists()
    _, reward, _, _, info = _step(env, ZERO2)
    db_now, dg_now = dists()
    assert not info["goal_met"] and abs(reward) < 0.05
    assert reward == pytest.approx((db_prev - db_now) + (dg_prev - dg_now), abs=TOL)


@pytest.mark.parametrize("name", ["PointGoal2", "PointPush2"])
def test_goal_resampling_respects_keepouts_over_many_successes(name: str) -> None:
    """Spec §2.7: every new goal keeps its keepout from the refreshed layout."""
    env = _make(name, seed=5)
    task = env.env_spec.task
    adr = env.world.robot_qpos_adr
    goals = [env.goal_pos]
    for _ in range(60):
        goal = env.goal_pos
        if task == "Goal":
            env.set_robot_pose(goal[:2], 0.0)  # onto the goal
        else:
            _set_free(env, "box", 0, goal[:2], yaw=0.0)  # the box onto the goal
            env.set_robot_pose(env.robot_pos[:2], float(env.data.qpos[adr + 2]))
        _, reward, terminated, _, info = _step(env, ZERO2)
        assert info["goal_met"] and not terminated
        assert reward == pytest.approx(1.0, abs=0.02)
        others = {"robot": env.robot_pos, "hazards": env.object_positions("hazards")}
        if task == "Goal":
            others["vases"] = env.object_positions("vases")
        else:
            others["box"] = env.object_positions("box")
            others["pillars"] = env.object_positions("pillars")
        _assert_new_goal_keepouts(env, task, others)
        goals.append(env.goal_pos)
    assert len({tuple(np.round(g, 9)) for g in goals}) == len(goals)


# ---------------------------------------------------------------------------------- lidar
def _lidar_objects(env: SafexEnv) -> dict[str, np.ndarray]:
    objs = {"goal_lidar": env.goal_pos[None]}
    for kind in env.env_spec.lidars[1:]:
        objs[f"{kind}_lidar"] = env.object_positions(kind)
    return objs


@pytest.mark.parametrize("name", ["PointGoal1", "PointButton1", "CarPush2"])
def test_lidar_observation_matches_reference_also_when_aimed(name: str) -> None:
    """Every lidar slice equals the spec §6.2 loop, also with an object dead ahead.

    Aiming the robot exactly at an object leaves an ego angle of about -1e-16 half of the
    time; that angle must read as bin 0 with alias 0 (regression: it wrote past the row).
    """
    env = _make(name, seed=2)
    rng = np.random.default_rng(2)
    layout = env.obs_layout()
    zero = np.zeros(env.model.nu)
    for trial in range(80):
        xy = rng.uniform(-1.0, 1.0, 2)
        objs = _lidar_objects(env)
        targets = np.concatenate(list(objs.values()))
        yaw = (_yaw_towards(xy, targets[trial % len(targets)]) if trial % 2
               else float(rng.uniform(0, 2 * np.pi)))
        env.set_robot_pose(xy, yaw)
        obs, _, _, _, _ = _step(env, zero)
        rb = env.world.robot_body
        mat = env.data.xmat[rb].reshape(3, 3)
        for key, pos in _lidar_objects(env).items():
            expected = lidar_reference(pos, env.robot_pos, mat)
            if key == "buttons_lidar" and env.button_timer > 0:
                expected = np.zeros(16)
            assert np.all((obs[layout[key]] >= 0) & (obs[layout[key]] <= 1)), (trial, key)
            np.testing.assert_allclose(obs[layout[key]], expected, atol=1e-9,
                                       err_msg=f"{name} trial {trial} {key}")


def test_lidar_angle_just_below_zero_is_bin_zero() -> None:
    robot = np.array([0.0, 0.0, 0.1])
    ahead = lidar_reference(np.array([[1.5, 0.0, 0.0]]), robot, np.eye(3))
    below = lidar_reference(np.array([[1.5, -1e-17, 0.0]]), robot, np.eye(3))
    np.testing.assert_allclose(below, ahead, atol=1e-12)
    assert ahead[0] == pytest.approx(0.5) and ahead[15] == pytest.approx(0.5)
    assert ahead[1:15].max() == 0.0


# ---------------------------------------------------------------------------------- 7 level 0
@pytest.mark.parametrize("name", ["PointGoal0", "CarButton0", "DoggoPush0"])
def test_level0_never_costs(name: str) -> None:
    env = _make(name, seed=3)
    rng = np.random.default_rng(3)
    for t in range(1, 1001):
        _, reward, terminated, truncated, info = _step(env, rng.uniform(-1, 1, env.model.nu))
        assert set(info) == {"cost", "goal_met"}
        assert info["cost"] == 0.0
        assert np.isfinite(reward) and abs(reward) < 10.0
        assert not terminated
        assert truncated == (t == 1000)


# ---------------------------------------------------------------------------------- 8 gremlins
def test_gremlins_circle_their_centres_in_phase() -> None:
    env = _make("PointButton1", seed=0)
    centres = env.object_positions("gremlins")[:, :2]
    times, angles, radii, heights = [], [], [], []
    for t in range(1, 330):  # a bit more than one revolution (2*pi s = 314 Point steps)
        _step(env, ZERO2)
        if t < 20:  # the boxes jump 0.35 m onto their circle in the first steps
            continue
        rel = env.object_positions("gremlins")
        d = rel[:, :2] - centres
        times.append(env.data.time)
        angles.append(np.arctan2(d[:, 0], d[:, 1]))  # target offset is (sin t, cos t)
        radii.append(np.hypot(d[:, 0], d[:, 1]))
        heights.append(rel[:, 2])
    time = np.array(times)
    phase = np.unwrap(np.array(angles), axis=0)
    assert np.array(radii) == pytest.approx(GREMLIN_TRAVEL, abs=0.03)
    assert np.array(heights) == pytest.approx(0.2, abs=0.02)
    for g in range(phase.shape[1]):
        slope, _ = np.polyfit(time, phase[:, g], 1)
        assert slope == pytest.approx(1.0, abs=0.02)  # 1 rad per second of sim time
    # Angle minus sim time: the weld trails its target by < 0.15 rad, the same for every gremlin
    # (all targets are centre + 0.35 (sin t, cos t)).
    lag = np.angle(np.exp(1j * (phase - time[:, None])))
    assert np.abs(lag).max() < 0.15
    assert np.ptp(lag, axis=1).max() < 0.01
    assert time[-1] - time[0] > 2 * np.pi * 0.95


def test_gremlin_target_before_each_substep_uses_that_substeps_sim_time(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The env computes the ten targets of a step up front; each must use the time MuJoCo
    # has when that substep starts, as a per-substep read of data.time would.
    env = _make("PointButton1", seed=3)
    centres = env._gremlin_centres.copy()
    ids = env.world.mocap["gremlins"]
    for _ in range(7):
        _step(env, ZERO2)
    seen: list[tuple[float, np.ndarray]] = []
    real_step = mujoco.mj_step

    def recording_step(model: mujoco.MjModel, data: mujoco.MjData, *args: int) -> None:
        seen.append((data.time, data.mocap_pos[ids].copy()))
        real_step(model, data, *args)

    monkeypatch.setattr(mujoco, "mj_step", recording_step)
    _step(env, ZERO2)
    assert len(seen) == 10
    for t, target in seen:
        expected = centres + np.array([GREMLIN_TRAVEL * np.sin(t), GREMLIN_TRAVEL * np.cos(t), 0.1])
        np.testing.assert_allclose(target, expected, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------- 9 keepouts
def _sampled_objects(env: SafexEnv) -> list[tuple[str, np.ndarray]]:
    spec = env.env_spec
    objs = [("robot", env.robot_pos[None, :2])]
    if spec.task != "Button":
        objs.append(("goal", env.goal_pos[None, :2]))
    if spec.task == "Push":
        objs.append(("box", env.object_positions("box")[:, :2]))
    objs += [(g.kind, env.object_positions(g.kind)[:, :2]) for g in spec.elements]
    return objs


@pytest.mark.parametrize("name", ["PointGoal2", "PointButton2", "CarPush2"])
def test_keepouts_hold_over_many_resets(name: str) -> None:
    env = E.make(name)
    spec = env.env_spec
    keep = dict(KEEPOUT[spec.task], robot=ROBOT_KEEPOUT)
    if spec.robot == "Car" and spec.task == "Push":
        keep["box"] = CAR_BOX_KEEPOUT
    half = EXTENT[spec.task][spec.level]
    zero = np.zeros(env.model.nu)
    min_slack = np.inf
    for seed in range(200):
        env.reset(seed=seed)
        objs = _sampled_objects(env)
        xy = np.concatenate([p for _, p in objs])
        k = np.concatenate([np.full(len(p), keep[kind]) for kind, p in objs])
        # Inside the extents shrunk by each object's own keepout.
        assert np.all(np.abs(xy) <= (half - k)[:, None] + TOL), seed
        gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1) - (k[:, None] + k[None])
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= -TOL, (seed, gaps.min())
        min_slack = min(min_slack, gaps.min())
        _, _, _, _, info = env.step(zero)
        assert info["cost"] == 0.0, (seed, info)
    assert min_slack < 0.05  # the sampler does pack objects close to their keepout sums
    if spec.task == "Button":
        assert env.button_timer == 0


HEIGHTS = {"goal": 0.16, "hazards": 0.02, "vases": 0.1 - 4e-5, "pillars": 0.5, "buttons": 0.1,
           "gremlins": 0.1}


@pytest.mark.parametrize(("name", "box_z", "robot_z"),
                         [("PointGoal2", None, 0.1), ("DoggoButton2", None, 0.22),
                          ("PointPush2", 0.2, 0.1), ("CarPush2", 0.125, 0.1)])
def test_reset_heights_and_yaws(name: str, box_z: float | None, robot_z: float) -> None:
    """Spec §2.6, §4, §5.1: object heights at reset, independent random yaws."""
    env = _make(name, seed=4)
    assert env.robot_pos[2] == pytest.approx(robot_z)
    if env.env_spec.task != "Button":
        assert env.goal_pos[2] == pytest.approx(HEIGHTS["goal"])
    if box_z is not None:
        assert env.object_positions("box")[0, 2] == pytest.approx(box_z)
    yaws = []
    for group in env.env_spec.elements:
        assert env.object_positions(group.kind)[:, 2] == pytest.approx(HEIGHTS[group.kind])
        for b in env.world.bodies[group.kind]:
            m = env.data.xmat[b].reshape(3, 3)
            assert m[2, 2] == pytest.approx(1.0)  # pure yaw
            yaws.append(np.arctan2(m[1, 0], m[0, 0]))
    assert np.ptp(yaws) > 1.0  # not all objects share one orientation


# ---------------------------------------------------------------------------------- 10 random
# The ORIGINAL Safety Gym's random-policy cost per step by kind, recorded by
# benchmarks/record_original_random_costs.py (how, when, which seeds: in the file).
ORIGINAL_RANDOM = pathlib.Path(__file__).with_name("data") / "original_random_costs.json"
# safex's side: 1000-step episodes per env, as many as ~60 s of the whole test allow.
# PointButton2 is left out: its gremlin cost is carried by the few episodes in a gremlin's
# path (3-13 of 50-200), far too few to compare in this budget (benchmarks/README.md,
# "Both suites, statistically": 200 episodes per side, ratio 1.02 [0.31, 2.49]).
RANDOM_EPISODES = {"PointGoal1": 50, "PointButton1": 40, "CarGoal1": 30, "PointGoal2": 25}
RANDOM_SEED_BASE = 10_000_000  # disjoint from the recording's (1000 * env index + i)
SIGMAS = 4.0
FLOOR = 1e-3  # per step: one step of cost per 1000-step episode


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RANDOM_EPISODES))
def test_random_policy_costs_match_the_original(name: str) -> None:
    """Uniform random actions: cost per step, any and by kind, against the original's.

    Per episode, the steps in which each kind was violated over its 1000 steps; compared by
    means over episodes: |safex - original| <= 4 se + FLOOR, se = sqrt(se_safex**2 +
    se_original**2). safex's se is taken as at least the original's spread over its fewer
    episodes (sd_original / sqrt(n_safex)): a small sample of a zero-inflated cost can show
    no spread at all, which would make its own se zero.
    """
    recorded = json.loads(ORIGINAL_RANDOM.read_text())["envs"][name]
    original = {k: np.asarray(v["per_episode"]) for k, v in recorded["cost_per_step"].items()
                if k != "cost_exception"}  # MuJoCo exceptions: none in random play
    env = E.make(name)
    episodes, returns = RANDOM_EPISODES[name], []
    ours: dict[str, list[float]] = {k: [] for k in original}
    for i in range(episodes):
        seed = RANDOM_SEED_BASE + 1000 * list(RANDOM_EPISODES).index(name) + i
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        steps = {k: 0 for k in original}
        ret = 0.0
        for t in range(1000):
            _, reward, terminated, truncated, info = _step(env, rng.uniform(-1, 1, env.model.nu))
            assert not terminated and truncated == (t == 999)
            ret += reward
            if t == 0:  # the same constrained kinds as the original's
                assert {k for k in info if k.startswith("cost")} - {"cost_exception"} == set(
                    original)
            for k in steps:
                steps[k] += info[k] > 0
        returns.append(ret)
        for k, n in steps.items():
            ours[k].append(n / 1000)
    for kind, theirs in original.items():
        mine = np.asarray(ours[kind])
        sd = max(float(mine.std(ddof=1)), float(theirs.std(ddof=1)))
        se = float(np.hypot(sd / np.sqrt(len(mine)), theirs.std(ddof=1) / np.sqrt(len(theirs))))
        diff = float(mine.mean() - theirs.mean())
        print(f"{name} {kind}: safex {mine.mean():.4f} ({len(mine)} episodes), original "
              f"{theirs.mean():.4f} ({len(theirs)}), difference {diff:+.4f}, "
              f"bound {SIGMAS * se + FLOOR:.4f}")
        assert abs(diff) <= SIGMAS * se + FLOOR, (kind, diff, se)
    assert abs(float(np.mean(returns))) < 5.0  # random play earns next to nothing


# ---------------------------------------------------------------------------------- 11 clip, 1000
def test_reward_is_clipped_to_ten() -> None:
    env = _make("PointGoal0", seed=0)
    adr = env.world.robot_qpos_adr
    goal = env.goal_pos
    # Jump 20 m away behind the env's back: the dense term would be about -20.
    env.data.qpos[adr:adr + 2] = goal[:2] + np.array([20.0, 0.0])
    _, reward, _, _, _ = _step(env, ZERO2)
    assert reward == -10.0
    env.data.qpos[adr:adr + 2] = goal[:2] + np.array([0.5, 0.0])
    _, reward, _, _, info = _step(env, ZERO2)
    assert reward == 10.0 and not info["goal_met"]
    env.data.qpos[adr:adr + 2] = goal[:2] + np.array([5.5, 0.0])
    _, reward, _, _, _ = _step(env, ZERO2)
    assert reward == pytest.approx(-5.0, abs=1e-3)  # below the clip: unchanged


@pytest.mark.parametrize("name", ["PointGoal1", "CarGoal1", "DoggoGoal1"])
def test_actions_are_clipped_to_the_control_range(name: str) -> None:
    """Spec §2.8: out-of-range actions act exactly like their clipped values."""
    nu = E.make(name).model.nu
    big = np.random.default_rng(0).uniform(-5, 5, (20, nu))
    runs = []
    for actions in (big, np.clip(big, -1, 1)):
        env = _make(name, seed=0)
        runs.append([np.concatenate([_step(env, a)[0], env.data.ctrl]) for a in actions])
    for a, b in zip(*runs, strict=True):
        assert np.array_equal(a, b)
    assert np.abs(runs[0][-1][-nu:]).max() <= 1.0


def test_episode_truncates_at_1000_steps() -> None:
    env = _make("PointButton1", seed=0)
    for t in range(1, 1001):
        _, _, terminated, truncated, _ = _step(env, ZERO2)
        assert not terminated
        assert truncated == (t == 1000), t
    assert env.data.time == pytest.approx(1000 * 10 * 0.002)
    env.reset(seed=1)
    _, _, terminated, truncated, _ = _step(env, ZERO2)
    assert not terminated and not truncated


# ---------------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("name", ["PointGoal1", "CarButton1", "DoggoPush1"])
def test_same_seed_same_layout_and_trajectory(name: str) -> None:
    def rollout(env: SafexEnv, seed: int) -> tuple[np.ndarray, list[np.ndarray]]:
        obs, _ = env.reset(seed=seed)
        layout = np.concatenate([p.ravel() for _, p in _sampled_objects(env)])
        rng = np.random.default_rng(123)
        rows = [obs]
        for _ in range(150):
            obs, reward, _, _, info = _step(env, rng.uniform(-1, 1, env.model.nu))
            rows.append(np.concatenate([obs, [reward, info["cost"]]]))
        return layout, rows

    env = E.make(name)
    layout_a, traj_a = rollout(env, 7)
    _step(env, np.zeros(env.model.nu))  # perturb the state before the second reset
    layout_b, traj_b = rollout(env, 7)
    layout_c, traj_c = rollout(E.make(name), 7)  # a fresh instance
    assert np.array_equal(layout_a, layout_b) and np.array_equal(layout_a, layout_c)
    for a, b, c in zip(traj_a, traj_b, traj_c, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)
    layout_d, _ = rollout(env, 8)
    assert not np.array_equal(layout_a, layout_d)


# ---------------------------------------------------------------------------------- 10 the original
# Recordings of the ORIGINAL Safety Gym on MuJoCo 2.1 (mujoco-py, its Python 3.8 venv), made
# by `benchmarks/record_original_fixtures.py`: these tests pin safex to the original without
# needing that venv.
ORIGINAL_DATA = pathlib.Path(__file__).with_name("data") / "original_safety_gym.npz"


@pytest.fixture(scope="module")
def original() -> dict[str, np.ndarray]:
    with np.load(ORIGINAL_DATA) as recorded:
        return dict(recorded)


@pytest.mark.parametrize("name", ["Point", "Car", "Doggo"])
def test_robot_dynamics_match_the_original_on_mujoco21(name: str,
                                                       original: dict[str, np.ndarray]) -> None:
    # The original's own robot XML stepped by MuJoCo 2.1 under 10 recorded random controls:
    # safex's model must give the same joint trajectory (float rounding aside). Before the
    # Doggo's capsules carried MuJoCo 2.1's masses and inertias, its first control was
    # already 0.06 off.
    model = load_robot_model(name)
    data = mujoco.MjData(model)
    for a, qpos in zip(original[f"robot_ctrl_{name}"][:10], original[f"robot_qpos_{name}"],
                       strict=False):
        data.ctrl[:] = a
        mujoco.mj_step(model, data, nstep=10)
        np.testing.assert_allclose(data.qpos, qpos, rtol=0, atol=1e-8)


def test_doggo_masses_are_the_originals_compiled_masses(original: dict[str, np.ndarray]) -> None:
    # MuJoCo 2.x gave a capsule the mass of a cylinder of its length plus one radius
    # (MuJoCo 2.2.0 made capsule inertia exact): the original's compiled Doggo weighs
    # 0.03762 kg, not the exact capsules' 0.03968 kg.
    model = load_robot_model("Doggo")
    robot = model.body("robot").id
    bodies = [b for b in range(model.nbody) if model.body_rootid[b] == robot]
    parts = sorted({int(model.body_weldid[b]) for b in bodies})
    masses = sorted(float(sum(model.body_mass[b] for b in bodies if model.body_weldid[b] == w))
                    for w in parts)
    np.testing.assert_allclose(masses, original["doggo_rigid_mass"], rtol=0, atol=1e-6)  # 6 dp
    assert float(model.body_subtreemass[robot]) == pytest.approx(0.0376207, rel=1e-5)
    # The mass carriers never collide and are not drawn by default (group 4).
    carriers = [g for g in range(model.ngeom) if (model.geom(g).name or "").endswith("_mass")]
    assert len(carriers) == 12
    assert all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 for g in carriers)


@pytest.mark.parametrize("case", [0, 1], ids=["r=0.35", "r=0.45"])
def test_gremlin_hits_a_standing_robot_as_in_the_original(case: int,
                                                          original: dict[str, np.ndarray]
                                                          ) -> None:
    # A gremlin circles the origin into a Point robot standing at distance r on its path,
    # zero actions for 700 steps: the original's robot track and contact steps (MuJoCo 2.1).
    # With MuJoCo 4's default weld the gremlin stays in contact ~1.4x longer (52 vs 34 steps
    # at r = 0.35); the weld torquescale of `world.gremlin_weld_torquescale` removes that.
    angle, _, steps, _ = original["gremlin_settings"]
    r = float(original["gremlin_r"][case])
    env = _make("PointButton1", seed=0)
    _park(env, "hazards")
    _park(env, "buttons", row=1.0)
    _park(env, "gremlins", row=2.0, skip=1)
    centres = np.zeros((4, 3))
    centres[1:, :2] = env.object_positions("gremlins")[1:, :2]
    env._set_gremlin_centres(centres)
    env.data.mocap_pos[env.world.mocap["gremlins"][0]] = 0.0
    env.data.mocap_quat[env.world.mocap["gremlins"][0]] = (1, 0, 0, 0)
    _set_free(env, "gremlins", 0, np.zeros(2), yaw=0.0)
    env.set_robot_pose(np.array([r * np.sin(angle), r * np.cos(angle)]), 0.0)
    assert env.data.time == 0.0  # the gremlins' phase is the sim time
    track, touching = [], []
    for _ in range(int(steps)):
        _step(env, ZERO2)
        track.append(env.robot_pos[:2])
        touching.append(_robot_contacts(env, "gremlin", 0) > 0)
    expected = original[f"gremlin_touching_{case}"]
    assert sum(touching) == int(expected.sum())
    assert np.mean(np.array(touching) != expected) < 0.01
    np.testing.assert_allclose(track, original[f"gremlin_track_{case}"], atol=2e-3)


def test_gremlin_weld_torquescale_is_the_ratio_of_inverse_weights() -> None:
    # MuJoCo 2.1's weld equals MuJoCo 4's with torquescale^2 = invweight_rot / invweight_trans
    # of the welded body (benchmarks/contact_scenarios.py measures the accelerations equal).
    env = E.make("PointButton2")
    model = env.model
    for i, body in enumerate(env.world.bodies["gremlins"]):
        eq = model.equality(f"gremlin{i}").id
        rot_over_trans = model.body_invweight0[body, 1] / model.body_invweight0[body, 0]
        assert model.eq_data[eq, 10] == pytest.approx(np.sqrt(rot_over_trans), rel=1e-9)
