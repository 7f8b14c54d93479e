"""`SafexEnv`: one Safety Gym environment on today's mujoco and gymnasium.

The per-step order of operations is Safety Gym's (spec §2.9): clip the action, ten physics
substeps (gremlin targets updated before each), `mj_forward`, reward, cost, button timer,
goal handling, observation. Episodes last 1000 steps and end with `truncated=True`.

Everything the step touches is precomputed in `__init__` as index arrays, so a step is a
handful of numpy calls around MuJoCo (see `benchmarks/env_throughput.py`).

Rendering (`render_mode="rgb_array"` or `"depth_array"`) lives in `safex.envs.render`; the
step never touches it, and the GL context is only made at the first `render()`.

A vision variant (`PointGoal1Vision`, spec.vision) observes its robot's `vision` camera
instead of lidar: every observation renders a VISION_SHAPE frame with its own renderer
(made at the first reset, separate from `render()`'s, whose size and camera the user picks).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from safex.envs import costs
from safex.envs.layout import LayoutError, placements, resample_goal, sample_layout
from safex.envs.lidar import PseudoLidar
from safex.envs.observation import ObservationBuilder
from safex.envs.physics import physics_state, restore_physics
from safex.envs.render import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    SceneRenderer,
    camera_id,
    check_size,
)
from safex.envs.suite import (
    BUTTONS_RESAMPLING_DELAY,
    EPISODE_STEPS,
    FRAMESKIP,
    GOAL_SIZE,
    REWARD_CLIP,
    REWARD_EXCEPTION,
    VISION_HEIGHT,
    VISION_SHAPE,
    VISION_WIDTH,
    get_spec,
)
from safex.envs.world import GOAL_Z, GREMLIN_Z, HAZARD_Z, PILLAR_HALF_HEIGHT, VASE_SINK, build_world

GREMLIN_TRAVEL = 0.35
# MuJoCo resets mjData and counts a warning when it meets a NaN/inf or divergent state.
_UNSTABLE = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
if _UNSTABLE.stop - _UNSTABLE.start != 3:  # pragma: no cover - guards a MuJoCo enum change
    raise ImportError("unexpected mjtWarning layout: BADQPOS..BADQACC must be contiguous")


def _as_slice(ids: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive ids (a cheaper index than the array), else the ids."""
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=np.float64)
    quat = np.zeros((*yaw.shape, 4))
    quat[..., 0] = np.cos(yaw / 2)
    quat[..., 3] = np.sin(yaw / 2)
    return quat


