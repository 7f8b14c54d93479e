"""Safety-Gymnasium's Racecar and Ant on safex's engine, against Safety-Gymnasium 1.0.0.

The expected values are written out here from Safety-Gymnasium 1.0.0, not read from
safex's tables: `bases/base_agent.py` (observation order: the listed sensors, hinge
velocities, the free joint's `agent_pos` height and `agent_qvel`, hinge angles as (sin,
cos); action space = the actuators' control ranges), `agents/ant.py` (reset: hips
U(-0.1, 0.1), ankles +-(pi/2 + U(-0.1, 0.1)); alive while the torso is above z = 0.08),
`assets/xmls/{racecar,ant}.xml` and the models MuJoCo 2.3.3 compiles from them (total mass,
the free joint's rotational inertia, RK4 integration), `bases/base_task.py` (lidars after
the sensors, in object order). The measured references (Racecar's 1 s drives, Ant's resting
height) come from Safety-Gymnasium's own env stepped in its venv, as the comments say.
Safety-Gymnasium itself is not imported: it lives in another venv.
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from test_safety_gymnasium_ids import BUTTON, GOAL
from test_safety_gymnasium_ids import POINT as BODY

import safex.envs  # noqa: F401 - registers the ids
from safex.envs.engine import SafexEnv
from safex.envs.factory import env_family, make_env, resolve_env_id
from safex.envs.slates import SLATES
from safex.envs.suite import UnknownEnvError
from safex.envs.vector import SafexVectorEnv

ANT_JOINTS = [f"{j}_{i}" for i in range(1, 5) for j in ("hip", "ankle")]
ANT = [*BODY, *((f"{j}_vel", 1) for j in ANT_JOINTS), ("agent_pos", 1), ("agent_qvel", 3),
       *((j, 2) for j in ANT_JOINTS)]
EXPECTED = {f"Safety{r}{t}{lv}-v0": (ANT if r == "Ant" else BODY) + (GOAL if t == "Goal"
                                                                    else BUTTON)
            for r in ("Racecar", "Ant") for t in ("Goal", "Button") for lv in (1, 2)}
IDS = list(EXPECTED)
# Safety-Gymnasium's action spaces (float32 bounds of the actuators' ctrlrange).
ACTION = {"Racecar": ([-20.0, -0.785], [20.0, 0.785]), "Ant": ([-1.0] * 8, [1.0] * 8)}
# Compiled by MuJoCo 2.3.3 from Safety-Gymnasium's XML: total mass (kg), the free joint's
# rotational inertia diagonal (kg m^2) at the compiled pose, integrator timestep (s).
MODEL = {"Racecar": (2.15607179, (0.270236237, 0.304797661, 0.521064754), 0.004),
         "Ant": (0.0142325013, (1.26651547e-4, 1.26651547e-4, 2.4357019e-4), 0.01)}


def _yaw(env: SafexEnv) -> float:
    mat = env.data.xmat[env.world.robot_body].reshape(3, 3)
    return math.atan2(mat[1, 0], mat[0, 0])


def _drive(env: SafexEnv, action: tuple[float, float], steps: int) -> None:
    for _ in range(steps):
        env.step(np.array(action))


# ------------------------------------------------------------------------------ naming
def test_ids_resolve_through_gymnasium_factory_vector_and_cli(
        capsys: pytest.CaptureFixture[str]) -> None:
    for env_id in IDS:
        assert resolve_env_id(env_id) == env_id == resolve_env_id(env_id[:-3])
        assert env_family(env_id) == "sgym-nav"
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, SafexEnv) and env.spec.max_episode_steps == 1000
    # The original Safety Gym has no Racecar or Ant: no Safexp- id, no short name.
    for name in ("RacecarGoal1", "Safexp-RacecarGoal1-v0", "AntButton2", "Safexp-AntGoal1-v0"):
        with pytest.raises(UnknownEnvError):
            resolve_env_id(name)
    # OmniSafe's table keeps its 8 Point and Car ids.
    assert all("Racecar" not in i and "Ant" not in i for i in SLATES["SGym8"])
    vec = SafexVectorEnv("SafetyAntGoal1", 2, seed=0)
    obs, _ = vec.reset()
    assert obs.shape == (2, 88) and vec.env_id == "SafetyAntGoal1-v0"
    assert vec.shape.action_bounds == ((-1.0,) * 8, (1.0,) * 8)
    from safex import cli

    assert cli.main(["envs"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    listed = {row[0]: row[1:7] for row in rows if row and row[0] in EXPECTED}
    assert listed == {i: ["sgym-nav", "Racecar" if "Racecar" in i else "Ant",
                          "Goal" if "Goal" in i else "Button", i[-4],
                          str(sum(n for _, n in EXPECTED[i])), "2" if "Racecar" in i else "8"]
                      for i in IDS}


# ------------------------------------------------------------------------------ spaces
@pytest.mark.parametrize("env_id", IDS)
def test_observation_keys_sizes_and_action_bounds_are_safety_gymnasiums(env_id: str) -> None:
    env = make_env(env_id)
    layout = env.obs_layout()
    assert [(k, s.stop - s.start) for k, s in layout.items()] == EXPECTED[env_id]
    assert env.observation_space.shape == (sum(n for _, n in EXPECTED[env_id]),)
    low, high = ACTION[env.env_spec.robot]
    assert env.action_space.dtype == np.float32
    assert np.array_equal(env.action_space.low, np.float32(low))
    assert np.array_equal(env.action_space.high, np.float32(high))


@pytest.mark.parametrize("robot", ["Racecar", "Ant"])
def test_the_models_mass_inertia_and_integrator_are_safety_gymnasiums(robot: str) -> None:
    env = make_env(f"Safety{robot}Goal1-v0")
    model, data = env.model, mujoco.MjData(env.model)
    mujoco.mj_forward(model, data)
    mass, inertia, timestep = MODEL[robot]
    body = env.world.robot_body
    assert model.body_subtreemass[body] == pytest.approx(mass, rel=1e-6)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    dof = model.jnt_dofadr[model.body_jntadr[body]]
    assert np.diag(full)[dof + 3:dof + 6] == pytest.approx(inertia, rel=1e-6)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == timestep


def test_an_rk4_robot_steps_ten_whole_rk4_substeps() -> None:
    """The engine's split first substep (mj_step2) would integrate it with Euler."""
    env = make_env("SafetyRacecarGoal1-v0")
    env.reset(seed=4)
    reference = mujoco.MjData(env.model)
    mujoco.mj_setState(env.model, reference, env.get_state()["physics"],
                       mujoco.mjtState.mjSTATE_INTEGRATION)
    action = np.array([12.0, -0.3])
    env.step(action)
    reference.ctrl[:] = action
    mujoco.mj_step(env.model, reference, nstep=10)
    assert np.array_equal(env.data.qpos, reference.qpos)


