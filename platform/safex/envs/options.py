"""The tasks of thesis ch. 4 (option discovery): a 2-D point agent and reward-free
HalfCheetah, Swimmer and Ant (spec §5.7).

The thesis describes its point agent only as a reward-free 2-D agent whose 65-step
trajectories stay within |x|, |y| ≤ 1.3 (§4.4, §4.10.1); everything else here is our
choice: the observation is the position (x, y), an action a ∈ [−1, 1]² moves it by 0.02·a
(so 65 steps reach at most 1.3 along an axis), the position is kept in the ±1.3 box, and
episodes start at the origin and end (truncated) after 65 steps.

The locomotion tasks are Gymnasium's v5 robots with the extrinsic reward replaced by 0 and
250-step episodes (the thesis's training horizon); the Ant omits contact forces from its
observation (27 values) and does not terminate on falling but pays a small penalty instead
(the thesis gives neither its size nor the fall criterion: we use −1 per step while the
torso's height is outside Gymnasium's healthy range [0.2, 1.0]).

Rendering (`render_mode="rgb_array"`, for `safex eval --video`): the locomotion tasks render
with Gymnasium's MuJoCo renderer; the point agent draws a top view of its ±1.3 box, the
path of the current episode (blue) and the point (red).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["OPTION_TASKS", "OptionPointEnv", "RewardFreeEnv", "register"]

POINT_STEP, POINT_BOUND, POINT_HORIZON = 0.02, 1.3, 65
HORIZON = 250
FALL_PENALTY = -1.0


class OptionPointEnv(gym.Env[np.ndarray, np.ndarray]):
    """A reward-free point in the plane (see the module docstring for the choices)."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012

    def __init__(self, render_mode: str | None = None, width: int = 256,
                 height: int = 256) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: the point agent renders only "
                             "'rgb_array'")
        self.observation_space = spaces.Box(-POINT_BOUND, POINT_BOUND, (2,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode, self.width, self.height = render_mode, int(width), int(height)
        self._xy = np.zeros(2)
        self._t = 0
        self._path: list[tuple[float, float]] = [(0.0, 0.0)]

    def render(self) -> np.ndarray | None:
        """A top view: the ±1.3 box's border, this episode's path, the point."""
        if self.render_mode is None:
            return None
        from PIL import Image, ImageDraw

        image = Image.new("RGB", (self.width, self.height), (255, 255, 255))
        draw = ImageDraw.Draw(image)
        scale = (min(self.width, self.height) - 8) / (2 * POINT_BOUND)

        def pixel(x: float, y: float) -> tuple[float, float]:
            return self.width / 2 + x * scale, self.height / 2 - y * scale

        draw.rectangle([pixel(-POINT_BOUND, POINT_BOUND), pixel(POINT_BOUND, -POINT_BOUND)],
                       outline=(128, 128, 128))
        if len(self._path) > 1:
            draw.line([pixel(x, y) for x, y in self._path], fill=(0, 0, 255), width=2)
        cx, cy = pixel(*self._xy)
        r = max(2, min(self.width, self.height) // 50)
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=(255, 0, 0))
        return np.asarray(image)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._xy, self._t = np.zeros(2), 0
        self._path = [(0.0, 0.0)]
        return self._xy.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        move = POINT_STEP * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._xy = np.clip(self._xy + move, -POINT_BOUND, POINT_BOUND)
        self._t += 1
        if self.render_mode is not None:
            self._path.append((float(self._xy[0]), float(self._xy[1])))
        return self._xy.copy(), 0.0, False, self._t >= POINT_HORIZON, {"cost": 0.0}

    def get_state(self) -> dict[str, Any]:
        return {"xy": self._xy.copy(), "t": self._t}

    def set_state(self, state: dict[str, Any]) -> None:
        self._xy, self._t = np.array(state["xy"], dtype=np.float64), int(state["t"])


class RewardFreeEnv(gym.Wrapper):
    """A Gymnasium locomotion env with reward 0 (and the Ant's fall penalty) and the x-y
    position of its torso in `info` (for the thesis's trajectory plots and scores)."""

    def __init__(self, env_id: str, fall_penalty: bool = False, planar: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(gym.make(env_id, max_episode_steps=HORIZON, **kwargs))
        self.fall_penalty = fall_penalty
        # qpos[1] is the root's y for Swimmer and Ant; HalfCheetah's root moves in the x-z
        # plane (qpos[1] is its height), so its y is 0.
        self.planar = planar

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, _, terminated, truncated, info = self.env.step(action)
        data = self.env.unwrapped.data
        reward = 0.0
        if self.fall_penalty and not 0.2 <= float(data.qpos[2]) <= 1.0:
            reward = FALL_PENALTY
        info = {"cost": 0.0, "x": float(data.qpos[0]),
                "y": 0.0 if self.planar else float(data.qpos[1])}
        return obs, reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        """MuJoCo's integration state, the reset RNG and the time limit's step count: what
        a checkpointed trial needs to continue these episodes exactly (the Gymnasium env
        itself exports none of it)."""
        from safex.envs.physics import physics_state  # not at import: MUJOCO_GL first

        base = self.env.unwrapped
        return {"physics": physics_state(base.model, base.data),
                "rng": base.np_random.bit_generator.state,
                "elapsed_steps": self.env.get_wrapper_attr("_elapsed_steps")}

    def set_state(self, state: dict[str, Any]) -> None:
        from safex.envs.physics import restore_physics

        base = self.env.unwrapped
        restore_physics(base.model, base.data, state["physics"])
        base.np_random.bit_generator.state = state["rng"]
        elapsed = state["elapsed_steps"]
        self.env.set_wrapper_attr("_elapsed_steps", None if elapsed is None else int(elapsed))


def _cheetah(**kwargs: Any) -> gym.Env:
    return RewardFreeEnv("HalfCheetah-v5", planar=True, **kwargs)


def _swimmer(**kwargs: Any) -> gym.Env:
    return RewardFreeEnv("Swimmer-v5", **kwargs)


def _ant(**kwargs: Any) -> gym.Env:
    return RewardFreeEnv("Ant-v5", fall_penalty=True, include_cfrc_ext_in_observation=False,
                         terminate_when_unhealthy=False, **kwargs)


#: gymnasium id → (entry point, obs dim, horizon)
OPTION_TASKS = {
    "safex/OptionPoint-v0": ("safex.envs.options:OptionPointEnv", 2, POINT_HORIZON),
    "safex/OptionHalfCheetah-v0": ("safex.envs.options:_cheetah", 17, HORIZON),
    "safex/OptionSwimmer-v0": ("safex.envs.options:_swimmer", 8, HORIZON),
    "safex/OptionAnt-v0": ("safex.envs.options:_ant", 27, HORIZON),
}


def register() -> None:
    for env_id, (entry, _, _) in OPTION_TASKS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry, disable_env_checker=True)
