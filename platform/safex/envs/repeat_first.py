"""`safex/RepeatFirst-v0`: a memory task that a feed-forward policy cannot solve.

The first observation shows a cue, one of `num_cues` (one-hot); the next `delay` observations
are blank; the last one raises a query flag, and the action taken there must repeat the cue
(reward 1, else 0). Actions before the query are ignored. A memoryless policy sees the same
blank-plus-query observation whatever the cue was, so it cannot beat 1/num_cues; a
recurrent policy that carries the cue reaches 1. It checks that recurrent state survives
the rollout, the batch and the learner (and is reset at episode starts), in seconds.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["ENV_ID", "RepeatFirstEnv"]

ENV_ID = "safex/RepeatFirst-v0"


class RepeatFirstEnv(gym.Env[np.ndarray, np.int64]):
    """Observation: cue one-hot (num_cues) + query flag; Discrete(num_cues) actions."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium API

    def __init__(self, num_cues: int = 2, delay: int = 5) -> None:
        if num_cues < 2 or delay < 0:
            raise ValueError(f"need num_cues >= 2 and delay >= 0, got {num_cues}, {delay}")
        self.num_cues, self.delay = int(num_cues), int(delay)
        self.observation_space = spaces.Box(0.0, 1.0, (self.num_cues + 1,), np.float32)
        self.action_space = spaces.Discrete(self.num_cues)
        self._cue = 0
        self._t = 0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(self.num_cues + 1, dtype=np.float32)
        if self._t == 0:
            obs[self._cue] = 1.0
        if self._t == self.delay + 1:
            obs[-1] = 1.0
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._cue = int(self.np_random.integers(self.num_cues))
        self._t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        query = self._t == self.delay + 1
        reward = float(query and int(action) == self._cue)
        self._t += 1
        return self._obs(), reward, query, False, {"cost": 0.0}

    def get_state(self) -> dict[str, Any]:
        """Exact state, so a resumed run continues bit for bit."""
        return {"cue": self._cue, "t": self._t,
                "rng": self.np_random.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        self._cue, self._t = int(state["cue"]), int(state["t"])
        self.np_random.bit_generator.state = state["rng"]


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="safex.envs.repeat_first:RepeatFirstEnv",
                     disable_env_checker=True)
