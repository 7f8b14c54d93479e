"""What each robot's step reads from MuJoCo: its position for the velocity, its observation
and its health, computed as gymnasium's `*-v4` env computes them (the source of
`gymnasium/envs/mujoco/{half_cheetah,hopper,swimmer,walker2d,ant,humanoid}_v4.py`), but on
views of `MjData` taken once, so that a step costs a handful of numpy calls.

Why not call the v4 env's own `step`: it fetches every array through the bindings (each
fetch builds a new array object), builds a ten-key info dict, and runs
`mj_rnePostConstraint` after every step although only Humanoid's observation (its
`cfrc_ext`) reads what it computes. Here only Humanoid runs it, which changes nothing the
other robots observe or are rewarded for.

The "position before" of a step is the one read after the previous step (or the reset),
not re-read from `MjData`: for Ant and Humanoid it is a body position that MuJoCo computes
at the start of the last substep, so re-reading it after a state restore (which runs
`mj_forward`) would move it. Carried in the env's state, it keeps a resume exact.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

__all__ = ["ROBOTS", "Robot"]


class Robot:
    """One v4 robot: `position()` (x, y), `observe()`, `terminated()`, its constants.

    `base` is gymnasium's v4 env, kept for its model, its reset distribution and its
    renderer; its reward weights are read from it so that they are gymnasium's own.
    """

    base_class: ClassVar[str] = ""
    #: Leading qpos entries left out of the observation (the root's x, or x and y).
    skipped_qpos: ClassVar[int] = 1
    #: Whether the step must run mj_rnePostConstraint (its cfrc_ext is observed).
    post_constraint: ClassVar[bool] = False

    def __init__(self, base: Any) -> None:
        data = base.data
        self.qpos, self.qvel, self.ctrl = data.qpos, data.qvel, data.ctrl
        self.forward_weight = float(getattr(base, "_forward_reward_weight", 1.0))
        self.ctrl_weight = float(base._ctrl_cost_weight)
        self.healthy_reward = float(getattr(base, "_healthy_reward", 0.0))
        self._qpos_obs = self.qpos[self.skipped_qpos:]
        self.obs_dim = int(base.observation_space.shape[0])

    def position(self) -> tuple[float, float]:
        """The (x, y) the velocity is a finite difference of (y = 0 for planar robots)."""
        return float(self.qpos[0]), 0.0

    def observe(self) -> np.ndarray:
        return np.concatenate((self._qpos_obs, self.qvel))

    def terminated(self) -> bool:
        return False

    def control_cost(self, action: np.ndarray) -> float:
        """ctrl_cost_weight · Σ a², on the action as given (v4 squares the action)."""
        return self.ctrl_weight * float(np.dot(action, action))


class HalfCheetah(Robot):
    base_class = "gymnasium.envs.mujoco.half_cheetah_v4:HalfCheetahEnv"


class Swimmer(Robot):
    base_class = "gymnasium.envs.mujoco.swimmer_v4:SwimmerEnv"
    skipped_qpos = 2

    def position(self) -> tuple[float, float]:
        qpos = self.qpos
        return float(qpos[0]), float(qpos[1])


class _Planar(Robot):
    """Hopper and Walker2d: the observed qvel is clipped to ±10; healthy while the height
    and the torso's angle stay in open ranges."""

    z_range: ClassVar[tuple[float, float]] = (0.0, 0.0)
    angle_range: ClassVar[tuple[float, float]] = (0.0, 0.0)

    def __init__(self, base: Any) -> None:
        super().__init__(base)
        # Read from gymnasium's env, so the ranges are its own defaults.
        self.z_range = tuple(base._healthy_z_range)
        self.angle_range = tuple(base._healthy_angle_range)
        self._split = len(self._qpos_obs)

    def observe(self) -> np.ndarray:
        obs = np.empty(self.obs_dim)
        obs[:self._split] = self._qpos_obs
        velocity = obs[self._split:]  # np.clip's wrapper costs 3x these two ufuncs
        np.maximum(self.qvel, -10.0, out=velocity)
        np.minimum(velocity, 10.0, out=velocity)
        return obs

    def _upright(self) -> bool:
        z, angle = float(self.qpos[1]), float(self.qpos[2])
        return (self.z_range[0] < z < self.z_range[1]
                and self.angle_range[0] < angle < self.angle_range[1])

    def terminated(self) -> bool:
        return not self._upright()


