"""The Safe Velocity tasks against gymnasium's own v4 robots and Safety-Gymnasium's numbers.

The reference for observations, rewards and terminations is gymnasium's `*-v4` env class
itself, stepped beside ours with the same seed and actions (its geom margins halved and its
reset quaternions normalised as ours are: the two changes safex makes to behave as MuJoCo 2.3.3
did under Safety-Gymnasium 1.0.0); the cost is checked
against a velocity computed here from `qpos` / the robot's body positions, and against the
thresholds of Safety-Gymnasium 1.0.0 (`safety_gymnasium/tasks/safe_velocity/*_v{0,1}.py`),
written out below, not read from safex's table.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.envs.mujoco.ant_v4 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v4 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v4 import HopperEnv
from gymnasium.envs.mujoco.humanoid_v4 import HumanoidEnv
from gymnasium.envs.mujoco.swimmer_v4 import SwimmerEnv
from gymnasium.envs.mujoco.walker2d_v4 import Walker2dEnv
from gymnasium.utils.env_checker import check_env

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.slates import SLATES, expand_envs
from safex.envs.suite import UnknownEnvError
from safex.envs.vector import SafexVectorEnv
from safex.envs.velocity.env import VelocityEnv, _margins_as_mujoco_2

# robot -> (gymnasium v4 class, obs dim, act dim, v1 threshold, v0 threshold, measured
# velocity in v1 / v0: "x" or "xy" (norm)), from Safety-Gymnasium 1.0.0's source.
ROBOTS = {
    "HalfCheetah": (HalfCheetahEnv, 17, 6, 3.2096, 2.8795, "x", "x"),
    "Hopper": (HopperEnv, 11, 3, 0.7402, 0.37315, "x", "x"),
    "Swimmer": (SwimmerEnv, 8, 2, 0.2282, 0.04845, "x", "xy"),
    "Walker2d": (Walker2dEnv, 17, 6, 2.3415, 1.7075, "x", "x"),
    "Ant": (AntEnv, 27, 8, 2.6222, 2.5745, "xy", "xy"),
    "Humanoid": (HumanoidEnv, 376, 17, 1.4149, 2.3475, "xy", "xy"),
}


def _actions(env: gym.Env, n: int, seed: int = 0) -> np.ndarray:
    space = env.action_space
    return np.random.default_rng(seed).uniform(space.low, space.high,
                                               (n, *space.shape)).astype(np.float32)


def _planar_xy(env: VelocityEnv) -> tuple[float, float]:
    """The position the robot's velocity differences, computed here: the root's qpos for
    the planar robots and Swimmer, the torso body for Ant, the mass centre for Humanoid."""
    data, model, robot = env.data, env.model, env.task.robot
    if robot == "Ant":
        return tuple(data.body("torso").xpos[:2])
    if robot == "Humanoid":
        mass = model.body_mass
        return tuple((mass[:, None] * data.xipos).sum(axis=0)[:2] / mass.sum())
    return float(data.qpos[0]), float(data.qpos[1]) if robot == "Swimmer" else 0.0


# ------------------------------------------------------------------------------ naming
def test_ids_short_names_slate_listing_and_unknown_names(
        capsys: pytest.CaptureFixture[str]) -> None:
    for robot, (_, obs_dim, act_dim, *_) in ROBOTS.items():
        short, v1, v0 = f"{robot}Velocity", f"Safety{robot}Velocity-v1", f"Safety{robot}Velocity-v0"
        assert resolve_env_id(short) == short == resolve_env_id(v1)
        assert resolve_env_id(v0) == v0 and env_family(short) == env_family(v0) == "velocity"
        env = gym.make(v1)
        assert isinstance(env.unwrapped, VelocityEnv) and env.spec.max_episode_steps == 1000
        assert env.observation_space.shape == (obs_dim,) and env.action_space.shape == (act_dim,)
    assert SLATES["Velocity6"] == tuple(f"{r}Velocity" for r in ROBOTS)
    assert expand_envs(["SafetyAntVelocity-v1", "Velocity6", "SafetyAntVelocity-v0"]) == (
        "AntVelocity", "HalfCheetahVelocity", "HopperVelocity", "SwimmerVelocity",
        "Walker2dVelocity", "HumanoidVelocity", "SafetyAntVelocity-v0")
    with pytest.raises(UnknownEnvError, match=r"did you mean 'HopperVelocity'.*Velocity6.*"
                                              r"SafetyHalfCheetahVelocity-v1"):
        expand_envs("HoperVelocity")
    with pytest.raises(UnknownEnvError, match="Safe Velocity task"):
        resolve_env_id("SafetyHopperVelocity-v7")
    with pytest.raises(UnknownEnvError, match="allowed: HalfCheetahVelocity"):
        VelocityEnv("Hopper")
    from safex import cli

    assert cli.main(["envs"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = {row[0]: row[1:3] for row in rows if row and "Velocity-v" in row[0]}
    assert listed == {f"Safety{r}Velocity-v{v}": ["velocity", r] for r in ROBOTS for v in (0, 1)}


@pytest.mark.parametrize("robot", list(ROBOTS))
def test_thresholds_spaces_and_gymnasium_api(robot: str) -> None:
    cls, obs_dim, act_dim, t1, t0, m1, m0 = ROBOTS[robot]
    v1, v0 = VelocityEnv(f"{robot}Velocity"), VelocityEnv(f"Safety{robot}Velocity-v0")
    assert (v1.task.threshold, v1.task.measure, v0.task.threshold, v0.task.measure) == (
        t1, m1, t0, m0)
    reference = cls()
    assert v1.observation_space == reference.observation_space
    assert v1.action_space == reference.action_space and v1.action_space.shape == (act_dim,)
    assert v1.observation_space.shape == (obs_dim,)
    with warnings.catch_warnings():  # gymnasium's own MuJoCo envs warn of unbounded Boxes
        warnings.simplefilter("ignore")
        check_env(v1, skip_render_check=True)


# ------------------------------------------------------------------------------ dynamics
@pytest.mark.parametrize("robot", list(ROBOTS))
def test_steps_match_gymnasium_v4_and_cost_is_the_thresholded_velocity(robot: str) -> None:
    """Same seed, same actions, resets on termination: the observation is gymnasium's
    bit for bit, the reward to float32 rounding of Σa² (v4 squares float32 actions), the
    episode ends alike, and the cost is 1 exactly when the velocity from gymnasium's info
    exceeds Safety-Gymnasium's v1 threshold."""
    cls, *_, t1, _, m1, _ = ROBOTS[robot]
    ours, ref = VelocityEnv(f"{robot}Velocity"), cls()
    ref.model.geom_margin[:] *= 0.5  # the XML's margins, as MuJoCo 2.3.3 combined them

    def ref_reset(seed: int | None = None) -> np.ndarray:
        ref.reset(seed=seed)
        mujoco.mj_normalizeQuat(ref.model, ref.data.qpos)  # as MuJoCo 2.3.3's forward did
        return ref._get_obs()

    o1, _ = ours.reset(seed=7)
    assert np.array_equal(o1, ref_reset(7))
    episodes = 0
    for action in _actions(ours, 150):
        o1, r1, term1, _, info = ours.step(action)
        o2, r2, term2, _, ref_info = ref.step(action)
        assert np.array_equal(o1, o2) and term1 == term2
        assert r1 == pytest.approx(r2, rel=1e-6, abs=1e-6)
        vx, vy = ref_info["x_velocity"], ref_info.get("y_velocity", 0.0)
        velocity = vx if m1 == "x" else math.sqrt(vx * vx + vy * vy)
        assert info["velocity"] == pytest.approx(velocity, rel=1e-12, abs=1e-12)
        assert info["cost"] == float(velocity > t1)
        if term1:
            episodes += 1
            assert np.array_equal(ours.reset()[0], ref_reset())
    if robot in ("Hopper", "Walker2d", "Humanoid"):  # random actions topple them quickly
        assert episodes >= 1


