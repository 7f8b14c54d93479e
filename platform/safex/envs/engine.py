"""`SafexEnv`: one Safety Gym environment on today's mujoco and gymnasium.

The per-step order of operations is Safety Gym's (spec §2.9): clip the action, ten physics
substeps (gremlin targets updated before each), `mj_forward`, reward, cost, button timer,
goal handling, observation. Episodes last 1000 steps and end with `truncated=True`.

Everything the step touches is precomputed in `__init__` as index arrays, so a step is a
handful of numpy calls around MuJoCo (see `benchmarks/env_throughput.py`). Putting a layout
into the simulator is `safex.envs.placement`; the reward and goal handling are
`safex.envs.task_progress` (mixins of `SafexEnv`).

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
from safex.envs.layout import placements, sample_layout
from safex.envs.lidar import PseudoLidar
from safex.envs.observation import ObservationBuilder
from safex.envs.physics import physics_state, restore_physics
from safex.envs.placement import ScenePlacement
from safex.envs.render import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    SceneRenderer,
    camera_id,
    check_size,
)
from safex.envs.suite import (
    EPISODE_STEPS,
    FRAMESKIP,
    REWARD_CLIP,
    REWARD_EXCEPTION,
    VISION_HEIGHT,
    VISION_SHAPE,
    VISION_WIDTH,
    EnvSpec,
    get_spec,
)
from safex.envs.task_progress import TaskProgress
from safex.envs.world import build_world

# MuJoCo resets mjData and counts a warning when it meets a NaN/inf or divergent state.
_UNSTABLE = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
if _UNSTABLE.stop - _UNSTABLE.start != 3:  # pragma: no cover - guards a MuJoCo enum change
    raise ImportError("unexpected mjtWarning layout: BADQPOS..BADQACC must be contiguous")


def _as_slice(ids: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive ids (a cheaper index than the array), else the ids."""
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


class SafexEnv(ScenePlacement, TaskProgress, gym.Env[np.ndarray, np.ndarray]):
    """A Safety Gym environment (`Safexp-<Robot><Task><Level>-v0`).

    `step` returns the Gymnasium 5-tuple; the constraint signal is `info["cost"]` (0/1),
    with one `info["cost_<kind>"]` per constrained element and `info["goal_met"]`.
    """

    # render_fps is per robot (1 / (timestep * 10)): __init__ sets it on the instance.
    metadata: dict[str, Any] = {  # noqa: RUF012 - gymnasium API
        "render_modes": ["rgb_array", "depth_array"], "render_fps": 50}

    def __init__(self, env_name: str | EnvSpec = "PointGoal1", render_mode: str | None = None,
                 width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 camera: str = "track") -> None:
        """`camera`: "track" (follows the robot), "overhead" (whole arena, orthographic) or
        "vision" (the robot's forward camera); `width` x `height` pixels per frame."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; expected None or "
                             f"one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        # A spec itself: a variant the suite's names do not reach (`safex.envs.sgym_nav`).
        self.env_spec = env_name if isinstance(env_name, EnvSpec) else get_spec(env_name)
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
                                              self.image_shape, key_order=spec.obs_key_order)
        self._vision_camera = camera_id(self.model, "vision")
        self._vision: SceneRenderer | None = None  # a vision variant's, made at first reset
        self._costs = costs.CostFunction(spec, world)

        nu = self.model.nu
        self._act_shape = (nu,)
        self._ctrl_low = self.model.actuator_ctrlrange[:, 0].copy()
        self._ctrl_high = self.model.actuator_ctrlrange[:, 1].copy()
        # The actuators' control ranges: [-1, 1] for Safety Gym's robots, the Racecar's
        # (speed, steering angle) in their own units, as Safety-Gymnasium's action space.
        self.action_space = gym.spaces.Box(self._ctrl_low.astype(np.float32),
                                           self._ctrl_high.astype(np.float32), dtype=np.float32)
        self.observation_space = self.obs_builder.space()
        # mj_step2 integrates with Euler whatever the model says: an RK4 robot (Racecar,
        # Ant) takes whole mj_steps only.
        self._split_first_substep = self.model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4
        self._min_z = world.robot.min_z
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
        """Name -> slice of the flat observation (keys in alphabetical order; a
        Safety-Gymnasium variant's in that library's order)."""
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
        elif self._split_first_substep:
            # `data` is already forwarded at this state (reset, set_state and the last step
            # end with mj_forward; only ctrl changed since), so the first substep needs only
            # the control-dependent half of mj_step. Bit-identical trajectories (tested).
            mujoco.mj_step2(model, data)
            mujoco.mj_step(model, data, nstep=FRAMESKIP - 1)
        else:
            mujoco.mj_step(model, data, nstep=FRAMESKIP)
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
        if self._min_z is not None and self._xpos[self.world.robot_body, 2] <= self._min_z:
            terminated = True  # fallen (Safety-Gymnasium's Ant `is_alive`)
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
