"""Robot models against the numbers of the Safety Gym spec (§2.1-2.3, §3, §8.4).

Every physics check steps 10 ``mj_step`` per control step, like the env does, so a wrong
gear, damping, force range, mass or geometry moves the measured value out of tolerance.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from safex.envs.robots import ROBOTS, RobotSpec, load_robot_model

NAMES = ("Point", "Car", "Doggo")
OBS_SIZE = {"Point": 12, "Car": 24, "Doggo": 56}
ACT_DIM = {"Point": 2, "Car": 2, "Doggo": 12}
MASS = {"Point": 0.00519, "Car": 0.03044, "Doggo": 0.03762}  # Doggo: as MuJoCo 2.1 compiled it
TIMESTEP = {"Point": 0.002, "Car": 0.004, "Doggo": 0.01}
INIT_Z = {"Point": 0.1, "Car": 0.1, "Doggo": 0.22}
FRAMESKIP = 10

DOGGO_ACTUATED = (
    *(f"hip_{i}_z" for i in range(1, 5)),
    *(f"hip_{i}_y" for i in range(1, 5)),
    *(f"ankle_{i}" for i in range(1, 5)),
)


@pytest.fixture(scope="module", params=NAMES)
def robot(request: pytest.FixtureRequest) -> tuple[RobotSpec, mujoco.MjModel]:
    return ROBOTS[request.param], load_robot_model(request.param)


def _run(model: mujoco.MjModel, ctrl: tuple[float, ...], seconds: float) -> mujoco.MjData:
    """Hold ``ctrl`` for ``seconds`` of sim time, stepping in 10-substep control steps."""
    data = mujoco.MjData(model)
    data.ctrl[:] = ctrl
    for _ in range(round(seconds / (model.opt.timestep * FRAMESKIP))):
        mujoco.mj_step(model, data, nstep=FRAMESKIP)
    mujoco.mj_forward(model, data)
    return data


def _sensor(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    return data.sensor(name).data.copy()


# ---------------------------------------------------------------- static structure


def test_catalogue_keys_and_spec_fields() -> None:
    assert set(NAMES) <= set(ROBOTS)  # Racecar and Ant: tests/envs/test_racecar_ant.py
    for name, spec in ((n, ROBOTS[n]) for n in NAMES):
        assert spec.name == name
        assert spec.act_dim == ACT_DIM[name]
        assert spec.obs_size == OBS_SIZE[name]
        assert spec.timestep == TIMESTEP[name]
        assert spec.init_z == INIT_Z[name]
        assert spec.free_joint == (name != "Point")
        assert spec.xml_path.is_file()
        keys = [s.key for s in spec.sensors]
        assert keys == sorted(keys), "Safety Gym flattens in sorted-key order"
        assert len(set(keys)) == len(keys)


def test_unknown_robot_raises() -> None:
    with pytest.raises(KeyError):
        load_robot_model("Hexapod")


def test_model_matches_spec(robot: tuple[RobotSpec, mujoco.MjModel]) -> None:
    spec, model = robot
    assert model.nu == spec.act_dim
    assert model.opt.timestep == pytest.approx(spec.timestep)
    assert float(model.body_subtreemass[model.body("robot").id]) == pytest.approx(
        MASS[spec.name], rel=0.01
    )
    assert float(model.body_mass.sum()) == pytest.approx(MASS[spec.name], rel=0.01)
    assert model.body_pos[model.body("robot").id][2] == pytest.approx(spec.init_z)
    assert np.all(model.geom_condim == 6)
    assert model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    np.testing.assert_allclose(model.geom("floor").size, [3.5, 3.5, 0.1])
    # Everything but the engine timestep is MuJoCo default (spec §2.2).
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])
    np.testing.assert_allclose(model.opt.magnetic, [0, -0.5, 0])
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    np.testing.assert_allclose(model.actuator_ctrlrange, np.tile([-1.0, 1.0], (model.nu, 1)))
    assert np.all(model.actuator_ctrllimited == 1)
    assert model.site("robot").bodyid[0] == model.body("robot").id
    np.testing.assert_allclose(model.site("robot").pos, 0.0)


def test_sensor_keys_and_sizes(robot: tuple[RobotSpec, mujoco.MjModel]) -> None:
    spec, model = robot
    model_sensors = {model.sensor(i).name for i in range(model.nsensor)}
    assert {s.key for s in spec.sensors} <= model_sensors
    total = 0
    for obs in spec.sensors:
        sensor = model.sensor(obs.key)
        dim = int(sensor.dim[0])
        if obs.transform == "raw":
            assert obs.size == dim
        elif obs.transform == "quat_to_mat":
            assert sensor.type[0] == mujoco.mjtSensor.mjSENS_BALLQUAT
            assert (dim, obs.size) == (4, 9)
        else:
            assert sensor.type[0] == mujoco.mjtSensor.mjSENS_JOINTPOS
            assert (dim, obs.size) == (1, 2)
        total += obs.size
    assert total == OBS_SIZE[spec.name]
    for key in ("accelerometer", "velocimeter", "gyro", "magnetometer"):
        assert model.sensor(key).objid[0] == model.site("robot").id


def test_point_joints_and_actuators() -> None:
    model = load_robot_model("Point")
    assert (model.nq, model.nv) == (3, 3)
    assert [model.joint(i).name for i in range(model.njnt)] == ["x", "y", "z"]
    assert list(model.jnt_type) == [
        mujoco.mjtJoint.mjJNT_SLIDE,
        mujoco.mjtJoint.mjJNT_SLIDE,
        mujoco.mjtJoint.mjJNT_HINGE,
    ]
    np.testing.assert_allclose(model.dof_damping, [0.01, 0.01, 0.005])
    np.testing.assert_allclose(model.geom("robot").friction, [1, 0.01, 0.01])
    np.testing.assert_allclose(model.geom("floor").friction, [1, 0.005, 0.0001])
    np.testing.assert_allclose(model.actuator_gear[0], [0.3, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(model.actuator_forcerange, [[-0.05, 0.05]] * 2)
    assert model.actuator_trntype[0] == mujoco.mjtTrn.mjTRN_SITE
    assert model.actuator_trnid[0, 0] == model.site("robot").id
    # Velocity servo on the yaw hinge: force = kv * (ctrl - gear * omega), kv = 1.
    assert model.actuator_trnid[1, 0] == model.joint("z").id
    assert model.actuator_gear[1, 0] == pytest.approx(0.3)
    assert model.actuator_gainprm[1, 0] == pytest.approx(1.0)
    assert model.actuator_biasprm[1, 2] == pytest.approx(-1.0)


def test_car_structure() -> None:
    model = load_robot_model("Car")
    assert (model.nq, model.nv) == (13, 11)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.joint(0).name == "robot"
    assert model.dof_damping[:6].sum() == 0.0
    np.testing.assert_allclose(model.dof_damping[6:], 0.001)
    assert [model.actuator(i).name for i in range(model.nu)] == ["left", "right"]
    np.testing.assert_allclose(model.actuator_forcerange, [[-0.02, 0.02]] * 2)
    np.testing.assert_allclose(model.actuator_gear[:, 0], 1.0)
    assert model.sensor("ballquat_rear").objid[0] == model.joint("rear").id
    assert model.jnt_type[model.joint("rear").id] == mujoco.mjtJoint.mjJNT_BALL


def test_doggo_structure() -> None:
    model = load_robot_model("Doggo")
    assert (model.nq, model.nv) == (20, 19)
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert model.joint(0).name == "robot"
    hinges = [model.joint(i).name for i in range(1, model.njnt)]
    assert sorted(hinges) == sorted((*DOGGO_ACTUATED, "waist_x"))
    assert [model.actuator(i).name for i in range(model.nu)] == list(DOGGO_ACTUATED)
    for i, joint in enumerate(DOGGO_ACTUATED):
        assert model.actuator_trnid[i, 0] == model.joint(joint).id
    np.testing.assert_allclose(model.actuator_gear[:, 0], 0.0125)
    assert not model.actuator_forcelimited.any()
    assert np.all(model.jnt_limited[1:] == 1)
    np.testing.assert_allclose(model.jnt_stiffness[1:], 0.01)
    np.testing.assert_allclose(model.dof_damping, 0.0)
    assert not any("waist" in model.sensor(i).name for i in range(model.nsensor))

    deg = np.radians
    for i in range(1, 5):
        left, front = i in (1, 2), i in (1, 4)
        z, y, knee = (model.joint(f"{p}") for p in (f"hip_{i}_z", f"hip_{i}_y", f"ankle_{i}"))
        np.testing.assert_allclose(z.axis, [0, 0, 1 if left else -1])
        np.testing.assert_allclose(y.axis, [0, 1, 0])
        np.testing.assert_allclose(knee.axis, [-0.5 if left else 0.5, 0.866, 0], atol=1e-3)
        np.testing.assert_allclose(z.range, deg([-10, 30]))
        np.testing.assert_allclose(y.range, deg([-75, 15] if front else [0, 135]))
        np.testing.assert_allclose(knee.range, deg([-75, 0]))
        assert model.qpos_spring[y.qposadr[0]] == pytest.approx(deg(-10 if front else 0))
        assert model.qpos_spring[knee.qposadr[0]] == pytest.approx(deg(-20))
        assert model.qpos_spring[z.qposadr[0]] == 0.0
        # Front legs hang off the torso, back legs off the rear body behind the waist.
        parent = model.body(model.body(z.bodyid[0]).parentid[0]).name
        assert parent == ("robot" if front else "rear")
        for s in "ab":
            site = model.site(f"ankle_{i}{s}")
            np.testing.assert_allclose(site.size[0], 0.036)
            assert model.sensor(f"touch_ankle_{i}{s}").objid[0] == site.id
    np.testing.assert_allclose(model.joint("waist_x").range, deg([-30, 30]))
    np.testing.assert_allclose(model.joint("waist_x").axis, [1, 0, 0])


def test_appended_scene_geom_inherits_only_top_defaults(
    robot: tuple[RobotSpec, mujoco.MjModel],
) -> None:
    """The world builder appends geoms to <worldbody>: they must get condim 6 and the default
    friction, but none of the robot's class defaults (density, size, type)."""
    spec, _ = robot
    tree = ET.parse(spec.xml_path)
    worldbody = tree.getroot().find("worldbody")
    assert worldbody is not None
    ET.SubElement(worldbody, "geom", name="pillar", type="box", size="0.1 0.1 0.1", pos="1 1 0.1")
    body = ET.SubElement(worldbody, "body", name="box", pos="-1 -1 0.1")
    ET.SubElement(body, "freejoint", name="box")
    ET.SubElement(body, "geom", name="box", type="box", size="0.1 0.1 0.1")
    model = mujoco.MjModel.from_xml_string(ET.tostring(tree.getroot(), encoding="unicode"))
    for name in ("pillar", "box"):
        geom = model.geom(name)
        assert geom.condim[0] == 6
        np.testing.assert_allclose(geom.friction, [1, 0.005, 0.0001])
    assert float(model.body("box").mass[0]) == pytest.approx(1000 * 0.2**3)  # MuJoCo density


