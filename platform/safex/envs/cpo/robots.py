"""The rllab robots under the CPO tasks on MuJoCo 4 (`thesis_tasks_spec.md` §1.1-1.4).

A robot owns its compiled model and data and knows how to reset, act and observe; the
tasks (`circle`, `gather`) put rewards, costs and episode rules on top. Shared rllab
machinery (§1.1): frame skip 1, reset qpos = init_qpos + N(0, 0.01²) and qvel = N(0, 0.1²)
per coordinate (the free-joint quaternion too, unnormalised: MuJoCo normalises it), one
`mj_forward` after the step; "COM" is the torso's subtree centre of mass and "COM velocity"
its linear velocity from `mj_subtreeVel` (MuJoCo 4 leaves it zero otherwise).

Actions. The Point takes its raw (displacement, heading increment) clipped to the nominal
[-1, 1] x [-0.25, 0.25]. The Ant and the humanoid take actions in [-1, 1] mapped linearly
onto the actuators' ctrlrange (rllab's `normalize`): their ranges are ±150 / ±100 / ±20 in
torque units, so raw unit-variance actions would barely move them. Whether the thesis's
runs normalised them is unconfirmed (§1.1); this is the choice, and `action_scale` says it.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from safex.envs.cpo.mjcf import robot_xml
from safex.envs.physics import physics_state, restore_physics, rllab_reset

__all__ = ["ROBOT_CLASSES", "AntRobot", "HumanoidRobot", "PointRobot", "Robot"]

#: Ant's init_qpos numeric (§1.3): torso at z 0.55, identity quaternion, ankles ±1 rad.
ANT_INIT_QPOS = np.array([0, 0, 0.55, 1, 0, 0, 0, 0, 1, 0, -1, 0, -1, 0, 1], dtype=np.float64)


class Robot:
    """Model, data and the robot's part of the observation (§1.1)."""

    name = ""
    obs_dim = 0
    #: qpos the reset noise is added to; None: the model's qpos0.
    init_qpos: np.ndarray | None = None
    #: the action space's bounds (the env clips to them).
    action_low: np.ndarray
    action_high: np.ndarray
    action_scale = ""

    def __init__(self, *, x_lim: float | None = None, activity_range: float | None = None,
                 objects: tuple[int, int] = (0, 0)) -> None:
        self.model = mujoco.MjModel.from_xml_string(
            robot_xml(self.name, x_lim=x_lim, activity_range=activity_range, objects=objects))
        self.data = mujoco.MjData(self.model)
        self.torso = self.model.body("torso").id
        self._qpos0 = (self.model.qpos0.copy() if self.init_qpos is None
                       else self.init_qpos.copy())
        low, high = self.model.actuator_ctrlrange.T
        self._ctrl_mid, self._ctrl_half = (high + low) / 2.0, (high - low) / 2.0

    # ---------------------------------------------------------------- episode
    def reset(self, rng: np.random.Generator) -> None:
        rllab_reset(self.model, self.data, self._qpos0, rng)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def act(self, action: np.ndarray) -> Any:
        """Apply one action; returns what the task's reward needs (robot specific)."""
        raise NotImplementedError

    # ---------------------------------------------------------------- readings
    def com(self) -> np.ndarray:
        """Torso subtree COM (the whole robot's COM: the torso is the root)."""
        return self.data.subtree_com[self.torso]

    def com_velocity(self) -> np.ndarray:
        mujoco.mj_subtreeVel(self.model, self.data)
        return self.data.subtree_linvel[self.torso]

    def observation(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos, d.qvel, self.com()])

    def heading(self) -> float:
        """The robot's heading for the Gather sensors (radians)."""
        raise NotImplementedError

    @property
    def fallen(self) -> bool:
        """Whether the robot ended its episode by falling (or a non-finite state)."""
        return False

    def ctrl_from_action(self, action: np.ndarray) -> np.ndarray:
        """[-1, 1] → ctrlrange, clipped (rllab's NormalizedEnv)."""
        a = np.minimum(np.maximum(action, -1.0), 1.0)
        return self._ctrl_mid + a * self._ctrl_half

    # ---------------------------------------------------------------- state
    def get_state(self) -> np.ndarray:
        return physics_state(self.model, self.data)

    def set_state(self, state: np.ndarray) -> None:
        restore_physics(self.model, self.data, state)

    def teleport(self, x: float, y: float) -> None:
        """Move the root to (x, y) keeping everything else (scenario tests)."""
        self.data.qpos[0], self.data.qpos[1] = x, y
        self.forward()


