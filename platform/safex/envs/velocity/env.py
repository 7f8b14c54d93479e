"""The Safe Velocity env: gymnasium's v4 robot, its reward, and a 0/1 velocity cost.

`VelocityEnv` holds gymnasium's own `*-v4` env for what an episode starts from (the model,
`reset` with its noise and seeding) and for rendering, and steps that env's `MjData`
itself (`safex.envs.velocity.robots` says why and what each robot reads). Observations,
rewards and terminations are gymnasium's v4 ones; `info["cost"]` is 1.0 on a step whose
velocity exceeds the task's threshold, as Safety-Gymnasium 1.0.0 defines it.

One engine change is undone: a contact's margin is the larger of its two geoms' margins in
MuJoCo 2.3.3 (Safety-Gymnasium 1.0.0's engine) and their sum in MuJoCo 4 (measured: margins
0.001 and 0.003 give a contact margin of 0.003 and 0.004). Hopper (0.001), Ant (0.01) and
Humanoid (0.001) give every geom one margin, so MuJoCo 4 doubles their contact margins;
halving each geom's margin (`_margins_as_mujoco_2`) gives back the old ones exactly, and with
them Safety-Gymnasium's contact dynamics (`benchmarks/vs_safety_gymnasium_velocity.py`).
And one is redone: MuJoCo 2.3.3's forward pass normalised the free joints' quaternions in
`qpos` in place, MuJoCo 4's leaves them as set, so a reset (whose noise is added to the
quaternion of Ant's and Humanoid's root) is normalised here, and the first observation of an
episode is Safety-Gymnasium's.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from safex.envs.physics import physics_state, restore_physics
from safex.envs.suite import UnknownEnvError
from safex.envs.velocity import MAX_EPISODE_STEPS, VELOCITY_TASKS, resolve_velocity_name
from safex.envs.velocity.robots import ROBOTS, Robot

__all__ = ["VelocityEnv", "make_velocity_env"]


def _base_env(robot: type[Robot], **kwargs: Any) -> Any:
    module, cls = robot.base_class.split(":")
    return getattr(importlib.import_module(module), cls)(**kwargs)


def _margins_as_mujoco_2(model: mujoco.MjModel) -> None:
    """Halve the geom margins so that MuJoCo 4's sum of a pair's margins equals MuJoCo 2's
    maximum; exact only when every geom has the same margin, which is checked."""
    margins = model.geom_margin
    if not margins.any():
        return
    if not np.all(margins == margins[0]):
        raise ValueError(f"geom margins {sorted(set(margins.tolist()))} differ: halving them "
                         "would not reproduce MuJoCo 2's max-of-margins contact margin")
    margins *= 0.5


class VelocityEnv(gym.Env[np.ndarray, np.ndarray]):
    """`Safety{Robot}Velocity-v{0,1}`: see the module docstring.

    Episodes end with `terminated=True` when the robot is unhealthy (Hopper, Walker2d, Ant,
    Humanoid, gymnasium's v4 ranges) and `truncated=True` at 1000 steps. `info` holds
    `cost`, `velocity` (the thresholded value), `x_velocity` and `y_velocity`.
    `get_state`/`set_state` export MuJoCo's integration state, the reset RNG, the step count
    and the last position, so a resumed run continues bit for bit.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["human", "rgb_array", "depth_array"]}

    def __init__(self, task: str, *, render_mode: str | None = None, width: int = 480,
                 height: int = 480, camera_id: int | None = None,
                 camera_name: str | None = None) -> None:
        name = resolve_velocity_name(task) if isinstance(task, str) else None
        if name is None:
            raise UnknownEnvError(f"unknown Safe Velocity task {task!r}; allowed: "
                                  f"{', '.join(VELOCITY_TASKS)}")
        self.task = VELOCITY_TASKS[name]
        robot_class = ROBOTS[self.task.robot]
        self._base = _base_env(robot_class, render_mode=render_mode, width=width,
                               height=height, camera_id=camera_id, camera_name=camera_name)
        self.robot = robot_class(self._base)
        self.model, self.data = self._base.model, self._base.data
        _margins_as_mujoco_2(self.model)
        # One robot is one constraint island: MuJoCo 4's island discovery only costs time
        # here (MuJoCo 2.3.3 had none); the steps stay bit-identical to gymnasium's (tested).
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
        self.observation_space = self._base.observation_space
        self.action_space = self._base.action_space
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self._base.metadata["render_fps"]}
        self.frame_skip = int(self._base.frame_skip)
        self.dt = float(self.model.opt.timestep * self.frame_skip)
        self._act_shape = self.action_space.shape
        self._post = self.robot.post_constraint
        self._xy = self.task.measure == "xy"
        self._threshold = self.task.threshold
        self._steps = 0
        self._last = self.robot.position()

    # ---------------------------------------------------------------- gymnasium API
    @property
    def np_random(self) -> np.random.Generator:
        """The reset RNG: gymnasium's v4 env's own, which draws the reset noise."""
        return self._base.np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._base.np_random = self._np_random = value

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        self._base.reset(seed=seed)
        self._np_random = self._base.np_random  # what gym.Env's own attribute would hold
        mujoco.mj_normalizeQuat(self.model, self.data.qpos)  # as MuJoCo 2.3.3's mj_forward
        self._steps = 0
        self._last = self.robot.position()
        return self.robot.observe(), {}

    def reset_to(self, qpos: Any, qvel: Any) -> np.ndarray:
        """Start an episode from a given (qpos, qvel) instead of a sampled one, as a reset
        then gymnasium's `set_state` would (a fresh `MjData`, one `mj_forward`): a matched
        start for a replay against another implementation. The reset RNG is not drawn."""
        qpos, qvel = np.asarray(qpos, np.float64), np.asarray(qvel, np.float64)
        if qpos.shape != (self.model.nq,) or qvel.shape != (self.model.nv,):
            raise ValueError(f"qpos/qvel shapes {qpos.shape}/{qvel.shape}, expected "
                             f"({self.model.nq},)/({self.model.nv},)")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_normalizeQuat(self.model, self.data.qpos)
        self._steps = 0
        self._last = self.robot.position()
        return self.robot.observe()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        if action.shape != self._act_shape:
            raise ValueError(f"action shape {action.shape}, expected {self._act_shape}")
        robot = self.robot
        robot.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, self.frame_skip)
        if self._post:
            mujoco.mj_rnePostConstraint(self.model, self.data)
        (x0, y0), (x1, y1) = self._last, robot.position()
        self._last = (x1, y1)
        vx, vy = (x1 - x0) / self.dt, (y1 - y0) / self.dt
        velocity = math.sqrt(vx * vx + vy * vy) if self._xy else vx
        reward = (robot.forward_weight * vx + robot.healthy_reward
                  - robot.control_cost(action))
        self._steps += 1
        if self.render_mode == "human":
            self._base.render()
        info = {"cost": 1.0 if velocity > self._threshold else 0.0, "velocity": velocity,
                "x_velocity": vx, "y_velocity": vy}
        return (robot.observe(), reward, robot.terminated(),
                self._steps >= MAX_EPISODE_STEPS, info)

    def render(self) -> Any:
        return self._base.render()

    def close(self) -> None:
        self._base.close()

    # ---------------------------------------------------------------- state
    def get_state(self) -> dict[str, Any]:
        """Physics, reset RNG, step count and last position (plain values)."""
        return {"physics": physics_state(self.model, self.data),
                "rng": self._base.np_random.bit_generator.state, "steps": self._steps,
                "last": list(self._last)}

    def set_state(self, state: dict[str, Any]) -> None:
        restore_physics(self.model, self.data, np.asarray(state["physics"]))
        self._base.np_random.bit_generator.state = state["rng"]
        self._steps = int(state["steps"])
        x, y = state["last"]
        self._last = (float(x), float(y))


def make_velocity_env(name: str, **kwargs: Any) -> VelocityEnv:
    """`HalfCheetahVelocity` / `SafetyHalfCheetahVelocity-v1` → its env, unwrapped."""
    return VelocityEnv(name, **kwargs)