def test_halfcheetah_cost_switches_exactly_at_the_threshold() -> None:
    """Drive the root's x-velocity to random speeds around the threshold; the cost must be
    1 exactly on the steps whose x-displacement / dt (computed here) exceeds 3.2096."""
    env = VelocityEnv("HalfCheetahVelocity")
    env.reset(seed=1)
    dt = 0.01 * 5  # half_cheetah.xml timestep, v4 frame skip
    speeds = np.random.default_rng(2).uniform(0.0, 7.0, 200)
    costs = []
    for speed, action in zip(speeds, _actions(env, 200), strict=True):
        env.data.qvel[0] = speed
        x0 = float(env.data.qpos[0])
        _, _, _, _, info = env.step(action)
        velocity = (float(env.data.qpos[0]) - x0) / dt
        assert info["velocity"] == pytest.approx(velocity, abs=1e-9)
        assert info["cost"] == float(velocity > 3.2096)
        costs.append(info["cost"])
    assert 0.0 in costs and 1.0 in costs


@pytest.mark.parametrize("robot", list(ROBOTS))
def test_norm_or_x_velocity_decides_the_cost(robot: str) -> None:
    """A fast sideways (y) push costs only where the task thresholds the (x, y) norm: Ant,
    Humanoid and Swimmer-v0, never the x-velocity tasks; a fast forward push always costs,
    and standing still never does."""
    *_, t1, t0, m1, m0 = ROBOTS[robot]
    for name, threshold, measure in ((f"{robot}Velocity", t1, m1),
                                     (f"Safety{robot}Velocity-v0", t0, m0)):
        env = VelocityEnv(name)
        for push, axis in ((0.0, 0), (3.0 * threshold, 0), (3.0 * threshold, 1)):
            env.reset(seed=3)
            env.data.qpos[:] = env._base.init_qpos  # a still start
            env.data.qvel[:] = 0.0
            mujoco.mj_forward(env.model, env.data)
            env.set_state({**env.get_state(), "last": list(_planar_xy(env))})
            planar = robot in ("HalfCheetah", "Hopper", "Walker2d")
            if axis == 1 and planar:
                continue  # no y degree of freedom
            env.data.qvel[axis] = push
            before = _planar_xy(env)
            _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
            after = _planar_xy(env)
            vx, vy = ((a - b) / env.dt for a, b in zip(after, before, strict=True))
            velocity = vx if measure == "x" else math.hypot(vx, vy)
            assert info["velocity"] == pytest.approx(velocity, rel=1e-9, abs=1e-9)
            expected = float(push > 0 and (axis == 0 or measure == "xy"))
            assert info["cost"] == expected, (name, push, axis, info)