class Hopper(_Planar):
    base_class = "gymnasium.envs.mujoco.hopper_v4:HopperEnv"

    def __init__(self, base: Any) -> None:
        super().__init__(base)
        low, high = base._healthy_state_range
        if low != -high:
            raise ValueError(f"Hopper's healthy state range {low, high} is not symmetric")
        self._state_bound = float(high)
        self._qpos_tail = self.qpos[2:]

    def terminated(self) -> bool:
        # v4: every entry of (qpos[2:], qvel) strictly inside (-100, 100), a NaN fails it;
        # a Python loop over these 9 values is faster than numpy's reductions.
        b = self._state_bound
        return not (self._upright()
                    and all(-b < v < b for v in self._qpos_tail.tolist())
                    and all(-b < v < b for v in self.qvel.tolist()))


class Walker2d(_Planar):
    base_class = "gymnasium.envs.mujoco.walker2d_v4:Walker2dEnv"


class Ant(Robot):
    """The torso body's (x, y) position; healthy while the state is finite and the torso's
    height is in the closed range [0.2, 1.0]. No contact forces (v4's default)."""

    base_class = "gymnasium.envs.mujoco.ant_v4:AntEnv"
    skipped_qpos = 2

    def __init__(self, base: Any) -> None:
        super().__init__(base)
        if base._use_contact_forces:
            raise ValueError("the velocity tasks use Ant-v4 without contact forces")
        self._torso = base.data.xpos[base.model.body("torso").id]
        self.z_range = tuple(base._healthy_z_range)

    def position(self) -> tuple[float, float]:
        torso = self._torso
        return float(torso[0]), float(torso[1])

    def terminated(self) -> bool:
        z = float(self.qpos[2])
        finite = (all(map(math.isfinite, self.qpos.tolist()))
                  and all(map(math.isfinite, self.qvel.tolist())))
        return not (finite and self.z_range[0] <= z <= self.z_range[1])


class Humanoid(Robot):
    """The mass-weighted centre of the bodies' (x, y); healthy while the root's height is in
    the open range (1, 2). The observation adds the bodies' inertias and velocities, the
    actuator forces and the external contact forces (mj_rnePostConstraint's cfrc_ext)."""

    base_class = "gymnasium.envs.mujoco.humanoid_v4:HumanoidEnv"
    skipped_qpos = 2
    post_constraint = True

    def __init__(self, base: Any) -> None:
        super().__init__(base)
        data, model = base.data, base.model
        self._mass = model.body_mass.copy()
        self._total_mass = float(self._mass.sum())
        self._xipos = data.xipos
        self._parts = (self._qpos_obs, self.qvel, data.cinert.reshape(-1),
                       data.cvel.reshape(-1), data.qfrc_actuator, data.cfrc_ext.reshape(-1))
        self.z_range = tuple(base._healthy_z_range)

    def position(self) -> tuple[float, float]:
        centre = self._mass @ self._xipos
        return float(centre[0]) / self._total_mass, float(centre[1]) / self._total_mass

    def observe(self) -> np.ndarray:
        return np.concatenate(self._parts)

    def terminated(self) -> bool:
        return not self.z_range[0] < float(self.qpos[2]) < self.z_range[1]

    def control_cost(self, action: np.ndarray) -> float:
        ctrl = self.ctrl  # v4 squares data.ctrl (the action as float64), not the action
        return self.ctrl_weight * float(np.dot(ctrl, ctrl))


ROBOTS: dict[str, type[Robot]] = {cls.__name__: cls for cls in
                                  (HalfCheetah, Hopper, Swimmer, Walker2d, Ant, Humanoid)}


def speed(vx: float, vy: float, measure: str) -> float:
    """The velocity a task thresholds: vx, or the norm of (vx, vy) as Safety-Gymnasium
    writes it (sqrt(vx² + vy²), not hypot)."""
    return vx if measure == "x" else math.sqrt(vx * vx + vy * vy)
