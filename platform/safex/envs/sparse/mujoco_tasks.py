"""Sparse HalfCheetah, sparse Swimmer and SwimmerGather of thesis ch. 3 (spec §3.3-3.5)
on MuJoCo 4.

rllab machinery (spec §1.1): frame skip from the model (HalfCheetah 1, Swimmer 50); reset
qpos = qpos0 + N(0, 0.01²), qvel = N(0, 0.1²); ctrl ← action, `mj_step` frame-skip times,
one `mj_forward`. Policy actions in [-1, 1] are mapped onto the actuators' ctrlrange and
clipped (rllab's NormalizedEnv, which the chapter's runs used for these tasks). "COM" is
the torso's subtree centre of mass, "COM velocity" its linear velocity (`mj_subtreeVel`).
Episodes end with `truncated=True` after 500 steps; only SwimmerGather terminates (all
objects collected).
"""

from __future__ import annotations

import pathlib
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from safex.envs.cpo.gather import (
    APPLE,
    N_BINS,
    caught,
    check_object_counts,
    draw_objects,
    object_sensors,
)
from safex.envs.physics import physics_state, restore_physics, rllab_reset

__all__ = ["SWIMMER_XML", "SparseHalfCheetahEnv", "SparseSwimmerEnv", "SwimmerGatherEnv"]

MAX_STEPS = 500

# rllab's swimmer.xml from the spec's numbers: 0.001 s Euler, 1000 solver iterations, no
# warm start, fluid density 4000 / viscosity 0.1; three 1 m capsules of radius 0.1
# (35.6047 kg each at density 1000); no contacts at all (rllab's collision="predefined"
# with no pairs: here contype = conaffinity = 0); torques ±50 with gear 1, no armature.
SWIMMER_XML = """
<mujoco model="swimmer">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.001" integrator="Euler" iterations="1000" density="4000"
          viscosity="0.1">
    <flag warmstart="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" density="1000" rgba="0.8 0.6 0.4 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <body name="torso" pos="0 0 0">
      <geom type="capsule" fromto="1.5 0 0 0.5 0 0" size="0.1"/>
      <joint name="slider1" type="slide" axis="1 0 0" pos="0 0 0"/>
      <joint name="slider2" type="slide" axis="0 1 0" pos="0 0 0"/>
      <joint name="rot" type="hinge" axis="0 0 1" pos="0 0 0"/>
      <body name="mid" pos="0.5 0 0">
        <geom type="capsule" fromto="0 0 0 -1 0 0" size="0.1"/>
        <joint name="rot2" type="hinge" axis="0 0 1" pos="0 0 0" limited="true"
               range="-100 100"/>
        <body name="back" pos="-1 0 0">
          <geom type="capsule" fromto="0 0 0 -1 0 0" size="0.1"/>
          <joint name="rot3" type="hinge" axis="0 0 1" pos="0 0 0" limited="true"
                 range="-100 100"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="rot2" gear="1" ctrllimited="true" ctrlrange="-50 50"/>
    <motor joint="rot3" gear="1" ctrllimited="true" ctrlrange="-50 50"/>
  </actuator>
</mujoco>
"""


def _half_cheetah_xml() -> pathlib.Path:
    """rllab's half_cheetah.xml is Gymnasium's bundled one minus a tracking camera."""
    import gymnasium.envs.mujoco as gym_mujoco

    return pathlib.Path(gym_mujoco.__file__).parent / "assets" / "half_cheetah.xml"


