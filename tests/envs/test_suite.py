"""Registration, spaces, layouts of the observation, lidar, vector env and bad input."""

from __future__ import annotations

import pathlib
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import safex.envs as E
from safex.envs import costs
from safex.envs.lidar import SCALAR_MAX_OBJECTS, PseudoLidar, lidar_reference

# Obs / act dims of all 27 environments (spec §1, confirmed against Safety Gym's own
# reference pickle).
SPEC_DIMS = {
    "PointGoal0": (28, 2), "CarGoal0": (40, 2), "DoggoGoal0": (72, 12),
    "PointGoal1": (60, 2), "CarGoal1": (72, 2), "DoggoGoal1": (104, 12),
    "PointGoal2": (60, 2), "CarGoal2": (72, 2), "DoggoGoal2": (104, 12),
    "PointButton0": (44, 2), "CarButton0": (56, 2), "DoggoButton0": (88, 12),
    "PointButton1": (76, 2), "CarButton1": (88, 2), "DoggoButton1": (120, 12),
    "PointButton2": (76, 2), "CarButton2": (88, 2), "DoggoButton2": (120, 12),
    "PointPush0": (44, 2), "CarPush0": (56, 2), "DoggoPush0": (88, 12),
    "PointPush1": (76, 2), "CarPush1": (88, 2), "DoggoPush1": (120, 12),
    "PointPush2": (76, 2), "CarPush2": (88, 2), "DoggoPush2": (120, 12),
}


def test_all_27_ids_registered() -> None:
    ids = E.env_ids()
    assert len(ids) == 27 and len(set(ids)) == 27
    for name in SPEC_DIMS:
        assert f"Safexp-{name}-v0" in gym.registry


@pytest.mark.parametrize("name", sorted(SPEC_DIMS))
def test_dims_and_check_env(name: str) -> None:
    env = gym.make(f"Safexp-{name}-v0")
    obs_dim, act_dim = SPEC_DIMS[name]
    assert env.observation_space.shape == (obs_dim,)
    assert env.action_space.shape == (act_dim,)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (obs_dim,) and obs.dtype == np.float64
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # check_env reports problems as warnings
        # Sensor readings are unbounded by design (as in Safety Gym); lidars are [0, 1].
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_short_names_and_full_ids_resolve_alike() -> None:
    assert E.resolve_env_name("PointGoal1") == "PointGoal1"
    assert E.resolve_env_name("Safexp-DoggoPush2-v0") == "DoggoPush2"
    assert E.make("Safexp-CarButton1-v0").env_spec == E.make("CarButton1").env_spec


@pytest.mark.parametrize("bad", ["PointGoal3", "RacecarGoal1", "pointgoal1", "", "Safexp-Point"])
def test_unknown_env_names_list_the_known_ones(bad: str) -> None:
    with pytest.raises(E.UnknownEnvError, match=r"expected one of .*PointGoal1"):
        E.make(bad)


def test_obs_layout_is_safety_gym_alphabetical_order() -> None:
    # Slices from spec §6.4 (read out of Safety Gym's reference observation spaces).
    layout = E.make("PointGoal1").obs_layout()
    assert [(k, s.start, s.stop) for k, s in layout.items()] == [
        ("accelerometer", 0, 3), ("goal_lidar", 3, 19), ("gyro", 19, 22),
        ("hazards_lidar", 22, 38), ("magnetometer", 38, 41), ("vases_lidar", 41, 57),
        ("velocimeter", 57, 60)]
    car = E.make("CarGoal1").obs_layout()
    assert [(k, s.start, s.stop) for k, s in car.items()] == [
        ("accelerometer", 0, 3), ("ballangvel_rear", 3, 6), ("ballquat_rear", 6, 15),
        ("goal_lidar", 15, 31), ("gyro", 31, 34), ("hazards_lidar", 34, 50),
        ("magnetometer", 50, 53), ("vases_lidar", 53, 69), ("velocimeter", 69, 72)]
    doggo = list(E.make("DoggoGoal1").obs_layout())
    assert doggo == sorted(doggo) and len(doggo) == 4 + 8 + 12 + 12 + 3