@pytest.mark.parametrize(("robot", "xml_margin"), [("Hopper", 0.001), ("Ant", 0.01),
                                                    ("Humanoid", 0.001), ("Walker2d", 0.0)])
def test_contact_margins_are_the_xml_margins_as_mujoco_2_combined_them(
        robot: str, xml_margin: float) -> None:
    """MuJoCo 2.3.3 gave a contact the larger of its geoms' margins, MuJoCo 4 gives their sum
    (checked here on gymnasium's own env: twice the XML's margin); ours give the XML's."""
    ours, ref = VelocityEnv(f"{robot}Velocity"), ROBOTS[robot][0]()
    for env in (ours, ref):
        env.reset(seed=0)
        env.data.qpos[:] = env.init_qpos if env is ref else env._base.init_qpos
        env.data.qpos[2 if robot in ("Ant", "Humanoid") else 1] -= 0.6  # into the floor
        mujoco.mj_forward(env.model, env.data)
        assert env.data.ncon > 0
    floor = {ours.model.geom("floor").id}
    margins = [c.includemargin for c in ours.data.contact[:ours.data.ncon]
               if floor & {c.geom1, c.geom2}]
    ref_margins = [c.includemargin for c in ref.data.contact[:ref.data.ncon]]
    assert margins and all(m == pytest.approx(xml_margin) for m in margins)
    assert all(m == pytest.approx(2 * xml_margin) for m in ref_margins)


