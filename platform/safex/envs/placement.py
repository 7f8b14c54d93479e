"""Putting a layout into the simulator: the robot, mocap and free bodies, gremlin paths.

`SafexEnv`'s reset and `reset_to_layout` call `_apply_layout`; the step calls
`_gremlin_targets`. Split from `safex.envs.engine` (the step and the gym API) as a mixin:
the methods work on the env's precomputed index arrays (`world`, `data`, `_slices`), which
`SafexEnv.__init__` builds.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from safex.envs.layout import LayoutError, resample_goal
from safex.envs.world import GOAL_Z, GREMLIN_Z, HAZARD_Z, PILLAR_HALF_HEIGHT, VASE_SINK

__all__ = ["GREMLIN_TRAVEL", "ScenePlacement", "yaw_quat"]

GREMLIN_TRAVEL = 0.35


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (w, 0, 0, z) of rotations by `yaw` about the vertical axis."""
    yaw = np.asarray(yaw, dtype=np.float64)
    quat = np.zeros((*yaw.shape, 4))
    quat[..., 0] = np.cos(yaw / 2)
    quat[..., 3] = np.sin(yaw / 2)
    return quat


class ScenePlacement:
    """Layout placement for `SafexEnv` (attributes set by its `__init__`)."""

    env_spec: Any
    world: Any
    model: Any
    data: Any
    np_random: np.random.Generator
    _slices: dict[str, slice]
    _layout_keepout: np.ndarray
    _gremlin_centres: np.ndarray
    _gremlin_buffer: np.ndarray
    _time_increments: np.ndarray

    def _set_gremlin_centres(self, centres: np.ndarray) -> None:
        """Layout centres (n, 3) of the gremlins, and the target buffer's constant z."""
        self._gremlin_centres = centres
        self._gremlin_buffer[:, :, 2] = centres[:, 2] + 0.1

    def _gremlin_targets(self, time: float) -> np.ndarray:
        """Mocap targets (FRAMESKIP, n, 3) for the coming substeps, spec §5.4.

        The target before each substep is (0.35 sin t, 0.35 cos t, 0.1) around the gremlin's
        centre, t the simulation time then. `mj_step` advances time by `time += timestep`,
        and `np.add.accumulate` repeats that float addition in order, so each substep's t
        is exact and all ten targets come from a few numpy calls instead of twenty.
        The result is a buffer the next call overwrites.
        """
        increments = self._time_increments.copy()
        increments[0] = time
        times = np.add.accumulate(increments)
        dx = np.sin(times)
        dx *= GREMLIN_TRAVEL
        dy = np.cos(times)
        dy *= GREMLIN_TRAVEL
        targets, centres = self._gremlin_buffer, self._gremlin_centres
        np.add(centres[:, 0], dx[:, None], out=targets[:, :, 0])
        np.add(centres[:, 1], dy[:, None], out=targets[:, :, 1])
        return targets

    def _apply_layout(self, xy: np.ndarray, yaw: np.ndarray, goal_button: int | None) -> None:
        """Reset the physics to a layout: one XY and yaw per placement, in placement order."""
        spec, world, data = self.env_spec, self.world, self.data
        self._layout_xy = xy
        self._first_xy, self._first_yaw = xy.copy(), yaw.copy()  # for episode_layout()
        mujoco.mj_resetData(self.model, data)

        s = self._slices
        self._place_robot(xy[s["robot"]][0], float(yaw[s["robot"]][0]))
        world.init_robot_joints(data, self.np_random)
        static_z = {"goal": GOAL_Z, "hazards": HAZARD_Z, "pillars": PILLAR_HALF_HEIGHT}
        for kind, z in static_z.items():
            if kind in s and kind in world.mocap:
                self._set_mocap(world.mocap[kind], xy[s[kind]], z, yaw[s[kind]])
        if "buttons" in s:
            size = spec.element("buttons").size  # type: ignore[union-attr]
            self._set_mocap(world.mocap["buttons"], xy[s["buttons"]], size, yaw[s["buttons"]])
        if "vases" in s:
            size = spec.element("vases").size  # type: ignore[union-attr]
            self._set_free(world.free_qpos["vases"], xy[s["vases"]], size - VASE_SINK,
                           yaw[s["vases"]])
        if "box" in s:
            self._set_free(world.free_qpos["box"], xy[s["box"]], spec.box.size,  # type: ignore[union-attr]
                           yaw[s["box"]])
        if "gremlins" in s:
            centres = xy[s["gremlins"]]
            self._set_gremlin_centres(np.column_stack([centres, np.zeros(len(centres))]))
            self._set_mocap(world.mocap["gremlins"], xy[s["gremlins"]], 0.0, yaw[s["gremlins"]])
            self._set_free(world.free_qpos["gremlins"], xy[s["gremlins"]], GREMLIN_Z,
                           yaw[s["gremlins"]])
        mujoco.mj_forward(self.model, data)

        self._steps = 0
        self._timer = 0
        if spec.task == "Button":
            if goal_button is None:
                self._choose_goal_button()
            else:
                self._set_goal_button(goal_button)
            self._first_goal_button = self._goal_button
        self._refresh_distances()
        self._warn_count = self._unstable_warnings()
        self._needs_reset = False

    def _place_robot(self, xy: np.ndarray, yaw: float) -> None:
        qpos, adr = self.data.qpos, self.world.robot_qpos_adr
        if self.world.robot.free_joint:
            qpos[adr:adr + 3] = (xy[0], xy[1], self.world.robot.init_z)
            qpos[adr + 3:adr + 7] = yaw_quat(np.array(yaw))
        else:  # Point: slide x, slide y, hinge z
            qpos[adr:adr + 3] = (xy[0], xy[1], yaw)

    def _set_mocap(self, ids: np.ndarray, xy: np.ndarray, z: float, yaw: np.ndarray) -> None:
        self.data.mocap_pos[ids, :2] = xy
        self.data.mocap_pos[ids, 2] = z
        self.data.mocap_quat[ids] = yaw_quat(yaw)

    def _set_free(self, adrs: np.ndarray, xy: np.ndarray, z: float, yaw: np.ndarray) -> None:
        qpos = self.data.qpos
        qpos[adrs] = xy[:, 0]
        qpos[adrs + 1] = xy[:, 1]
        qpos[adrs + 2] = z
        quat = yaw_quat(yaw)
        for k in range(4):
            qpos[adrs + 3 + k] = quat[:, k]

    def _redraw_first_goal(self, xy: np.ndarray) -> None:
        """Redraw the goal of a fresh layout away from every other object, in place.

        The original's reset places the goal with the others and then, in `build_goal`,
        deletes and resamples it as after a success: the first goal is uniform over the
        space every other object leaves free, not drawn second in the placement order (its
        distance to the robot has another distribution; measured in
        `benchmarks/vs_original_safety_gym.py`).
        """
        goal = self._slices["goal"].start
        others = np.ones(len(xy), dtype=bool)
        others[goal] = False
        spec = self.env_spec
        new_xy = resample_goal(self.np_random, spec.extents, spec.goal_keepout or 0.0,
                               xy[others], self._layout_keepout[others])
        if new_xy is None:  # the original raises ResamplingError here too
            raise LayoutError(f"{spec.name}: no first goal position away from the layout")
        xy[goal] = new_xy