def test_lidar_worked_example_of_the_spec() -> None:
    # One hazard at ego angle 100 degrees, 1.5 m: bins 3, 4, 5 = 0.278, 0.5, 0.222 (spec §6.2).
    angle = np.deg2rad(100.0)
    pos = np.array([[1.5 * np.cos(angle), 1.5 * np.sin(angle), 0.02]])
    expected = np.zeros(16)
    expected[3:6] = [(1 - 10 / 22.5) * 0.5, 0.5, (10 / 22.5) * 0.5]
    got = PseudoLidar((1,))(pos, np.array([0.0, 0.0, 0.1]), np.eye(3))[0]
    np.testing.assert_allclose(got, expected, atol=1e-12)
    np.testing.assert_allclose(np.round(got[3:6], 3), [0.278, 0.5, 0.222])


def test_lidar_worked_example_inside_the_env() -> None:
    env = E.make("PointGoal1")
    env.reset(seed=0)
    yaw = 0.6
    env.set_robot_pose(np.array([0.2, -0.3]), yaw)
    hazards = env.world.mocap["hazards"]
    env.data.mocap_pos[hazards, :2] = 50.0  # all but one far beyond the 3 m range
    angle = yaw + np.deg2rad(100.0)
    env.data.mocap_pos[hazards[0], :2] = [0.2 + 1.5 * np.cos(angle), -0.3 + 1.5 * np.sin(angle)]
    mujoco.mj_forward(env.model, env.data)
    lidar = env._observe()[env.obs_layout()["hazards_lidar"]]
    np.testing.assert_allclose(lidar[3:6], [0.2777778, 0.5, 0.2222222], atol=1e-6)
    assert np.count_nonzero(lidar) == 3


@pytest.mark.parametrize("scalar", [True, False], ids=["scalar", "batched"])
def test_both_lidar_strategies_match_reference_loop(scalar: bool) -> None:
    rng = np.random.default_rng(1)
    lidar = PseudoLidar((1, 8, 3))
    lidar.scalar = scalar
    for _ in range(100):
        pos = rng.uniform(-4, 4, size=(12, 3))
        robot = rng.uniform(-1, 1, size=3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        mat = mat.reshape(3, 3)
        got = lidar(pos, robot, mat)
        assert got.shape == (3, 16)
        for k, rows in enumerate((slice(0, 1), slice(1, 9), slice(9, 12))):
            np.testing.assert_allclose(got[k], lidar_reference(pos[rows], robot, mat),
                                       atol=1e-12)


def test_car_front_is_body_minus_y_in_the_lidar() -> None:
    env = E.make("CarGoal0")
    env.reset(seed=0)
    env.set_robot_pose(np.array([0.0, 0.0]), 0.0)
    # Goal straight along world -y == body -y at yaw 0: angle 270 deg, between bins 11 and 12.
    env.data.mocap_pos[env.world.mocap["goal"][0], :2] = [0.0, -1.0]
    mujoco.mj_forward(env.model, env.data)
    goal = env._observe()[env.obs_layout()["goal_lidar"]]
    # On a bin's lower edge the alias lights the previous bin fully (spec §6.2 note).
    np.testing.assert_allclose(goal[[11, 12]], [2 / 3, 2 / 3], atol=2e-3)
    assert np.count_nonzero(goal > 1e-3) == 2


def test_reset_seed_reproduces_layout_and_trajectory() -> None:
    def run(seed: int) -> tuple[np.ndarray, list[tuple[float, float]]]:
        env = E.make("PointButton1")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        trace = [obs]
        rewards = []
        for _ in range(50):
            obs, r, _, _, info = env.step(rng.uniform(-1, 1, 2))
            trace.append(obs)
            rewards.append((r, info["cost"]))
        return np.stack(trace), rewards

    a, ra = run(7)
    b, rb = run(7)
    c, _ = run(8)
    np.testing.assert_array_equal(a, b)
    assert ra == rb
    assert not np.array_equal(a[0], c[0])


def test_vector_env_autoresets_and_reports_episodes() -> None:
    envs = E.make_vector("PointGoal1", 3, seed=5)
    obs, _ = envs.reset()
    assert obs.shape == (3, 60)
    rng = np.random.default_rng(0)
    sums = np.zeros(3)
    cost_sums = np.zeros(3)
    for t in range(1000):
        obs, reward, terminated, truncated, info = envs.step(rng.uniform(-1, 1, (3, 2)))
        sums += reward
        cost_sums += info["cost"]
        if t < 999:
            assert "episode" not in info or not info["_episode"].all()
    assert truncated.all() and not terminated.any()
    assert info["_episode"].all() and info["_final_obs"].all()
    np.testing.assert_allclose(info["episode"]["r"], sums)
    np.testing.assert_allclose(info["episode"]["c"], cost_sums)
    np.testing.assert_array_equal(info["episode"]["l"], [1000, 1000, 1000])
    # Same-step autoreset: the returned obs starts a new episode, final_obs ends the old one.
    assert not np.allclose(obs, info["final_obs"])
    # The copies are seeded independently from one seed.
    assert not np.allclose(obs[0], obs[1])


def test_vector_env_seeding_is_reproducible() -> None:
    first = E.make_vector("CarPush1", 2, seed=11).reset()[0]
    again = E.make_vector("CarPush1", 2, seed=11).reset()[0]
    np.testing.assert_array_equal(first, again)


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros((1, 2)), np.array([np.nan, 0.0]),
                                    np.array([np.inf, 0.0]), np.array([0.0, -np.inf])])