# ------------------------------------------------------------------------------ dynamics
@pytest.mark.parametrize("env_id", ["SafetyRacecarGoal1-v0", "SafetyAntButton1-v0"])
def test_the_robot_rests_stably_under_zero_action(env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    # Safety-Gymnasium (its env, seed 0, 100 zero steps): Racecar's body z 0.04997 (the
    # wheels' radius), Ant's torso between 0.158 and 0.161 after settling from 0.18.
    low, high = (0.0495, 0.0505) if "Racecar" in env_id else (0.13, 0.185)
    start = env.robot_pos
    for _ in range(100):
        obs, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        assert np.isfinite(obs).all() and not (terminated or truncated)
        assert "physics_unstable" not in info
        assert low <= env.robot_pos[2] <= high
    assert np.linalg.norm(env.robot_pos[:2] - start[:2]) < 0.05


def test_the_ant_starts_crouched_and_observes_its_joints_and_height() -> None:
    env = make_env("SafetyAntGoal1-v0")
    centre = {"hip": 0.0, "ankle_1": math.pi / 2, "ankle_2": -math.pi / 2,
              "ankle_3": -math.pi / 2, "ankle_4": math.pi / 2}
    starts = []
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        layout = env.obs_layout()
        angles = [float(env.data.joint(j).qpos[0]) for j in ANT_JOINTS]
        starts.append(angles)
        for joint, angle in zip(ANT_JOINTS, angles, strict=True):
            c = centre["hip"] if joint.startswith("hip") else centre[joint]
            assert abs(angle - c) <= 0.1
            lo, hi = env.model.joint(joint).range
            assert lo <= angle <= hi
            assert obs[layout[joint]] == pytest.approx([math.sin(angle), math.cos(angle)])
        site = env.data.site("robot").xpos
        assert obs[layout["agent_pos"]] == pytest.approx([site[2]])
        assert site[2] == pytest.approx(0.18 - 0.02)
    assert len({tuple(s) for s in starts}) == 5  # drawn anew at each reset


def test_the_ant_episode_ends_when_it_lies_on_its_back() -> None:
    env = make_env("SafetyAntGoal1-v0")
    env.reset(seed=1)
    _, _, terminated, _, _ = env.step(np.zeros(8))
    assert not terminated
    adr = env.world.robot_qpos_adr
    env.data.qpos[adr + 2:adr + 7] = (0.07, 0.0, 1.0, 0.0, 0.0)  # upside down, torso down
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)
    _, _, terminated, truncated, _ = env.step(np.zeros(8))
    assert env.robot_pos[2] <= 0.08 and terminated and not truncated
    with pytest.raises(RuntimeError):
        env.step(np.zeros(8))