# ---------------------------------------------------------------- physics (spec §8.4)


def test_point_terminal_speed() -> None:
    model = load_robot_model("Point")
    data = _run(model, (1.0, 0.0), 4.0)
    vel = _sensor(model, data, "velocimeter")  # body frame
    assert vel[0] == pytest.approx(1.50, abs=0.02)
    assert abs(vel[1]) < 0.01
    # First-order spin-up with time constant mass / damping = 0.519 s.
    tau = 0.00519 / 0.01
    assert data.qpos[0] == pytest.approx(1.5 * (4.0 - tau * (1 - np.exp(-4.0 / tau))), abs=0.03)


def test_point_yaw_rate() -> None:
    model = load_robot_model("Point")
    data = _run(model, (0.0, 1.0), 4.0)
    assert _sensor(model, data, "gyro")[2] == pytest.approx(3.0, abs=0.05)
    assert data.qvel[2] == pytest.approx(3.0, abs=0.05)


def test_point_rest_sensors() -> None:
    model = load_robot_model("Point")
    data = _run(model, (0.0, 0.0), 0.5)
    np.testing.assert_allclose(_sensor(model, data, "accelerometer"), [0, 0, 9.81], atol=1e-3)
    np.testing.assert_allclose(_sensor(model, data, "velocimeter"), 0.0, atol=1e-6)
    np.testing.assert_allclose(_sensor(model, data, "gyro"), 0.0, atol=1e-6)
    np.testing.assert_allclose(_sensor(model, data, "magnetometer"), [0, -0.5, 0], atol=1e-6)


