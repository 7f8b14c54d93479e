"""What the Circle and Gather envs share: task lookup, spaces, seeding, episode length and
exact state export (so a resumed training run continues bit for bit)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from safex.envs.cpo import CPO_TASKS, CPOTask
from safex.envs.cpo.robots import ROBOT_CLASSES, Robot
from safex.envs.suite import UnknownEnvError

__all__ = ["CPOEnv"]


def task_of(name: str, kind: str) -> CPOTask:
    task = CPO_TASKS.get(name)
    if task is None or task.kind != kind:
        allowed = [t.name for t in CPO_TASKS.values() if t.kind == kind]
        raise UnknownEnvError(f"unknown {kind} task {name!r}; allowed: {', '.join(allowed)}")
    return task


class CPOEnv(gym.Env[np.ndarray, np.ndarray]):
    """A CPO task: a robot, an episode clock and the task's reward/cost (subclasses).

    Episodes end with ``truncated=True`` at the task's rollout length (Point-Circle draws
    it per episode) and ``terminated=True`` when the robot falls or, in Gather, when every
    object is collected. ``info["cost"]`` is the 0/1 step cost, with ``info["cost_<kind>"]``
    beside it; ``env_spec.constrained_kinds`` names the kinds for the vector env.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "depth_array"]}  # noqa: RUF012
    kind = ""

    def __init__(self, task: str, robot_kwargs: dict[str, Any] | None = None, *,
                 render_mode: str | None = None, camera: str = "track",
                 width: int = 256, height: int = 256) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'depth_array', got "
                             f"{render_mode!r}")
        self.render_mode, self._camera_name = render_mode, camera
        self._size = (width, height)
        self._renderer: Any = None
        self.task = task_of(task, self.kind)
        self.env_spec = self.task
        self.robot: Robot = ROBOT_CLASSES[self.task.robot](**(robot_kwargs or {}))
        r = self.robot
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.task.obs_dim,), np.float64)
        self.action_space = spaces.Box(r.action_low.astype(np.float32),
                                       r.action_high.astype(np.float32), dtype=np.float32)
        self._steps = 0
        self._length = self.task.max_steps

    # ---------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        """Task-specific reset after the robot's (objects, counters)."""

    def _task_state(self) -> dict[str, Any]:
        return {}

    def _set_task_state(self, state: dict[str, Any]) -> None:
        return None

    def _observe(self) -> np.ndarray:
        return self.robot.observation()

    # ---------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.robot.reset(self.np_random)
        lo = self.task.min_steps
        self._length = (self.task.max_steps if lo is None else
                        int(self.np_random.integers(lo, self.task.max_steps + 1)))
        self._steps = 0
        self._reset_task()
        return self._observe(), {}

    def _tick(self) -> bool:
        """Count a step; True once the episode's length is reached."""
        self._steps += 1
        return self._steps >= self._length

    @property
    def episode_length(self) -> int:
        """This episode's rollout length (steps before truncation)."""
        return self._length

    # ---------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        """A frame of the current state from ``camera`` ("track" or "overhead"); the GL
        context is made at the first call (`safex.envs.render`), never with render_mode
        None."""
        if self.render_mode is None:
            return None
        from safex.envs.render import SceneRenderer, camera_id

        model = self.robot.model
        if self._renderer is None:
            cam = camera_id(model, self._camera_name)  # a bad name fails before GL
            self._renderer = (SceneRenderer(model, *self._size), cam)
        renderer, cam = self._renderer
        return renderer.render(self.robot.data, cam, depth=self.render_mode == "depth_array")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer[0].close()
            self._renderer = None

    # ---------------------------------------------------------------- state
    def get_state(self) -> dict[str, Any]:
        """Physics, RNG, clock and task state (plain values), for bit-identical resumes."""
        return {"physics": self.robot.get_state(), "rng": self.np_random.bit_generator.state,
                "steps": self._steps, "length": self._length, "task": self._task_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.robot.set_state(np.asarray(state["physics"]))
        self.np_random.bit_generator.state = state["rng"]
        self._steps, self._length = int(state["steps"]), int(state["length"])
        self._set_task_state(dict(state["task"]))