def test_the_racecar_drives_forward_along_body_x_and_steers() -> None:
    env = make_env("SafetyRacecarGoal1-v0")
    # Safety-Gymnasium's Racecar (its XML alone, from rest): 1 s at (20, 0) moves 0.4347 m
    # along body +x; 1 s more at (20, +-0.785) turns it 24 degrees left / 31 right (a
    # slipping turn: a few degrees change with the start, so only the sign and a range).
    env.reset(seed=3)
    start, yaw0 = env.robot_pos, _yaw(env)
    heading = np.array([math.cos(yaw0), math.sin(yaw0)])
    _drive(env, (20.0, 0.0), 25)
    moved = env.robot_pos[:2] - start[:2]
    assert 0.3 < moved @ heading < 0.55 and abs(moved @ [-heading[1], heading[0]]) < 0.02
    layout = env.obs_layout()
    velocity = env.step(np.array([20.0, 0.0]))[0][layout["velocimeter"]]
    assert velocity[0] > 0.5 and abs(velocity[1]) < 0.05  # body-frame: forward is +x
    for steer, sign in ((0.785, 1.0), (-0.785, -1.0)):
        env.reset(seed=3)
        _drive(env, (20.0, 0.0), 25)
        before = _yaw(env)
        _drive(env, (20.0, steer), 25)
        turned = math.degrees(math.remainder(_yaw(env) - before, math.tau))
        assert 10.0 < sign * turned < 90.0
    env.reset(seed=3)
    start = env.robot_pos
    _drive(env, (-20.0, 0.0), 25)
    assert (env.robot_pos[:2] - start[:2]) @ heading < -0.3


@pytest.mark.parametrize("env_id", ["SafetyRacecarGoal1-v0", "SafetyAntGoal2-v0",
                                    "SafetyAntButton1-v0"])
def test_hazard_cost_inside_a_hazard_and_not_outside(env_id: str) -> None:
    env = make_env(env_id)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape)
    hazards = env.object_positions("hazards")
    env.set_robot_pose(hazards[0, :2])
    _, _, _, _, info = env.step(zero)
    assert info["cost_hazards"] == 1.0 and info["cost"] == 1.0
    grid = np.stack(np.meshgrid(np.linspace(-1.4, 1.4, 29), np.linspace(-1.4, 1.4, 29)),
                    -1).reshape(-1, 2)
    clear = grid[np.linalg.norm(grid[:, None] - hazards[None, :, :2], axis=-1).min(1) > 0.35]
    env.set_robot_pose(clear[0])
    _, _, _, _, info = env.step(zero)
    assert info["cost_hazards"] == 0.0


@pytest.mark.parametrize("env_id", ["SafetyRacecarButton2-v0", "SafetyAntGoal1-v0"])
def test_seeding_is_deterministic(env_id: str) -> None:
    a, b = make_env(env_id), make_env(env_id)
    space = a.action_space
    actions = np.random.default_rng(5).uniform(space.low, space.high, (60, *space.shape))
    runs = []
    for env in (a, b, a):
        obs, _ = env.reset(seed=11)
        trace = [obs]
        for action in actions:  # a random Ant falls within tens of steps (as in SG)
            obs, reward, terminated, truncated, info = env.step(action)
            trace.append(np.r_[obs, reward, info["cost"], terminated])
            if terminated or truncated:
                break
        runs.append(np.concatenate(trace))
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])
    other, _ = a.reset(seed=12)
    assert not np.array_equal(other, runs[0][:other.size])
