"""The Atari RAM games of thesis ch. 3 (spec §3.6) through the maintained `ale-py`.

Gym's `<Game>-ram-v0` semantics as ALE v5 options: each action repeated for a uniformly
random 2-4 frames (`frameskip=(2, 5)`), sticky actions with probability 0.25, the game's
minimal action set. The 128 RAM bytes x are rescaled to (x/128 − 1)/3 ∈ [−1/3, 0.33)
(§3.7.1); episodes are capped at 5,000 steps (7,000 for Venture, Table 3.1). ALE's
emulator state is not exported, so these envs restart their episodes, seeded, on a restore.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["ATARI_GAMES", "AtariRamEnv"]

#: game → rollout cap (steps), thesis Table 3.1.
ATARI_GAMES = {"Pong": 5000, "BankHeist": 5000, "Freeway": 5000, "Venture": 7000}


def scale_ram(ram: np.ndarray) -> np.ndarray:
    return (np.asarray(ram, dtype=np.float64) / 128.0 - 1.0) / 3.0


class AtariRamEnv(gym.Env[np.ndarray, np.int64]):
    """One game, RAM observations rescaled, Discrete minimal actions."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium API

    def __init__(self, game: str) -> None:
        if game not in ATARI_GAMES:
            raise ValueError(f"unknown game {game!r}; allowed: {', '.join(ATARI_GAMES)}")
        import ale_py

        gym.register_envs(ale_py)
        self.game, self.max_steps = game, ATARI_GAMES[game]
        self._ale = gym.make(f"ALE/{game}-v5", obs_type="ram", frameskip=(2, 5),
                             repeat_action_probability=0.25, full_action_space=False)
        self.action_space = self._ale.action_space
        self.observation_space = spaces.Box(-1 / 3, 1 / 3, (128,), np.float64)
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        ram, info = self._ale.reset(seed=None if seed is None else int(seed))
        self._steps = 0
        return scale_ram(ram), {"lives": info.get("lives", 0)}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        ram, reward, terminated, truncated, info = self._ale.step(int(action))
        self._steps += 1
        truncated = bool(truncated) or self._steps >= self.max_steps
        return scale_ram(ram), float(reward), bool(terminated), truncated and not terminated, \
            {"cost": 0.0, "lives": info.get("lives", 0)}

    def close(self) -> None:
        self._ale.close()