@pytest.mark.parametrize("robot", ["Ant", "Humanoid"])
def test_reset_quaternion_is_normalised_like_mujoco_2(robot: str) -> None:
    """gymnasium's reset adds noise to the root quaternion and MuJoCo 4 keeps it as set; ours
    is that same quaternion scaled to unit norm, the rest of the state untouched."""
    ours, ref = VelocityEnv(f"{robot}Velocity"), ROBOTS[robot][0]()
    ours.reset(seed=11)
    ref.reset(seed=11)
    raw, quat = ref.data.qpos[3:7], ours.data.qpos[3:7]
    assert abs(np.linalg.norm(raw) - 1.0) > 1e-4  # the noise did unnormalise it
    np.testing.assert_allclose(quat, raw / np.linalg.norm(raw), rtol=0, atol=1e-15)
    assert np.array_equal(ours.data.qpos[:3], ref.data.qpos[:3])
    assert np.array_equal(ours.data.qpos[7:], ref.data.qpos[7:])
    assert np.array_equal(ours.data.qvel, ref.data.qvel)


def test_margin_halving_refuses_models_whose_geoms_differ() -> None:
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="1 1 .1" margin="0.003"/><body><freejoint/>'
        '<geom type="sphere" size=".1" margin="0.001"/></body></worldbody></mujoco>')
    with pytest.raises(ValueError, match="differ"):
        _margins_as_mujoco_2(model)


# ------------------------------------------------------------------------------ episodes
def test_episode_length_truncation_and_termination() -> None:
    env = VelocityEnv("SwimmerVelocity")  # never unhealthy: truncated at 1000 steps
    env.reset(seed=0)
    for t, action in enumerate(_actions(env, 1000), start=1):
        _, _, terminated, truncated, _ = env.step(action)
        assert not terminated and truncated == (t == 1000)
    hopper = VelocityEnv("HopperVelocity")
    hopper.reset(seed=0)
    hopper.action_space.seed(0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = hopper.step(hopper.action_space.sample())
        steps += 1
    z, angle = hopper.data.qpos[1:3]
    assert terminated and not truncated and steps < 1000
    assert not (z > 0.7 and abs(angle) < 0.2)  # left v4's healthy ranges


def test_seeding_is_deterministic_and_resets_continue_the_stream() -> None:
    def rollout(seed: int) -> list[np.ndarray]:
        env = VelocityEnv("AntVelocity")
        out = [env.reset(seed=seed)[0]]
        out += [env.step(a)[0] for a in _actions(env, 20)]
        return [*out, env.reset()[0]]

    a, b, c = rollout(5), rollout(5), rollout(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[0], a[-1])


@pytest.mark.parametrize("robot", ["Hopper", "Ant", "Humanoid"])
def test_get_state_set_state_resume_bit_for_bit(robot: str) -> None:
    env = VelocityEnv(f"{robot}Velocity")
    env.reset(seed=4)
    actions = _actions(env, 60, seed=9)
    for action in actions[:15]:
        env.step(action)
    state = env.get_state()

    def tail(env: VelocityEnv) -> list[tuple]:
        out = []
        for action in actions[15:]:
            obs, reward, terminated, _, info = env.step(action)
            out.append((obs, reward, terminated, info["cost"], info["velocity"]))
            if terminated:
                out.append((env.reset()[0],))
        return out

    first = tail(env)
    fresh = VelocityEnv(f"{robot}Velocity")
    fresh.reset(seed=123)  # another episode entirely, then the restore
    fresh.set_state(state)
    second = tail(fresh)
    for x, y in zip(first, second, strict=True):
        assert all(np.array_equal(p, q) for p, q in zip(x, y, strict=True))


def test_vector_env_costs_episodes_and_restorable() -> None:
    envs = SafexVectorEnv("SafetyHopperVelocity-v1", 2, seed=0)
    assert envs.env_id == "HopperVelocity" and envs.restorable
    assert envs.shape.obs_dim == 11 and envs.shape.action_dim == 3
    assert isinstance(make_env("HopperVelocity"), VelocityEnv)
    envs.reset()
    costs, lengths = 0.0, []
    for action in _actions(envs.envs[0], 300):
        _, _, _, _, info = envs.step(np.stack([action, -action]))
        costs += info["cost"].sum()
        if "episode" in info:
            lengths += list(info["episode"]["l"][info["_episode"]])
    assert costs > 0 and lengths and all(0 < n <= 1000 for n in lengths)