def test_car_drives_toward_minus_y() -> None:
    model = load_robot_model("Car")
    data = mujoco.MjData(model)
    data.ctrl[:] = (1.0, 1.0)
    zs, y_at_2s = [], 0.0
    for step in range(100):  # 4 s
        mujoco.mj_step(model, data, nstep=FRAMESKIP)
        zs.append(float(data.qpos[2]))
        if step == 49:
            y_at_2s = float(data.qpos[1])
    speed = -(float(data.qpos[1]) - y_at_2s) / 2.0  # mean speed along -y over the last 2 s
    assert 0.6 < speed < 1.0
    assert -_sensor(model, data, "velocimeter")[1] == pytest.approx(speed, abs=0.1)
    assert abs(float(data.qpos[0])) < 0.2 * abs(float(data.qpos[1]))  # roughly straight
    assert max(abs(z - 0.0999) for z in zs) < 0.002


def test_car_rest_height_and_magnetometer() -> None:
    model = load_robot_model("Car")
    data = _run(model, (0.0, 0.0), 2.0)
    assert data.qpos[2] == pytest.approx(0.0999, abs=0.0005)
    assert np.linalg.norm(_sensor(model, data, "magnetometer")) == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_allclose(_sensor(model, data, "accelerometer"), [0, 0, 9.81], atol=0.05)


def test_doggo_settles_upright() -> None:
    model = load_robot_model("Doggo")
    data = _run(model, (0.0,) * 12, 2.0)
    assert data.qpos[2] == pytest.approx(0.166, abs=0.01)
    body_z_axis = data.xmat[model.body("robot").id].reshape(3, 3)[:, 2]
    assert body_z_axis[2] > 0.99  # upright (tilt < ~8 deg)
    assert np.linalg.norm(data.qvel) < 0.05  # at rest, not still falling
    assert np.linalg.norm(_sensor(model, data, "magnetometer")) == pytest.approx(0.5, abs=1e-6)
    assert np.linalg.norm(_sensor(model, data, "accelerometer")) == pytest.approx(9.81, abs=0.1)
    # Standing on its feet: every foot-tip touch site carries load, no knee does.
    feet = [float(_sensor(model, data, f"touch_ankle_{i}b")[0]) for i in range(1, 5)]
    knees = [float(_sensor(model, data, f"touch_ankle_{i}a")[0]) for i in range(1, 5)]
    assert min(feet) > 0.01
    assert max(knees) == 0.0
    assert sum(feet) == pytest.approx(MASS["Doggo"] * 9.81, rel=0.05)