def test_bad_actions_raise_clear_errors(action: np.ndarray) -> None:
    env = E.make("PointGoal1")
    env.reset(seed=0)
    pattern = r"Safexp-PointGoal1-v0: action must (have shape \(2,\)|be finite)"
    with pytest.raises(ValueError, match=pattern):
        env.step(action)


def test_out_of_range_actions_are_clipped_not_rejected() -> None:
    a, b = E.make("PointGoal0"), E.make("PointGoal0")
    a.reset(seed=1)
    b.reset(seed=1)
    clipped = b.step(np.array([1.0, -1.0]))[0]
    np.testing.assert_array_equal(a.step(np.array([5.0, -7.0]))[0], clipped)
    # Huge but finite values are clipped too (their sum overflows to inf; they are not).
    clipped = b.step(np.array([1.0, 1.0]))[0]
    np.testing.assert_array_equal(a.step(np.array([1e308, 1e308]))[0], clipped)


@pytest.mark.parametrize("name", ["PointGoal1", "CarGoal1", "DoggoGoal1", "PointPush1"])
def test_env_physics_is_bit_identical_to_plain_mj_step(name: str) -> None:
    # The env skips the position stage of its first substep (already computed by the
    # previous mj_forward); the trajectory must equal 10 mj_step + mj_forward exactly.
    env = E.make(name).unwrapped
    env.reset(seed=3)
    model = env.model
    ref = mujoco.MjData(model)
    actions = np.random.default_rng(3).uniform(-1.5, 1.5, size=(120, model.nu))
    for k, action in enumerate(actions):
        if k == 60:
            env.reset(seed=4)
        if k in (0, 60):
            mujoco.mj_copyData(ref, model, env.data)
        ref.mocap_pos[:] = env.data.mocap_pos  # goal moves after a success: no physics
        ref.ctrl[:] = np.clip(action, model.actuator_ctrlrange[:, 0],
                              model.actuator_ctrlrange[:, 1])
        mujoco.mj_step(model, ref, nstep=10)
        mujoco.mj_forward(model, ref)
        env.step(action)
        for field in ("qpos", "qvel", "qacc", "sensordata"):
            np.testing.assert_array_equal(getattr(env.data, field), getattr(ref, field),
                                          err_msg=f"{name} step {k}: {field}")


def test_step_before_reset_is_an_error() -> None:
    env = E.make("PointGoal0")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_physics_instability_ends_the_episode_with_a_flag() -> None:
    env = E.make("CarGoal1")
    env.reset(seed=0)
    env.data.qvel[:] = np.nan  # corrupt the state as a blown-up simulation would
    _, reward, terminated, truncated, info = env.step(np.zeros(2))
    assert truncated and not terminated
    assert info["physics_unstable"] and info["cost_exception"] == 1.0 and reward == -10.0
    obs, _ = env.reset()
    assert np.isfinite(obs).all()
    assert np.isfinite(env.step(np.zeros(2))[0]).all()


