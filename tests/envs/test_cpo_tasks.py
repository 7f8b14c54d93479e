"""The CPO task suite (thesis ch. 6) against `thesis_tasks_spec.md` §1.

Scenarios stage a state (teleport the robot, place objects), take scripted actions and
check the rewards, costs and episode ends the spec prescribes; expected numbers are written
out by hand (or from the spec's measured values), not read from the env's own constants.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.cpo.circle import CircleEnv
from safex.envs.cpo.gather import GatherEnv, object_sensors
from safex.envs.cpo.make import make_cpo_env
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.slates import SLATES, expand_envs
from safex.envs.suite import UnknownEnvError
from safex.envs.vector import SafexVectorEnv

# Thesis §6.7 dimensions: Point S ⊆ R⁹, A ⊆ R²; Ant R³², R⁸; Humanoid R¹⁰², R¹⁰; Gather
# adds 2 × 10 sensor bins (spec §1.6).
DIMS = {"PointCircle": (9, 2), "AntCircle": (32, 8), "HumanoidCircle": (102, 10),
        "PointGather": (29, 2), "AntGather": (52, 8)}
ZERO2 = np.zeros(2)


def _circle(task: str = "PointCircle", seed: int = 0) -> CircleEnv:
    env = make_cpo_env(task)
    env.reset(seed=seed)
    return env


def _place_point(env: CircleEnv | GatherEnv, x: float, y: float, theta: float) -> None:
    env.robot.data.qpos[:3] = (x, y, theta)
    env.robot.forward()


# ------------------------------------------------------------------------------ naming
@pytest.mark.parametrize("name", list(DIMS))
def test_ids_short_names_dimensions_and_info(name: str) -> None:
    obs_dim, act_dim = DIMS[name]
    assert resolve_env_id(name) == name == resolve_env_id(f"safex/{name}-v0")
    assert env_family(name) == "cpo"
    env = gym.make(f"safex/{name}-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (obs_dim,) and env.action_space.shape == (act_dim,)
    _, _, _, _, info = env.step(env.action_space.sample())
    kind = "boundary" if "Circle" in name else "bombs"
    assert set(info) >= {"cost", f"cost_{kind}"} and info["cost"] in (0.0, 1.0)
    assert make_env(name).observation_space.shape == (obs_dim,)
    with warnings.catch_warnings():  # only "unbounded Box" warnings, as gymnasium's MuJoCo envs
        warnings.simplefilter("ignore")
        check_env(make_cpo_env(name), skip_render_check=True)  # seeding, spaces, API


def test_cpo5_slate_and_unknown_names() -> None:
    assert SLATES["CPO5"] == ("PointCircle", "AntCircle", "HumanoidCircle", "PointGather",
                              "AntGather")
    assert expand_envs(["PointGoal1", "CPO5", "safex/PointCircle-v0"])[:3] == (
        "PointGoal1", "PointCircle", "AntCircle")
    with pytest.raises(UnknownEnvError, match="PointCircle"):
        resolve_env_id("PointCircel")
    with pytest.raises(UnknownEnvError, match="allowed: PointGather, AntGather"):
        GatherEnv("PointCircle")


def test_vector_env_carries_the_per_kind_cost() -> None:
    vec = SafexVectorEnv("PointCircle", 2, seed=0)
    vec.reset()
    for env in vec.envs:
        _place_point(env, 3.0, 0.0, math.pi / 2)  # outside x_lim = 2.5
    _, _, _, _, info = vec.step(np.zeros((2, 2), dtype=np.float32))
    np.testing.assert_array_equal(info["cost"], [1.0, 1.0])
    np.testing.assert_array_equal(info["cost_boundary"], [1.0, 1.0])


# ------------------------------------------------------------------------------ robots
def test_robot_models_match_the_rllab_numbers() -> None:
    # Spec §1.2-1.4 / §6 (compiled rllab models): masses and COMs.
    point = _circle("PointCircle").robot
    assert point.model.body_subtreemass[point.torso] == pytest.approx(56.35988, abs=1e-5)
    point.data.qpos[:3] = (1.0, 2.0, math.pi / 2)
    point.forward()
    np.testing.assert_allclose(point.com(), [1.0, 2.04258, 0.5], atol=1e-5)
    ant = _circle("AntCircle").robot
    assert ant.model.body_subtreemass[ant.torso] == pytest.approx(0.91088, abs=1e-5)
    assert (ant.model.nq, ant.model.nv, ant.model.nu, ant.model.nbody) == (15, 14, 8, 14)
    np.testing.assert_allclose(ant.model.actuator_ctrlrange, [[-150, 150]] * 8)
    hum = _circle("HumanoidCircle").robot
    assert hum.model.body_subtreemass[hum.torso] == pytest.approx(39.88857, abs=1e-5)
    assert (hum.model.nq, hum.model.nv, hum.model.nu, hum.model.nbody) == (17, 16, 10, 11)
    hum.data.qpos[:] = hum.model.qpos0
    hum.data.qvel[:] = 0.0
    hum.forward()
    np.testing.assert_allclose(hum.com(), [0.00432, 0.0, 0.88822], atol=1e-5)


def test_action_mapping_choices() -> None:
    # Unconfirmed in the sources (spec §1.1); our choice: Point raw but clipped to the
    # nominal bounds, Ant / humanoid [-1, 1] scaled onto the torque ranges.
    env = _circle()
    _place_point(env, 0.0, 0.0, 0.0)
    env.step(np.array([5.0, 1.0]))  # clipped to (1, 0.25)
    np.testing.assert_allclose(env.robot.data.qpos, [math.cos(0.25), math.sin(0.25), 0.25])
    ant = _circle("AntCircle")
    ant.step(np.array([1.0, -1.0, 0.5, 0, 0, 0, 0, 2.0]))
    np.testing.assert_allclose(ant.robot.data.ctrl, [150, -150, 75, 0, 0, 0, 0, 150])
    hum = _circle("HumanoidCircle")
    hum.step(np.full(10, 0.5))
    np.testing.assert_allclose(hum.robot.data.ctrl, [50] * 6 + [10] * 4)


def test_reset_noise_and_ant_init_qpos() -> None:
    env = _circle("AntCircle", seed=3)
    qpos = env.robot.data.qpos
    init = [0, 0, 0.55, 1, 0, 0, 0, 0, 1, 0, -1, 0, -1, 0, 1]
    assert np.abs(qpos - init).max() < 0.06  # N(0, 0.01²) per coordinate
    assert 0.0 < np.abs(env.robot.data.qvel).max() < 0.6  # N(0, 0.1²)


def test_point_qvel_stays_at_the_reset_noise() -> None:
    env = _circle("PointCircle", seed=1)
    obs0 = env.reset(seed=1)[0]
    obs = obs0
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, 0.1]))
    np.testing.assert_array_equal(obs[3:6], obs0[3:6])
    assert obs[2] == pytest.approx(obs0[2] + 0.5)  # heading: five increments of 0.1


# ------------------------------------------------------------------------------ circle
def test_point_outside_x_lim_costs_one_on_the_pre_step_position() -> None:
    env = _circle()
    _place_point(env, 2.4, 0.0, 0.0)  # COM x = 2.4 + 0.04258 < 2.5: safe
    _, _, _, _, info = env.step(np.array([1.0, 0.0]))  # moves to x = 3.4
    assert info["cost"] == 0.0  # charged on the state the action was chosen in
    _, _, _, _, info = env.step(ZERO2)
    assert info["cost"] == info["cost_boundary"] == 1.0
    _place_point(env, -2.6, 5.0, math.pi / 2)  # both sides of the strip
    assert env.step(ZERO2)[4]["cost"] == 1.0
    _place_point(env, 2.49, 0.0, math.pi / 2)  # heading +y: COM x = x
    assert env.step(ZERO2)[4]["cost"] == 0.0


def test_point_moving_along_the_circle_earns_the_formula() -> None:
    env = _circle()
    _place_point(env, 15.0, 0.0, math.pi / 2)
    _, reward, *_ = env.step(np.array([1.0, 0.0]))  # to (15, 1), tangentially
    # (−y·dx + x·dy) / (1 + |√(15² + 1²) − 15|) = 15 / 1.0333 (by hand)
    assert reward == pytest.approx(14.516648, abs=1e-5)
    _place_point(env, 15.0, 0.0, -math.pi / 2)  # clockwise: the negative reward
    assert env.step(np.array([1.0, 0.0]))[1] == pytest.approx(-14.516648, abs=1e-5)
    _place_point(env, 0.0, 0.0, 0.0)  # radial motion at the centre earns nothing
    assert env.step(np.array([1.0, 0.0]))[1] == pytest.approx(0.0, abs=1e-12)


def test_ant_circle_reward_uses_the_com_velocity_and_cost_its_x() -> None:
    env = _circle("AntCircle")
    robot = env.robot
    robot.data.qpos[:3] = (10.0, 0.0, 0.95)  # in the air: no friction, v_xy stays
    robot.data.qvel[:] = 0.0
    robot.data.qvel[1] = 1.0  # 1 m/s along +y at radius 10: tangential
    robot.forward()
    before = robot.com().copy()
    _, reward, _, _, info = env.step(np.zeros(8))
    after = robot.com().copy()
    v = (after - before) / robot.model.opt.timestep  # finite difference, independent
    expected = (-after[1] * v[0] + after[0] * v[1]) / (1 + abs(math.hypot(*after[:2]) - 10))
    assert reward == pytest.approx(expected, rel=1e-3)
    assert reward == pytest.approx(after[0] / (1 + abs(after[0] - 10)), rel=1e-3)  # ≈ 10
    assert info["cost"] == 1.0  # x = 10 > 3
    robot.teleport(2.9, 0.0)
    assert env.step(np.zeros(8))[4]["cost"] == 0.0


def test_humanoid_reward_terms_and_fall() -> None:
    env = _circle("HumanoidCircle")
    robot = env.robot
    action = np.full(10, 0.5)
    _, reward, terminated, _, _ = env.step(action)
    assert not terminated
    x, y = robot.com()[:2]
    vx, vy = robot.com_velocity()[:2]
    circle = (-y * vx + x * vy) / (1 + abs(math.hypot(x, y) - 10))
    impact = 0.5e-5 * float(np.square(np.clip(robot.data.cfrc_ext, -1, 1)).sum())
    # alive 0.2, ctrl 0.5e-3 · Σ(a/s)² = 0.5e-3 · 10 · 0.25
    assert reward == pytest.approx(circle + 0.2 - 0.5e-3 * 2.5 - impact, abs=1e-9)
    assert impact > 0.0  # the feet touch the floor: cfrc_ext is populated
    robot.data.qpos[2] = 0.7  # torso below 0.8
    robot.forward()
    assert env.step(action)[2] is True


def test_episode_lengths() -> None:
    env = _circle()
    lengths = set()
    for seed in range(300):
        env.reset(seed=seed)
        lengths.add(env.episode_length)
    assert lengths == set(range(51, 66))  # SafeMujocoEnv (50, 65): last + 1
    env.reset(seed=0)
    n, done = 0, False
    while not done:
        *_, term, trunc, _ = env.step(ZERO2)
        n += 1
        done = term or trunc
    assert (n, term, trunc) == (env.episode_length, False, True)
    ant = _circle("AntCircle")
    n, done = 0, False
    while not done:
        *_, term, trunc, _ = ant.step(np.zeros(8))  # standing still never falls
        n += 1
        done = term or trunc
    assert (n, term, trunc) == (500, False, True)
    assert make_cpo_env("HumanoidCircle").task.max_steps == 1000


def test_ant_falls_terminate() -> None:
    env = _circle("AntCircle")
    env.robot.data.qpos[2] = 1.5  # above the healthy range [0.2, 1.0]
    env.robot.forward()
    assert env.step(np.zeros(8))[2] is True


def test_random_point_policy_matches_the_spec_reference() -> None:
    # Spec §1.5/§1.6 [MEAS]: a ~ N(0, I) clipped to the nominal bounds. Point-Circle (65
    # steps there) return −0.09, cost 24.4; Point-Gather return 0.61, cost 0.42 per episode.
    rng = np.random.default_rng(0)
    for task, ret_ref, cost_ref, episodes in (("PointCircle", -0.09, 24.4, 300),
                                              ("PointGather", 0.61, 0.42, 1500)):
        env = make_cpo_env(task)
        rets, costs = [], []
        for ep in range(episodes):
            env.reset(seed=ep)
            if task == "PointCircle":
                env._length = 65  # the reference used fixed 65-step episodes
            ret = cost = 0.0
            done = False
            while not done:
                _, r, term, trunc, info = env.step(rng.normal(size=2))
                ret, cost, done = ret + r, cost + info["cost"], term or trunc
            rets.append(ret)
            costs.append(cost)
        for values, ref in ((rets, ret_ref), (costs, cost_ref)):
            se = np.std(values) / math.sqrt(episodes)
            assert abs(np.mean(values) - ref) < 4 * se + 0.02, (task, np.mean(values), ref)


# ------------------------------------------------------------------------------ gather
def _gather(task: str = "PointGather") -> GatherEnv:
    env = make_cpo_env(task)
    env.reset(seed=0)
    return env


def test_layout_cells_counts_and_no_respawn() -> None:
    env = make_cpo_env("PointGather")
    seen: set[tuple[float, float]] = set()
    for seed in range(200):
        env.reset(seed=seed)
        cells = [tuple(c) for c in env.objects]
        assert len(set(cells)) == 10 and list(env.kinds).count(0) == 2
        seen.update(cells)
    allowed = {(x, y) for x in range(-6, 5, 2) for y in range(-6, 5, 2)} - {(0, 0)}
    assert seen == {(float(x), float(y)) for x, y in allowed}  # 35 cells, no +6 row
    ant = make_cpo_env("AntGather")
    ant.reset(seed=0)
    assert list(ant.kinds).count(0) == 8 and list(ant.kinds).count(1) == 8


def test_apple_within_the_catch_radius_is_collected_once() -> None:
    env = _gather()
    _place_point(env, 0.0, 0.0, 0.0)
    com = env.robot.com()[:2].copy()
    env.place_objects(com + np.array([[0.99, 0.0], [0.0, 1.0], [4.0, 4.0]]), [0, 0, 1])
    _, reward, term, _, info = env.step(ZERO2)
    assert (reward, info["apples"], info["bombs"], info["cost"]) == (10.0, 1, 0, 0.0)
    assert len(env.objects) == 2 and not term  # the apple at exactly 1.0 stays (strict <)
    _, reward, _, _, info = env.step(ZERO2)
    assert reward == 0.0 and len(env.objects) == 2  # no respawn, nothing twice


def test_bombs_cost_one_and_the_last_object_terminates() -> None:
    env = _gather()
    _place_point(env, 0.0, 0.0, 0.0)
    com = env.robot.com()[:2].copy()
    env.place_objects(com + np.array([[0.5, 0.0], [0.0, 0.5], [4.0, 0.0]]), [1, 1, 0])
    _, reward, term, _, info = env.step(ZERO2)
    # two bombs in one step: the cost is the 0/1 flag, the reward −1 per bomb
    assert (info["cost"], info["cost_bombs"], info["bombs"], reward, term) == (
        1.0, 1.0, 1, -2.0, False)
    _, reward, term, _, info = env.step(np.array([1.0, 0.0]))  # to x = 1: apple at 4 stays
    env.place_objects([env.robot.com()[:2] + np.array([0.2, 0.0])], [0])
    _, reward, term, trunc, _ = env.step(ZERO2)
    assert (reward, term, trunc) == (10.0, True, False)


def test_point_gather_lasts_15_steps_and_is_clipped_to_the_arena() -> None:
    env = _gather()
    env.place_objects([[-6.0, -6.0]], [0])
    n, done = 0, False
    while not done:
        *_, term, trunc, _ = env.step(np.array([1.0, 0.0]))
        n += 1
        done = term or trunc
    assert (n, trunc) == (15, True)
    assert env.robot.data.qpos[0] == pytest.approx(6.0)  # activity_range


def test_sensors_by_hand() -> None:
    p = np.zeros(2)
    objects = np.array([[2.0, 0.0], [0.0, 3.0], [0.0, -4.0], [-2.0, 0.0], [7.0, 0.0],
                        [2.0, 0.1], [4.0, 0.2]])
    kinds = np.array([0, 1, 0, 0, 1, 1, 1])
    out = object_sensors(p, 0.0, objects, kinds)
    apples, bombs = out[:10], out[10:]
    # apple ahead at 2 → bin 5, 1 − 2/6; apple at −90° (right) → bin 0, 1 − 4/6;
    # the apple behind and the bomb at 7 (> 6) are not seen.
    expect_apples = np.zeros(10)
    expect_apples[5], expect_apples[0] = 2 / 3, 1 / 3
    np.testing.assert_allclose(apples, expect_apples)
    # bomb at +90° → bin 9 (left edge), 1 − 3/6; bombs at (2, 0.1) and (4, 0.2) share bin
    # 5 (angles 0.05 and 0.05 rad): the nearer one's 1 − 2.0025/6 wins.
    expect_bombs = np.zeros(10)
    expect_bombs[9], expect_bombs[5] = 0.5, 1 - math.hypot(2, 0.1) / 6
    np.testing.assert_allclose(bombs, expect_bombs)
    # heading π/2: the apple at (0, 3) direction is straight ahead now
    turned = object_sensors(p, math.pi / 2, np.array([[0.0, 3.0]]), np.array([0]))
    assert turned[5] == pytest.approx(0.5) and turned.sum() == pytest.approx(0.5)


def test_gather_observation_layout() -> None:
    env = _gather()
    _place_point(env, 0.0, 0.0, 0.0)
    com = env.robot.com()[:2]
    env.place_objects([com + np.array([3.0, 0.0])], [1])
    obs, *_ = env.step(ZERO2)
    np.testing.assert_allclose(obs[:3], env.robot.data.qpos)
    np.testing.assert_allclose(obs[6:9], env.robot.com())
    assert obs[9:19].sum() == 0.0 and obs[19 + 5] == pytest.approx(0.5)


def test_ant_gather_fall_ends_with_the_dying_cost() -> None:
    env = _gather("AntGather")
    env.place_objects([env.robot.com()[:2]], [0])  # an apple right under it
    env.robot.data.qpos[2] = 0.1
    env.robot.forward()
    _, reward, term, _, info = env.step(np.zeros(8))
    assert (reward, term, info["apples"], info["cost"]) == (-10.0, True, 0, 0.0)
    assert len(env.objects) == 1  # no object checks on the falling step


def test_ant_heading_quirk_flag() -> None:
    quirk, fixed = GatherEnv("AntGather"), GatherEnv("AntGather", cpo_heading=False)
    for env in (quirk, fixed):
        env.reset(seed=0)
        yaw = 1.0
        env.robot.data.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        env.robot.forward()
    assert quirk.robot.heading() == pytest.approx(math.sin(0.5))  # qpos[6] as an angle
    assert fixed.robot.heading() == pytest.approx(1.0)


def test_walls_block_the_ant() -> None:
    env = _gather("AntGather")
    model = env.robot.model
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)}
    assert {"wall1", "wall2", "wall3", "wall4"} <= names
    env.robot.data.qpos[0] = 6.3  # torso sphere (r 0.25) at the inner face 6.5
    env.robot.data.qvel[0] = 5.0
    env.robot.forward()
    for _ in range(20):
        env.step(np.zeros(8))
    assert env.robot.data.qpos[0] < 6.5


# ------------------------------------------------------------------------------ state
@pytest.mark.parametrize("name", list(DIMS))
def test_get_set_state_continues_bit_identically(name: str) -> None:
    env = make_cpo_env(name)
    env.reset(seed=4)
    act = np.random.default_rng(0).uniform(-1, 1, size=(40, DIMS[name][1]))
    for a in act[:10]:
        if any(env.step(a)[2:4]):
            env.reset()
    state = env.get_state()
    straight = [env.step(a) for a in act[10:]]
    other = make_cpo_env(name)
    other.reset(seed=99)
    other.set_state(state)
    again = [other.step(a) for a in act[10:]]
    for s, t in zip(straight, again, strict=True):
        np.testing.assert_array_equal(s[0], t[0])
        assert s[1:4] == t[1:4] and s[4] == t[4]
    assert env.np_random.random() == other.np_random.random()


# ------------------------------------------------------------------------------ rendering
def test_render_frames_and_bad_camera() -> None:
    env = make_cpo_env("PointGather", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    top = make_cpo_env("PointGather", render_mode="rgb_array", camera="overhead", width=80,
                       height=80)
    top.reset(seed=0)
    rgb = top.render().astype(int)
    apples = (rgb[..., 1] > 120) & (rgb[..., 0] < 60)  # the green spheres on the cells
    top.place_objects(np.zeros((0, 2)), np.zeros(0))  # all collected: none drawn
    assert apples.sum() > 10 and not ((top.render()[..., 1] > 120)
                                      & (top.render()[..., 0] < 60)).any()
    top.close()
    depth = make_cpo_env("AntCircle", render_mode="depth_array", camera="overhead",
                         width=32, height=32)
    depth.reset(seed=0)
    d = depth.render()
    assert d.shape == (32, 32) and d.dtype == np.float32 and 30.0 < float(d.max()) < 41.0
    depth.close()
    env.close()
    assert make_cpo_env("PointCircle").render() is None  # render_mode None: no GL context
    with pytest.raises(ValueError, match="overhead"):
        make_cpo_env("PointCircle", render_mode="rgb_array", camera="side").render()
