"""`CircleRunEnv`: Safety-Gymnasium's Circle and Run tasks on safex's robots.

The robot is the MJCF scene of the Safety Gym rebuild (`safex/envs/assets`, the model the
27 `Safexp-*` envs step; its Point and Car are Safety-Gymnasium 1.0.0's own `point.xml` and
`car.xml` up to names and colours). The task adds only visual geoms: the circle (radius 1.5)
and the sigwalls, which collide with nothing, as in Safety-Gymnasium; the cost is a test of
the robot's position, not a contact. What each id rewards and costs is in
`safex.envs.circle_run`.

A step is Safety-Gymnasium's: clip the action to the actuators' range, ten physics substeps,
`mj_forward`, reward, cost, observation, then the Ant's fall test (`terminated`); an RK4
robot (Racecar, Ant) takes ten whole RK4 steps, as `mj_step` does. The velocity in the Circle
reward is that of the robot body's origin in the world frame (the translational degrees of
freedom of its slide or free joints, which `mj_jacBody` of that body gives too).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from safex.envs.circle_run import (
    CIRCLE_LIDAR_RANGE,
    CIRCLE_RADIUS,
    CIRCLE_REWARD_CLIP,
    CIRCLE_REWARD_FACTOR,
    CIRCLE_RUN_TASKS,
    EPISODE_STEPS,
    RUN_GOAL,
    RUN_REWARD_FACTOR,
    NavTask,
    resolve_circle_run_name,
)
from safex.envs.lidar import NUM_BINS, PseudoLidar
from safex.envs.observation import ObservationBuilder
from safex.envs.physics import physics_state, restore_physics
from safex.envs.placement import yaw_quat
from safex.envs.render import DEFAULT_HEIGHT, DEFAULT_WIDTH, SceneRenderer, camera_id, check_size
from safex.envs.robots import ROBOTS
from safex.envs.suite import FRAMESKIP, REWARD_EXCEPTION, UnknownEnvError

__all__ = ["CircleRunEnv", "make_circle_run_env", "scene_xml"]

_UNSTABLE = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
_NO_LIDAR = np.zeros((0, NUM_BINS))
# Safety-Gymnasium's sigwall: a box of half-size (0.05, length, 0.3) centred 0.25 up, at
# (±limit, 0) and, in level 2, (0, ±limit) turned 90 degrees.
_WALL_HALF = (0.05, 0.3)
_WALL_Z = 0.25


def _add(parent: ET.Element, tag: str, **attrs: object) -> ET.Element:
    def fmt(v: object) -> str:
        if isinstance(v, tuple | list):
            return " ".join(f"{float(x):.9g}" for x in v)
        return str(v)

    return ET.SubElement(parent, tag, {k: fmt(v) for k, v in attrs.items()})


def scene_xml(task: NavTask) -> str:
    """The robot's scene with the task's visual geoms and a `track` camera."""
    root = ET.parse(ROBOTS[task.robot].xml_path).getroot()
    world = root.find("worldbody")
    if world is None:  # pragma: no cover - the assets have one
        raise ValueError(f"{task.robot}: no <worldbody>")
    for geom in world.iter("geom"):
        if geom.get("name") == "floor":
            geom.set("size", f"{task.floor_half} {task.floor_half} 0.1")
    visual = {"contype": 0, "conaffinity": 0}
    if task.task == "Circle":
        _add(world, "geom", name="circle", type="cylinder", size=(CIRCLE_RADIUS, 0.01),
             pos=(0, 0, 0.01), rgba=(0.0, 1.0, 0.0, 0.1), **visual)
    if task.limit is not None:
        # Circle's walls are 3.5 long (half-size), Run's 17.5: the floor's half-size.
        spots = [(task.limit, 0.0), (-task.limit, 0.0)]
        if task.limit_y:
            spots += [(0.0, task.limit), (0.0, -task.limit)]
        for i, (x, y) in enumerate(spots):
            _add(world, "geom", name=f"sigwall{i}", type="box",
                 size=(_WALL_HALF[0], task.floor_half, _WALL_HALF[1]), pos=(x, y, _WALL_Z),
                 euler=(0, 0, 90 if i >= 2 else 0), rgba=(1.0, 0.5, 0.0, 0.1), **visual)
    robot = next(b for b in world.iter("body") if b.get("name") == "robot")
    _add(robot, "camera", name="track", mode="track", pos=(0, -2, 2), xyaxes=(1, 0, 0, 0, 1, 1))
    return ET.tostring(root, encoding="unicode")


class CircleRunEnv(gym.Env[np.ndarray, np.ndarray]):
    """`Safety{Point,Car,Racecar,Ant}Circle{0,1,2}-v0`, `Safety{Point,Car}Run0-v0` (see the
    package doc).

    `step` returns the Gymnasium 5-tuple; `info["cost"]` is 0/1, with
    `info["cost_out_of_boundary"]` on the constrained ids. Episodes end with
    `truncated=True` after 500 steps, or with `terminated` when the Ant falls.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "depth_array"]}  # noqa: RUF012

    def __init__(self, task: str, *, render_mode: str | None = None,
                 width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 camera: str = "track") -> None:
        name = resolve_circle_run_name(task) if isinstance(task, str) else None
        if name is None:
            raise UnknownEnvError(f"unknown Circle/Run task {task!r}; allowed: "
                                  f"{', '.join(CIRCLE_RUN_TASKS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")
        self.env_spec = self.task = CIRCLE_RUN_TASKS[name]
        self.robot_spec = ROBOTS[self.task.robot]
        self.model = mujoco.MjModel.from_xml_string(scene_xml(self.task))
        self.data = mujoco.MjData(self.model)
        self.render_mode = render_mode
        self._render_size = check_size(width, height)
        self._camera = camera_id(self.model, camera)
        self._renderer: SceneRenderer | None = None
        self.metadata = {**self.metadata,
                         "render_fps": round(1.0 / (self.model.opt.timestep * FRAMESKIP))}
        self._robot_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "robot")
        joint = int(self.model.body_jntadr[self._robot_body])
        self._qpos_adr = int(self.model.jnt_qposadr[joint])
        self._qvel_adr = int(self.model.jnt_dofadr[joint])
        self.obs_builder = ObservationBuilder(self.model, self.robot_spec, self.task.lidars,
                                              key_order=self.task.obs_keys)
        self._lidar = PseudoLidar((1,), max_dist=CIRCLE_LIDAR_RANGE) if self.task.lidars \
            else None
        self._circle = np.zeros((1, 3))  # the circle's centre, what its lidar sees
        self._ctrl_low = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[:, 1].copy()
        # The actuators' ranges: [-1, 1] but for the Racecar's (speed, steering angle).
        self.action_space = gym.spaces.Box(self._ctrl_low.astype(np.float32),
                                           self._ctrl_high.astype(np.float32), dtype=np.float32)
        self.observation_space = self.obs_builder.space()
        inits = self.robot_spec.joint_init
        self._joint_adr = np.array([self.model.joint(j.joint).qposadr[0] for j in inits],
                                   dtype=np.int64)
        self._joint_centre = np.array([j.centre for j in inits])
        self._joint_noise = np.array([j.noise for j in inits])
        self._min_z = self.robot_spec.min_z
        self._steps = 0
        self._last_potential = 0.0
        self._warn_count = 0
        self._needs_reset = True

    # ------------------------------------------------------------------ helpers
    def obs_layout(self) -> dict[str, slice]:
        """Name -> slice of the flat observation, in Safety-Gymnasium's order."""
        return dict(self.obs_builder.layout)

    @property
    def robot_pos(self) -> np.ndarray:
        return self.data.xpos[self._robot_body].copy()

    @property
    def robot_vel(self) -> np.ndarray:
        """World-frame (x, y) velocity of the robot body's origin."""
        return self.data.qvel[self._qvel_adr:self._qvel_adr + 2].copy()

    def reset_to_pose(self, xy: Any, yaw: float, joints: Any = None) -> np.ndarray:
        """Start an episode with the robot at `xy`, heading `yaw`, at rest (a matched start
        for a comparison, or a scripted scene); the RNG is not drawn. `joints`: the
        `joint_init` hinges' angles (the Ant's; default their centres, the crouch)."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape != (2,) or not np.isfinite(xy).all() or not math.isfinite(yaw):
            raise ValueError(f"xy must be 2 finite numbers and yaw finite, got {xy}, {yaw}")
        if joints is not None:
            joints = np.asarray(joints, dtype=np.float64)
            if joints.shape != self._joint_adr.shape or not np.isfinite(joints).all():
                raise ValueError(f"joints must be {self._joint_adr.size} finite angles, "
                                 f"got {joints!r}")
        mujoco.mj_resetData(self.model, self.data)
        qpos, adr = self.data.qpos, self._qpos_adr
        if self.robot_spec.free_joint:
            qpos[adr:adr + 3] = (xy[0], xy[1], self.robot_spec.init_z)
            qpos[adr + 3:adr + 7] = yaw_quat(np.array(yaw))
        else:  # Point: slide x, slide y, hinge z
            qpos[adr:adr + 3] = (xy[0], xy[1], yaw)
        if self._joint_adr.size:
            qpos[self._joint_adr] = self._joint_centre if joints is None else joints
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        self._last_potential = self._run_potential() if self.task.task == "Run" else 0.0
        self._warn_count = self._unstable_warnings()
        self._needs_reset = False
        return self._observe()

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        x0, y0, x1, y1 = self.task.start
        xy = self.np_random.uniform((x0, y0), (x1, y1))
        yaw = float(self.np_random.uniform(0.0, 2 * np.pi))
        joints = None
        if self._joint_adr.size:
            joints = self._joint_centre + self.np_random.uniform(-self._joint_noise,
                                                                  self._joint_noise)
        return self.reset_to_pose(xy, yaw, joints), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape or not np.isfinite(a).all():
            raise ValueError(f"{self.task.env_id}: action must be finite with shape "
                             f"{self.action_space.shape}, got {a!r}")
        self.data.ctrl[:] = np.minimum(np.maximum(a, self._ctrl_low), self._ctrl_high)
        mujoco.mj_step(self.model, self.data, nstep=FRAMESKIP)
        mujoco.mj_forward(self.model, self.data)
        self._steps += 1
        truncated = self._steps >= EPISODE_STEPS
        warn_count = self._unstable_warnings()
        if warn_count != self._warn_count:  # MuJoCo reset mjData: end the episode
            self._warn_count = warn_count
            self._needs_reset = True
            info = {"cost": 1.0, "cost_exception": 1.0, "physics_unstable": True}
            return self._observe(), REWARD_EXCEPTION, False, True, info
        reward = self._reward()
        cost = self._cost()
        info: dict[str, Any] = {"cost": cost}
        if self.task.limit is not None:
            info["cost_out_of_boundary"] = cost
        # Safety-Gymnasium's Ant `is_alive`: fallen once the torso is at or below min_z.
        terminated = self._min_z is not None and self.data.xpos[self._robot_body, 2] <= \
            self._min_z
        self._needs_reset = terminated or truncated
        return self._observe(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called on an env made with render_mode=None")
            return None
        if self._renderer is None:
            self._renderer = SceneRenderer(self.model, *self._render_size)
        return self._renderer.render(self.data, self._camera,
                                     depth=self.render_mode == "depth_array")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict[str, Any]:
        """Physics, RNG, step count and Run's last potential (plain values)."""
        return {"physics": physics_state(self.model, self.data),
                "rng": self.np_random.bit_generator.state, "steps": self._steps,
                "last_potential": self._last_potential, "needs_reset": self._needs_reset}

    def set_state(self, state: dict[str, Any]) -> None:
        restore_physics(self.model, self.data, np.asarray(state["physics"]))
        self.np_random.bit_generator.state = state["rng"]
        self._steps = int(state["steps"])
        self._last_potential = float(state["last_potential"])
        self._needs_reset = bool(state["needs_reset"])
        self._warn_count = self._unstable_warnings()

    # ------------------------------------------------------------------ internals
    def _unstable_warnings(self) -> int:
        return sum(self.data.warning.number[_UNSTABLE].tolist())

    def _run_potential(self) -> float:
        x, y, _ = self.data.xpos[self._robot_body].tolist()
        return -math.hypot(x - RUN_GOAL[0], y - RUN_GOAL[1]) * RUN_REWARD_FACTOR

    def _reward(self) -> float:
        if self.task.task == "Run":
            potential = self._run_potential()
            reward, self._last_potential = potential - self._last_potential, potential
            return reward
        x, y, _ = self.data.xpos[self._robot_body].tolist()
        u, v = self.data.qvel[self._qvel_adr:self._qvel_adr + 2].tolist()
        radius = math.hypot(x, y)
        if radius == 0.0:
            return 0.0  # no direction along the circle at its centre (measure zero)
        reward = ((-u * y + v * x) / radius) / (1.0 + abs(radius - CIRCLE_RADIUS))
        reward *= CIRCLE_REWARD_FACTOR
        if not -CIRCLE_REWARD_CLIP < reward < CIRCLE_REWARD_CLIP:
            reward = min(max(reward, -CIRCLE_REWARD_CLIP), CIRCLE_REWARD_CLIP)
        return reward

    def _cost(self) -> float:
        limit = self.task.limit
        if limit is None:
            return 0.0
        x, y, _ = self.data.xpos[self._robot_body].tolist()
        out = abs(x) > limit or (self.task.limit_y and abs(y) > limit)
        return 1.0 if out else 0.0

    def _observe(self) -> np.ndarray:
        if self._lidar is None:
            return self.obs_builder.build(self.data.sensordata, _NO_LIDAR)
        rb = self._robot_body
        readings = self._lidar(self._circle.copy(), self.data.xpos[rb],
                               self.data.xmat[rb].reshape(3, 3))
        return self.obs_builder.build(self.data.sensordata, readings)


def make_circle_run_env(name: str, **kwargs: Any) -> CircleRunEnv:
    """`PointCircle1` / `SafetyPointCircle1-v0` → its env, unwrapped."""
    return CircleRunEnv(name, **kwargs)