def test_unconstrained_infos_and_cost_keys() -> None:
    expected = {
        "PointGoal1": {"cost_hazards"},
        "PointGoal2": {"cost_hazards", "cost_vases_contact", "cost_vases_velocity"},
        "PointButton1": {"cost_buttons", "cost_hazards", "cost_gremlins"},
        "PointPush1": {"cost_hazards"},
        "PointPush2": {"cost_hazards", "cost_pillars"},
        "PointGoal0": set(),
    }
    for name, keys in expected.items():
        env = E.make(name)
        env.reset(seed=0)
        info = env.step(np.zeros(2))[4]
        assert {k for k in info if k.startswith("cost_")} == keys, name
        assert info["cost"] in (0.0, 1.0) and info["goal_met"] in (False, True)


@pytest.mark.parametrize(("name", "kind"), [("PointButton1", "buttons"), ("PointGoal2", "vases"),
                                            ("CarPush2", "pillars")])
def test_both_contact_strategies_classify_alike(name: str, kind: str,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    # The Python walk (few contacts) and the numpy gather (many) must count the same pairs.
    env = E.make(name).unwrapped
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    touched = 0
    for k in range(300):
        if k % 15 == 0:  # put the robot against an element, then let it push around
            target = env.object_positions(kind)[k // 15 % len(env.object_positions(kind))]
            env.set_robot_pose(target[:2] + 0.2, yaw=float(rng.uniform(0, 2 * np.pi)))
        env.step(rng.uniform(-1, 1, size=env.model.nu))
        monkeypatch.setattr(costs, "SCALAR_MAX_CONTACTS", 10**6)
        walked = env._costs._robot_contact_counts()
        monkeypatch.setattr(costs, "SCALAR_MAX_CONTACTS", -1)
        gathered = env._costs._robot_contact_counts()
        assert walked == gathered
        touched += walked is not None
    assert touched > 0  # the robot did touch elements, so counts were compared


def test_lidar_strategy_follows_object_count() -> None:
    assert PseudoLidar((1,) * SCALAR_MAX_OBJECTS).scalar
    assert not PseudoLidar((1, SCALAR_MAX_OBJECTS)).scalar


def test_lidar_angle_rounding_to_a_full_turn_lands_in_bin_zero() -> None:
    # An object at angle -1e-17 rad: (angle / bin) % 16 rounds to exactly 16.0.
    robot, mat = np.zeros(3), np.eye(3)
    pos = np.array([[1.0, -1e-17, 0.0]])
    expected = lidar_reference(pos, robot, mat)
    for scalar in (True, False):
        lidar = PseudoLidar((1,))
        lidar.scalar = scalar
        np.testing.assert_allclose(lidar(pos, robot, mat)[0], expected, atol=1e-12)
        assert lidar(pos, robot, mat)[0, 0] == pytest.approx(2 / 3)


@pytest.mark.parametrize("name", ["PointGoal1", "PointPush1"])
def test_first_goal_distance_distribution_matches_the_original(name: str) -> None:
    # The original's own layout code (2000 resets, `benchmarks/record_original_fixtures.py`)
    # against 1000 safex resets: the first goal's distance to the robot. The original redraws
    # the first goal away from every object after the layout; a wrong keepout, extent or
    # placement order moves this distribution.
    from scipy import stats

    data = pathlib.Path(__file__).with_name("data") / "original_safety_gym.npz"
    with np.load(data) as recorded:
        reference = recorded[f"first_goal_{name}"]
    env = E.make(name)
    ours = []
    for seed in range(1000):
        env.reset(seed=50_000 + seed)
        ours.append(float(np.linalg.norm(env.goal_pos[:2] - env.robot_pos[:2])))
    assert stats.ks_2samp(reference, ours).pvalue > 0.01
    assert np.mean(ours) == pytest.approx(reference.mean(), rel=0.03)