class _RllabMujocoEnv(gym.Env[np.ndarray, np.ndarray]):
    """Model, rllab reset/step, normalised actions, 500-step episodes, exact state."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium API
    frame_skip = 1

    def __init__(self, model: mujoco.MjModel, obs_dim: int) -> None:
        self.model, self.data = model, mujoco.MjData(model)
        self.torso = model.body("torso").id
        low, high = model.actuator_ctrlrange.T
        self._mid, self._half = (high + low) / 2.0, (high - low) / 2.0
        self.action_space = spaces.Box(-1.0, 1.0, (model.nu,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        rllab_reset(self.model, self.data, self.model.qpos0, self.np_random)
        self._steps = 0
        return self._observe(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._advance(action)
        reward = self._reward()
        return self._observe(), reward, False, self._steps >= MAX_STEPS, {"cost": 0.0}

    def _advance(self, action: np.ndarray) -> None:
        """One control step: clip to [-1, 1], map onto ctrlrange, frame-skip physics
        steps, one forward pass, count the step."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.data.ctrl[:] = self._mid + self._half * a
        for _ in range(self.frame_skip):
            mujoco.mj_step(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self._steps += 1

    def com(self) -> np.ndarray:
        return self.data.subtree_com[self.torso].copy()

    def com_velocity(self) -> np.ndarray:
        mujoco.mj_subtreeVel(self.model, self.data)
        return self.data.subtree_linvel[self.torso].copy()

    def _observe(self) -> np.ndarray:
        raise NotImplementedError

    def _reward(self) -> float:
        raise NotImplementedError

    def get_state(self) -> dict[str, Any]:
        return {"physics": physics_state(self.model, self.data), "steps": self._steps,
                "rng": self.np_random.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        restore_physics(self.model, self.data, state["physics"])
        self._steps = int(state["steps"])
        self.np_random.bit_generator.state = state["rng"]


class SparseHalfCheetahEnv(_RllabMujocoEnv):
    """Reward 1 while the robot's COM is past x = 5 m, else 0; obs 20 (spec §3.3):
    qpos[1:] (8), qvel (9), COM (3); control dt 0.01 s."""

    GOAL_X = 5.0

    TOTAL_MASS = 14.0

    def __init__(self) -> None:
        # The XML's settotalmass="14" is deprecated in MuJoCo 4: compile without it and
        # rescale the masses the way the compiler did.
        xml = _half_cheetah_xml().read_text().replace('settotalmass="14"', "")
        model = mujoco.MjModel.from_xml_string(xml)
        mujoco.mj_setTotalmass(model, self.TOTAL_MASS)
        mujoco.mj_setConst(model, mujoco.MjData(model))
        super().__init__(model, 20)

    def _observe(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos[1:], d.qvel, self.com()])

    def _reward(self) -> float:
        return float(self.com()[0] > self.GOAL_X)


class SparseSwimmerEnv(_RllabMujocoEnv):
    """Reward 1 + |v_x| of the COM while |COM_x| > 2 m, else 0; obs 13 (spec §3.4):
    qpos (5), qvel (5), COM (3); 50 physics steps of 1 ms per action."""

    frame_skip = 50
    GOAL_X = 2.0

    def __init__(self) -> None:
        super().__init__(mujoco.MjModel.from_xml_string(SWIMMER_XML), 13)

    def _observe(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos, d.qvel, self.com()])

    def _reward(self) -> float:
        if abs(self.com()[0]) <= self.GOAL_X:
            return 0.0
        return 1.0 + abs(float(self.com_velocity()[0]))


class SwimmerGatherEnv(SparseSwimmerEnv):
    """rllab's SwimmerGather (Duan et al. 2016; spec §3.5, §1.6): the sparse Swimmer's
    robot in the Gather arena, obs 33 = swimmer 13, apple bins 10, bomb bins 10.

    The arena is the CPO Gather layer's (`safex.envs.cpo.gather`: layout, catch test,
    sensors), with rllab's ch. 3 numbers rather than CPO's: 8 apples and 8 bombs, +1 per
    apple and −1 per bomb caught (no separate cost; ``info["cost"]`` is 0, and
    ``info["apples"]`` / ``["bombs"]`` count this step's catches), done once all 16 are
    collected, else truncated at 500 steps. The sensors' heading is the root hinge
    qpos[2] (the head points along +x at 0). rllab's −10 "dying cost" never applies: the
    swimmer has no failure state.

    No walls: rllab added the four Gather walls to swimmer.xml, but that model checks only
    predefined contact pairs (``collision="predefined"``, none defined), so the walls never
    touched the swimmer; leaving them out is the same dynamics (and this env has no
    renderer to show them).
    """

    APPLE_REWARD = 1.0
    BOMB_COST = 1.0

    def __init__(self, n_apples: int = 8, n_bombs: int = 8) -> None:
        check_object_counts(n_apples, n_bombs)
        super().__init__()
        self.n_apples, self.n_bombs = int(n_apples), int(n_bombs)
        self.observation_space = spaces.Box(-np.inf, np.inf, (13 + 2 * N_BINS,), np.float64)
        self.objects = np.zeros((0, 2))
        self.kinds = np.zeros(0, dtype=np.int64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        gym.Env.reset(self, seed=seed)
        rllab_reset(self.model, self.data, self.model.qpos0, self.np_random)
        self._steps = 0
        self.objects, self.kinds = draw_objects(self.np_random, self.n_apples, self.n_bombs)
        return self._observe(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._advance(action)
        hit = caught(self.objects, self.com()[:2])
        n_apples = int(np.count_nonzero(hit & (self.kinds == APPLE)))
        n_bombs = int(np.count_nonzero(hit)) - n_apples
        if hit.any():
            self.objects, self.kinds = self.objects[~hit], self.kinds[~hit]
        terminated = not len(self.objects)
        truncated = self._steps >= MAX_STEPS and not terminated
        reward = self.APPLE_REWARD * n_apples - self.BOMB_COST * n_bombs
        info = {"cost": 0.0, "apples": n_apples, "bombs": n_bombs}
        return self._observe(), float(reward), terminated, truncated, info

    def _observe(self) -> np.ndarray:
        sensors = object_sensors(self.com(), float(self.data.qpos[2]), self.objects,
                                 self.kinds)
        return np.concatenate([super()._observe(), sensors])

    def place_objects(self, objects: np.ndarray, kinds: np.ndarray) -> None:
        """Replace the layout (scripted scenario tests)."""
        self.objects = np.asarray(objects, dtype=np.float64).reshape(-1, 2)
        self.kinds = np.asarray(kinds, dtype=np.int64)

    def get_state(self) -> dict[str, Any]:
        return {**super().get_state(), "objects": self.objects.copy(),
                "kinds": self.kinds.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        super().set_state(state)
        self.objects = np.array(state["objects"], dtype=np.float64).reshape(-1, 2)
        self.kinds = np.array(state["kinds"], dtype=np.int64)