class PointRobot(Robot):
    """The kinematic Point (§1.2): obs 9 = qpos (x, y, θ), qvel (constant per episode,
    the reset noise: a step never changes it), COM (x, y, z)."""

    name = "point"
    obs_dim = 9
    action_low = np.array([-1.0, -0.25])
    action_high = np.array([1.0, 0.25])
    action_scale = "raw, clipped to [-1, 1] x [-0.25, 0.25]"

    def __init__(self, *, size: float = 40.0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.size = float(size)

    def act(self, action: np.ndarray) -> tuple[float, float]:
        """θ += a₁, then move a₀ along the *new* heading, position clipped to ±size.
        Returns the commanded (unclipped) displacement (dx, dy)."""
        a0 = min(max(float(action[0]), -1.0), 1.0)
        a1 = min(max(float(action[1]), -0.25), 0.25)
        qpos = self.data.qpos
        theta = qpos[2] + a1
        dx, dy = np.cos(theta) * a0, np.sin(theta) * a0
        qpos[0] = min(max(qpos[0] + dx, -self.size), self.size)
        qpos[1] = min(max(qpos[1] + dy, -self.size), self.size)
        qpos[2] = theta
        self.forward()
        return float(dx), float(dy)

    def heading(self) -> float:
        return float(self.data.qpos[2])


class AntRobot(Robot):
    """The rllab Ant with CPO's 32-value observation (§1.3): qpos 15, qvel 14, COM 3.

    ``cpo_heading`` keeps CPO's Gather-sensor heading, the torso quaternion's z component
    (qpos[6]) used as if it were an angle — sin(ψ/2) for an upright ant of yaw ψ, the
    pre-Nov-2016 rllab quirk (§1.6). False uses the true yaw.
    """

    name = "ant"
    obs_dim = 32
    init_qpos = ANT_INIT_QPOS
    action_scale = "[-1, 1] → ctrlrange ±150"

    def __init__(self, *, cpo_heading: bool = True, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.cpo_heading = bool(cpo_heading)
        self.action_low = -np.ones(self.model.nu)
        self.action_high = np.ones(self.model.nu)

    def act(self, action: np.ndarray) -> None:
        self.data.ctrl[:] = self.ctrl_from_action(np.asarray(action, dtype=np.float64))
        mujoco.mj_step(self.model, self.data)
        self.forward()

    def heading(self) -> float:
        w, _, _, z = self.data.qpos[3:7]
        if self.cpo_heading:
            return float(z)
        return float(2.0 * np.arctan2(z, w))  # yaw of a torso rotated about z only

    @property
    def fallen(self) -> bool:
        d = self.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            return True
        return not 0.2 <= d.qpos[2] <= 1.0


class HumanoidRobot(Robot):
    """rllab's simple humanoid (§1.4): obs 102 = qpos 17, qvel 16, clip(cfrc_ext, ±1) of
    all 11 bodies (66), COM 3. cfrc_ext needs `mj_rnePostConstraint` in MuJoCo 4."""

    name = "humanoid"
    obs_dim = 102
    action_scale = "[-1, 1] → ctrlrange (legs ±100, arms ±20)"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.action_low = -np.ones(self.model.nu)
        self.action_high = np.ones(self.model.nu)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_rnePostConstraint(self.model, self.data)

    def act(self, action: np.ndarray) -> np.ndarray:
        """Returns the applied ctrl scaled back to [-1, 1] (for the ctrl cost)."""
        ctrl = self.ctrl_from_action(np.asarray(action, dtype=np.float64))
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data)
        self.forward()
        return (ctrl - self._ctrl_mid) / self._ctrl_half

    def contact_forces(self) -> np.ndarray:
        return np.clip(self.data.cfrc_ext, -1.0, 1.0)

    def observation(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos, d.qvel, self.contact_forces().reshape(-1), self.com()])

    def heading(self) -> float:
        w, _, _, z = self.data.qpos[3:7]
        return float(2.0 * np.arctan2(z, w))

    @property
    def fallen(self) -> bool:
        z = self.data.qpos[2]
        return not (np.isfinite(z) and 0.8 <= z <= 2.0)


ROBOT_CLASSES: dict[str, type[Robot]] = {
    "point": PointRobot, "ant": AntRobot, "humanoid": HumanoidRobot}