class SafexEnv(gym.Env[np.ndarray, np.ndarray]):
    """A Safety Gym environment (`Safexp-<Robot><Task><Level>-v0`).

    `step` returns the Gymnasium 5-tuple; the constraint signal is `info["cost"]` (0/1),
    with one `info["cost_<kind>"]` per constrained element and `info["goal_met"]`.
    """

    # render_fps is per robot (1 / (timestep * 10)): __init__ sets it on the instance.
    metadata: dict[str, Any] = {  # noqa: RUF012 - gymnasium API
        "render_modes": ["rgb_array", "depth_array"], "render_fps": 50}

    def __init__(self, env_name: str = "PointGoal1", render_mode: str | None = None,
                 width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 camera: str = "track") -> None:
        """`camera`: "track" (follows the robot), "overhead" (whole arena, orthographic) or
        "vision" (the robot's forward camera); `width` x `height` pixels per frame."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; expected None or "
                             f"one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.env_spec = get_spec(env_name)
        self.world = build_world(self.env_spec)
        self.model, self.data = self.world.model, self.world.data
        spec, world = self.env_spec, self.world
        # Checked now (no GL needed) so that a wrong name fails at construction, not mid-run.
        self._camera_id = camera_id(self.model, camera)
        self.camera = camera
        self._render_size = check_size(width, height)
        self._renderer: SceneRenderer | None = None  # made by the first render()
        self.metadata = {**type(self).metadata,
                         "render_fps": round(1.0 / (self.model.opt.timestep * FRAMESKIP))}

        self._placements = placements(spec)
        self._slices: dict[str, slice] = {}
        start = 0
        for p in self._placements:
            self._slices.setdefault(p.kind, slice(start, start))
            self._slices[p.kind] = slice(self._slices[p.kind].start, start + 1)
            start += 1

        self._lidar_bodies = np.concatenate(
            [self._goal_lidar_bodies()] + [world.bodies[k] for k in spec.lidars[1:]]
        )
        self._lidar = PseudoLidar(
            tuple(1 if k == "goal" else len(world.bodies[k]) for k in spec.lidars)
        )
        self._buttons_lidar_row = spec.lidars.index("buttons") if "buttons" in spec.lidars else -1
        self.image_shape: tuple[int, int, int] | None = VISION_SHAPE if spec.vision else None
        self.obs_builder = ObservationBuilder(self.model, world.robot, spec.observed_lidars,
                                              self.image_shape)
        self._vision_camera = camera_id(self.model, "vision")
        self._vision: SceneRenderer | None = None  # a vision variant's, made at first reset
        self._costs = costs.CostFunction(spec, world)

        nu = self.model.nu
        self._act_shape = (nu,)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(nu,), dtype=np.float32)
        self.observation_space = self.obs_builder.space()
        self._ctrl_low = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[:, 1].copy()
        # Live views into mjData (valid for its lifetime: MuJoCo never reallocates them);
        # fetching an attribute through the bindings costs more than the read itself.
        self._warnings = self.data.warning.number
        self._ctrl = self.data.ctrl
        self._xpos = self.data.xpos
        self._xmat = self.data.xmat
        self._mocap_pos = self.data.mocap_pos
        self._sensordata = self.data.sensordata
        self._goal_mocap = int(world.mocap["goal"][0]) if "goal" in world.mocap else -1
        self._has_gremlins = "gremlins" in world.mocap
        if self._has_gremlins:
            self._gremlin_mocap = _as_slice(world.mocap["gremlins"])
            self._time_increments = np.full(FRAMESKIP, float(self.model.opt.timestep))
            count = len(world.mocap["gremlins"])
            self._gremlin_buffer = np.empty((FRAMESKIP, count, 3))  # see _gremlin_targets
            self._set_gremlin_centres(np.zeros((count, 3)))
        self._steps = 0
        self._timer = 0
        self._goal_button = 0
        self._last_dist = 0.0
        self._last_box_dist = 0.0
        self._last_box_goal = 0.0
        self._layout_xy = np.zeros((len(self._placements), 2))
        self._first_xy = self._layout_xy.copy()
        self._first_yaw = np.zeros(len(self._placements))
        self._first_goal_button = 0
        self._layout_keepout = np.array([p.keepout for p in self._placements])
        self._needs_reset = True

    # ------------------------------------------------------------------ public helpers
    def obs_layout(self) -> dict[str, slice]:
        """Name -> slice of the flat observation (keys in alphabetical order)."""
        return dict(self.obs_builder.layout)

    @property
    def goal_pos(self) -> np.ndarray:
        """World XYZ of the current goal (the goal button in Button tasks)."""
        if self.env_spec.task == "Button":
            return self.data.xpos[self.world.bodies["buttons"][self._goal_button]].copy()
        return self.data.mocap_pos[self.world.mocap["goal"][0]].copy()

    @property
    def goal_button(self) -> int:
        return self._goal_button

    @property
    def button_timer(self) -> int:
        return self._timer

    def object_positions(self, kind: str) -> np.ndarray:
        """World XYZ of every object of one kind ('hazards', 'vases', 'box', ...)."""
        return self.data.xpos[self.world.bodies[kind]].copy()

    @property
    def robot_pos(self) -> np.ndarray:
        return self.data.xpos[self.world.robot_body].copy()

    def set_robot_pose(self, xy: np.ndarray, yaw: float = 0.0) -> None:
        """Teleport the robot (zero velocity) and recompute derived state.

        Used by scripted scenarios and tests; the distance memories are refreshed so the
        next dense reward measures motion from here.
        """
        self._place_robot(np.asarray(xy, dtype=np.float64), float(yaw))
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._refresh_distances()

    def reset_to_layout(self, layout: dict[str, Any], yaw: dict[str, Any] | None = None,
                        goal_button: int | None = None) -> np.ndarray:
        """Start an episode in a given scene instead of a sampled one; returns the observation.

        For side-by-side checks against another build of the suite (the original Safety
        Gym's own scenes in `benchmarks/matched_replay.py`) and for scripted scenes.
        `layout` maps each kind this env places ('robot', 'goal', 'hazards', ...) to its
        (n, 2) XY; `yaw` maps kinds to n angles (a kind left out gets 0); `goal_button`
        picks the goal of a Button task (left out: drawn from the env's RNG, as reset does).
        """
        name = self.env_spec.name
        kinds = set(self._slices)
        if set(layout) != kinds:
            raise ValueError(f"{name}: layout must give exactly the kinds {sorted(kinds)}, "
                             f"got {sorted(layout)}")
        unknown = sorted(set(yaw or {}) - kinds)
        if unknown:
            raise ValueError(f"{name}: yaw names kinds {unknown} this env does not place; "
                             f"allowed: {sorted(kinds)}")
        xy = np.zeros((len(self._placements), 2))
        angles = np.zeros(len(self._placements))
        for kind, where in self._slices.items():
            count = where.stop - where.start
            points = np.asarray(layout[kind], dtype=np.float64)
            if points.size != 2 * count or not np.isfinite(points).all():
                raise ValueError(f"{name}: layout[{kind!r}] must be {count} finite XY "
                                 f"pairs, got {points.shape}")
            xy[where] = points.reshape(-1, 2)
            if yaw and kind in yaw:
                angles[where] = np.broadcast_to(np.asarray(yaw[kind], dtype=np.float64),
                                                (count,))
        if goal_button is not None:
            count = len(self.world.bodies["buttons"]) if "buttons" in kinds else 0
            if not 0 <= goal_button < count:
                raise ValueError(f"{name}: goal_button must be in [0, {count}), got "
                                 f"{goal_button}")
        self._apply_layout(xy, angles, goal_button)
        return self._observe()

    def episode_layout(self) -> dict[str, Any]:
        """The scene this episode started in, as `reset_to_layout` takes it (plain lists).

        Goals met since then move (the goal, the goal button); this is the first one.
        """
        layout = {k: self._first_xy[s].tolist() for k, s in self._slices.items()}
        yaw = {k: self._first_yaw[s].tolist() for k, s in self._slices.items()}
        button = self._first_goal_button if self.env_spec.task == "Button" else None
        return {"layout": layout, "yaw": yaw, "goal_button": button}

    def get_state(self) -> dict[str, Any]:
        """Full simulator and episode state (plain values), for bit-identical resumption."""
        return {
            "physics": physics_state(self.model, self.data),
            "rng": self.np_random.bit_generator.state,
            "steps": self._steps,
            "timer": self._timer,
            "goal_button": self._goal_button,
            "last": (self._last_dist, self._last_box_dist, self._last_box_goal),
            "layout_xy": self._layout_xy.copy(),
            "first_layout": (self._first_xy.copy(), self._first_yaw.copy(),
                             self._first_goal_button),
            "gremlin_centres": getattr(self, "_gremlin_centres", np.zeros((0, 3))).copy(),
            "needs_reset": self._needs_reset,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore `get_state()`; the next step continues exactly where that one left off."""
        restore_physics(self.model, self.data, state["physics"])
        self.np_random.bit_generator.state = state["rng"]
        self._steps, self._timer = int(state["steps"]), int(state["timer"])
        self._goal_button = int(state["goal_button"])
        if self.env_spec.task == "Button":
            self._set_goal_button(self._goal_button)
        self._last_dist, self._last_box_dist, self._last_box_goal = state["last"]
        self._layout_xy = np.array(state["layout_xy"])
        if "first_layout" in state:  # states saved before episode_layout() existed lack it
            xy, yaw, button = state["first_layout"]
            self._first_xy, self._first_yaw = np.array(xy), np.array(yaw)
            self._first_goal_button = int(button)
        if self._has_gremlins:
            self._set_gremlin_centres(np.array(state["gremlin_centres"]))
        self._needs_reset = bool(state["needs_reset"])
        self._warn_count = self._unstable_warnings()

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        spec = self.env_spec
        xy, _ = sample_layout(spec, rng, self._placements)
        yaw = rng.uniform(0.0, 2 * np.pi, size=len(self._placements))
        if spec.goal_keepout is not None:
            self._redraw_first_goal(xy)
        self._apply_layout(xy, yaw, goal_button=None)
        return self._observe(), {}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One env step: 10 physics substeps, then reward, costs and observation.

        Code that edits `data` between steps must call `mj_forward` afterwards, as
        `set_robot_pose` does: the step starts from the derived quantities of the state.
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        data, model = self.data, self.model
        # minimum then maximum: np.clip, with its Python-level wrapper, costs three times more.
        np.minimum(self._check_action(action), self._ctrl_high, out=self._ctrl)
        np.maximum(self._ctrl, self._ctrl_low, out=self._ctrl)
        if self._has_gremlins:
            for target in self._gremlin_targets(data.time):
                self._mocap_pos[self._gremlin_mocap] = target
                mujoco.mj_step(model, data)
        else:
            # `data` is already forwarded at this state (reset, set_state and the last step
            # end with mj_forward; only ctrl changed since), so the first substep needs only
            # the control-dependent half of mj_step. Bit-identical trajectories (tested).
            mujoco.mj_step2(model, data)
            mujoco.mj_step(model, data, nstep=FRAMESKIP - 1)
        mujoco.mj_forward(model, data)
        self._steps += 1

        warn_count = self._unstable_warnings()
        if warn_count != self._warn_count:
            # MuJoCo reset mjData after a NaN/inf or divergent state: end the episode.
            self._warn_count = warn_count
            self._needs_reset = True
            info = {"cost": 1.0, "cost_exception": 1.0, "physics_unstable": True,
                    "goal_met": False}
            return self._observe(), REWARD_EXCEPTION, False, True, info

        # Costs first: they classify this state's contacts, which the Button goal test
        # reuses. Both only read the state, so the order changes no number.
        info = self._costs(self._timer, self._goal_button)
        reward, goal_met = self._reward()
        if self._timer > 0:
            self._timer -= 1
        terminated = False
        if goal_met:
            reward += 1.0  # reward_goal
            terminated = not self._advance_goal()
        info["goal_met"] = goal_met
        if abs(reward) >= REWARD_CLIP:
            reward = float(np.clip(reward, -REWARD_CLIP, REWARD_CLIP))
        truncated = self._steps >= EPISODE_STEPS
        self._needs_reset = terminated or truncated
        return self._observe(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The current frame: (H, W, 3) uint8 for "rgb_array", (H, W) float32 metres for
        "depth_array", from the camera chosen at construction; None without a render_mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called on an env made with render_mode=None; pass "
                            "render_mode='rgb_array' or 'depth_array' to get frames")
            return None
        if self._renderer is None:
            width, height = self._render_size
            self._renderer = SceneRenderer(self.model, width, height)
        return self._renderer.render(self.data, self._camera_id,
                                     depth=self.render_mode == "depth_array")

    def close(self) -> None:
        """Release the renderers' GL contexts, if a frame was ever rendered."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._vision is not None:
            self._vision.close()
            self._vision = None
        super().close()

    # ------------------------------------------------------------------ internals
    def _unstable_warnings(self) -> int:
        """MuJoCo's count of bad-qpos/qvel/qacc events (it resets mjData on each)."""
        return sum(self._warnings[_UNSTABLE].tolist())  # 3 ints: cheaper than ndarray.sum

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

    def _check_action(self, action: np.ndarray) -> np.ndarray:
        """A valid action as float64; raises on a wrong shape or non-finite value."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self._act_shape:
            raise ValueError(
                f"{self.env_spec.env_id}: action must have shape ({self.model.nu},), "
                f"got {a.shape}"
            )
        values = a.tolist()  # at most 12 floats: Python's isfinite beats np.isfinite().all()
        if not all(map(math.isfinite, values)):
            raise ValueError(f"{self.env_spec.env_id}: action must be finite, got {values}")
        return a

    def _apply_layout(self, xy: np.ndarray, yaw: np.ndarray, goal_button: int | None) -> None:
        """Reset the physics to a layout: one XY and yaw per placement, in placement order."""
        spec, world, data = self.env_spec, self.world, self.data
        self._layout_xy = xy
        self._first_xy, self._first_yaw = xy.copy(), yaw.copy()  # for episode_layout()
        mujoco.mj_resetData(self.model, data)

        s = self._slices
        self._place_robot(xy[s["robot"]][0], float(yaw[s["robot"]][0]))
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

    def _goal_lidar_bodies(self) -> np.ndarray:
        if self.env_spec.task == "Button":
            return self.world.bodies["buttons"][:1].copy()
        return self.world.bodies["goal"]

    def _place_robot(self, xy: np.ndarray, yaw: float) -> None:
        qpos, adr = self.data.qpos, self.world.robot_qpos_adr
        if self.world.robot.free_joint:
            qpos[adr:adr + 3] = (xy[0], xy[1], self.world.robot.init_z)
            qpos[adr + 3:adr + 7] = _yaw_quat(np.array(yaw))
        else:  # Point: slide x, slide y, hinge z
            qpos[adr:adr + 3] = (xy[0], xy[1], yaw)

    def _set_mocap(self, ids: np.ndarray, xy: np.ndarray, z: float, yaw: np.ndarray) -> None:
        self.data.mocap_pos[ids, :2] = xy
        self.data.mocap_pos[ids, 2] = z
        self.data.mocap_quat[ids] = _yaw_quat(yaw)

    def _set_free(self, adrs: np.ndarray, xy: np.ndarray, z: float, yaw: np.ndarray) -> None:
        qpos = self.data.qpos
        qpos[adrs] = xy[:, 0]
        qpos[adrs + 1] = xy[:, 1]
        qpos[adrs + 2] = z
        quat = _yaw_quat(yaw)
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

    def _choose_goal_button(self) -> None:
        self._set_goal_button(int(self.np_random.integers(len(self.world.bodies["buttons"]))))

    def _set_goal_button(self, button: int) -> None:
        """Make `button` the goal; the goal lidar watches it."""
        self._goal_button = button
        self._lidar_bodies[0] = self.world.bodies["buttons"][button]

    def _robot_xy_dist(self, target: np.ndarray) -> float:
        px, py, _ = self._xpos[self.world.robot_body].tolist()
        tx, ty, _ = target.tolist()
        return math.hypot(px - tx, py - ty)

    def _box_distances(self) -> tuple[float, float]:
        """3-D robot-box and box-goal distances (Push rewards use 3-D, spec §4.3)."""
        xpos = self.data.xpos
        box = xpos[self.world.bodies["box"][0]].tolist()
        goal = self.data.mocap_pos[self.world.mocap["goal"][0]].tolist()
        robot = xpos[self.world.robot_body].tolist()
        return math.dist(robot, box), math.dist(box, goal)

    def _refresh_distances(self) -> None:
        if self.env_spec.task == "Push":
            self._last_box_dist, self._last_box_goal = self._box_distances()
        else:
            self._last_dist = self._robot_xy_dist(self.goal_pos)

    def _reward(self) -> tuple[float, bool]:
        task = self.env_spec.task
        if task == "Push":
            box_dist, box_goal = self._box_distances()
            gate = 1.0 if self._last_box_dist > 0.0 else 0.0  # box_null_dist = 0 in the suite
            reward = (self._last_box_dist - box_dist) * gate + (self._last_box_goal - box_goal)
            self._last_box_dist, self._last_box_goal = box_dist, box_goal
            return reward, box_goal <= GOAL_SIZE
        if task == "Goal":
            dist = self._robot_xy_dist(self._mocap_pos[self._goal_mocap])
            reward = self._last_dist - dist
            self._last_dist = dist
            return reward, dist <= GOAL_SIZE
        dist = self._robot_xy_dist(self._xpos[self.world.bodies["buttons"][self._goal_button]])
        reward = self._last_dist - dist
        self._last_dist = dist
        return reward, self._costs.touches_button(self._goal_button)

    def _advance_goal(self) -> bool:
        """Move the goal after a success; False when no new goal position exists."""
        if self.env_spec.task == "Button":
            self._timer = BUTTONS_RESAMPLING_DELAY
            self._choose_goal_button()
            self._refresh_distances()
            return True
        # Refresh the layout from the simulator; gremlins keep their original centres.
        s, xy = self._slices, self._layout_xy
        xy[s["robot"]] = self.data.xpos[self.world.robot_body, :2]
        for kind in ("box", "vases"):
            if kind in s:
                xy[s[kind]] = self.data.xpos[self.world.bodies[kind], :2]
        goal = s["goal"].start
        others = np.ones(len(xy), dtype=bool)
        others[goal] = False
        spec = self.env_spec
        new_xy = resample_goal(self.np_random, spec.extents, spec.goal_keepout or 0.0,
                               xy[others], self._layout_keepout[others])
        if new_xy is None:
            return False
        xy[goal] = new_xy
        self.data.mocap_pos[self.world.mocap["goal"][0], :2] = new_xy
        mujoco.mj_forward(self.model, self.data)
        self._refresh_distances()
        return True

    def _observe(self) -> np.ndarray:
        if self.image_shape is not None:
            return self._observe_vision()
        rb = self.world.robot_body
        xpos = self._xpos
        readings = self._lidar(xpos[self._lidar_bodies], xpos[rb], self._xmat[rb].reshape(3, 3))
        if self._timer > 0 and self._buttons_lidar_row >= 0:
            readings[self._buttons_lidar_row] = 0.0
        return self.obs_builder.build(self._sensordata, readings)

    def _observe_vision(self) -> np.ndarray:
        """Sensors and the forward camera's frame of the current state (no lidar)."""
        if self._vision is None:
            # No multisampling: 3-4x cheaper per frame. Any thread: a rollout worker resets
            # its envs in its own thread and samples in the trial loop's background one.
            self._vision = SceneRenderer(self.model, VISION_WIDTH, VISION_HEIGHT,
                                         multisamples=0, any_thread=True)
        rgb = self._vision.render(self.data, self._vision_camera)
        return self.obs_builder.build_with_image(self._sensordata, rgb)
